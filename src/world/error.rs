//! Errors from reading and checking world files: each names the file, the field and what is allowed.

use std::path::PathBuf;

/// Why a world could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// The file could not be read.
    #[error("cannot read world file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The text is not valid TOML or does not have the world's shape (the TOML error names the
    /// line, the column and the field: a missing one, a misspelt one or one of the wrong type).
    #[error("world file {source_name} is malformed: {message}")]
    Parse {
        /// File path or shipped world name.
        source_name: String,
        /// The parser's message, with line and column.
        message: String,
    },
    /// A field holds a value outside what is allowed.
    #[error("world file {source_name}: field `{field}` = {value} is not allowed: {allowed}")]
    Invalid {
        /// File path or shipped world name.
        source_name: String,
        /// Dotted path of the field, e.g. `hills.hill[2].spread_m2`.
        field: String,
        /// The value found.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// `--world NAME` named neither a shipped world nor an existing file.
    #[error("unknown world `{name}`: not a shipped world ({known}) and no such file")]
    Unknown {
        /// What was asked for.
        name: String,
        /// The shipped names.
        known: String,
    },
}
