//! What a result file of the experiment holds and how it is checked: the run's identity (what
//! makes two runs the same run, and the file's name), the provenance of the build that wrote it,
//! and the reader that refuses whatever cannot be used — for the runner (resume) and the report.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{RunConfig, RunResult};
use crate::learner::Settings;
use crate::learner::method::MethodId;
use crate::sim::Physics;
use crate::world::World;

/// Version of the result-file layout.
/// (2: the identity carries the world's source and content hashes; 3: the result carries the
/// learner's CPU-seconds at each checkpoint and the state its policy is loaded back from.)
pub const SCHEMA_VERSION: u32 = 3;

/// What built this binary.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Provenance {
    /// git commit of the source.
    pub git_commit: String,
    /// Whether tracked files differed from the commit ("true", "false" or "unknown").
    pub git_dirty: String,
    /// FNV-1a hash of Cargo.lock.
    pub cargo_lock_hash: String,
    /// `rustc --version`.
    pub rustc_version: String,
    /// FNV-1a hash of the sources (src/, worlds/, Cargo.toml, Cargo.lock): tells two dirty
    /// trees apart (empty in files written before it was recorded).
    #[serde(default)]
    pub source_hash: String,
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
}

impl Provenance {
    /// This binary's.
    pub fn current() -> Self {
        Self {
            git_commit: env!("FCPS_GIT_COMMIT").to_string(),
            git_dirty: env!("FCPS_GIT_DIRTY").to_string(),
            cargo_lock_hash: env!("FCPS_CARGO_LOCK_HASH").to_string(),
            rustc_version: env!("FCPS_RUSTC_VERSION").to_string(),
            source_hash: env!("FCPS_SOURCE_HASH").to_string(),
            schema_version: SCHEMA_VERSION,
        }
    }
}

/// What makes two runs the same run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunIdentity {
    /// Method.
    pub method: MethodId,
    /// Settings.
    pub settings: Settings,
    /// World name (the generator's).
    pub world: String,
    /// Hash of the spec the world was made from, after overrides (a generator's is shared by
    /// every world it draws; any edit of the file changes it): the report never puts runs of
    /// different sources into one curve.
    pub world_source: String,
    /// Hash of the world's concrete content (hills, settings, generator and seed).
    pub world_content: String,
    /// World seed.
    pub world_seed: u64,
    /// Episodes.
    pub episodes: usize,
    /// Physics.
    pub physics: Physics,
    /// Random initial launches.
    pub initial: usize,
    /// Checkpoint interval.
    pub eval_every: usize,
    /// Evaluation grid side.
    pub grid: usize,
    /// Learner seed.
    pub learner_seed: u64,
    /// Repeat of the world (0, the world's own streams, is not written).
    #[serde(default, skip_serializing_if = "super::episode::is_zero")]
    pub repeat: usize,
    /// Sweep-point parameters (empty for a plain run).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub overrides: BTreeMap<String, toml::Value>,
}

/// `k=v, …` of a sweep point, in key order (empty for none).
pub fn point_label(o: &BTreeMap<String, toml::Value>) -> String {
    o.iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(",")
}

impl RunIdentity {
    /// Of a run config in a world made from a spec whose hash is `world_source`.
    pub fn of(world: &World, world_source: &str, c: &RunConfig) -> Self {
        Self {
            method: c.method.clone(),
            settings: c.settings,
            world: world.name.clone(),
            world_source: world_source.to_string(),
            world_content: world.content_hash(),
            world_seed: c.world_seed,
            episodes: c.episodes,
            physics: c.physics,
            initial: c.initial,
            eval_every: c.eval_every,
            grid: c.grid,
            learner_seed: c.learner_seed,
            repeat: c.repeat,
            overrides: c.overrides.clone(),
        }
    }

    /// The file name of its result.
    pub fn file_name(&self) -> String {
        format!(
            "{}-seed{}-w{}-{}-{}-{}-e{}-i{}-x{}-g{}-l{}{}.json",
            self.world,
            self.world_seed,
            self.world_content.get(..8).unwrap_or(&self.world_content),
            self.method,
            self.settings.name(),
            self.physics.name(),
            self.episodes,
            self.initial,
            self.eval_every,
            self.grid,
            self.learner_seed,
            run_suffix(self.repeat, &self.overrides)
        )
    }
}

/// What tells apart the runs of one arm in one world: `-rR` for a repeat R > 0, then `-pHASH` for
/// a sweep point (a hash of its [`point_label`]); empty for a plain run.
pub fn run_suffix(repeat: usize, overrides: &BTreeMap<String, toml::Value>) -> String {
    let mut s = String::new();
    if repeat > 0 {
        s.push_str(&format!("-r{repeat}"));
    }
    if !overrides.is_empty() {
        s.push_str(&format!(
            "-p{:016x}",
            super::seeds::stream_seed(0, &point_label(overrides))
        ));
    }
    s
}

/// A result file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredResult {
    /// Layout version.
    pub schema_version: u32,
    /// The run's identity.
    pub identity: RunIdentity,
    /// What built the binary that ran it.
    pub provenance: Provenance,
    /// The run.
    pub result: RunResult,
    /// Per training episode, the oracle's reward for its context minus the reward achieved
    /// (the cheaper [`super::oracle::OracleBudget::TRAINING`] search; empty in files written before the
    /// experiment computed it).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub training_regret: Vec<f64>,
}

/// Why a result file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum StoredError {
    /// It cannot be read.
    #[error("{path}: unreadable: {source}")]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// It is not a result file.
    #[error("{path}: corrupted (not a result file): {source}")]
    Corrupted {
        /// The file.
        path: PathBuf,
        /// The parser's complaint.
        source: serde_json::Error,
    },
    /// Another layout version.
    #[error("{path}: schema version {got} (this build reads {SCHEMA_VERSION})")]
    Schema {
        /// The file.
        path: PathBuf,
        /// Its version.
        got: u32,
    },
    /// Its identity does not give back its file name.
    #[error("{path}: foreign result: its identity names {names}")]
    Foreign {
        /// The file.
        path: PathBuf,
        /// The file name its identity gives.
        names: String,
    },
    /// No checkpoint at all.
    #[error("{path}: no checkpoints")]
    NoCheckpoints {
        /// The file.
        path: PathBuf,
    },
    /// A valid result, but of another run than expected.
    #[error("{path}: foreign result: identity {identity:?} is not the expected run")]
    NotExpected {
        /// The file.
        path: PathBuf,
        /// Its identity.
        identity: Box<RunIdentity>,
    },
    /// Written by another build.
    #[error(
        "{path}: from another build (commit {} dirty {}, sources {}), this is {} dirty {}, sources {}",
        .theirs.git_commit,
        .theirs.git_dirty,
        .theirs.source_hash,
        .ours.git_commit,
        .ours.git_dirty,
        .ours.source_hash
    )]
    OtherBuild {
        /// The file.
        path: PathBuf,
        /// The build that wrote it.
        theirs: Box<Provenance>,
        /// This build.
        ours: Box<Provenance>,
    },
}

/// Reads a result file: it must parse, have this schema version, at least one checkpoint, and
/// an identity that gives back its own file name (otherwise it is foreign).
pub fn read_stored(path: &Path) -> Result<StoredResult, StoredError> {
    let p = || path.to_path_buf();
    let bytes =
        std::fs::read(path).map_err(|source| StoredError::Unreadable { path: p(), source })?;
    let stored: StoredResult = serde_json::from_slice(&bytes)
        .map_err(|source| StoredError::Corrupted { path: p(), source })?;
    if stored.schema_version != SCHEMA_VERSION {
        return Err(StoredError::Schema {
            path: p(),
            got: stored.schema_version,
        });
    }
    if path.file_name().and_then(|n| n.to_str()) != Some(stored.identity.file_name().as_str()) {
        return Err(StoredError::Foreign {
            path: p(),
            names: stored.identity.file_name(),
        });
    }
    if stored.result.checkpoints.is_empty() {
        return Err(StoredError::NoCheckpoints { path: p() });
    }
    Ok(stored)
}

/// Why an existing result file cannot be used for `expected` by this build, if it cannot.
pub fn check_stored(
    path: &Path,
    expected: &RunIdentity,
    provenance: &Provenance,
) -> Result<StoredResult, StoredError> {
    let stored = read_stored(path)?;
    if &stored.identity != expected {
        return Err(StoredError::NotExpected {
            path: path.to_path_buf(),
            identity: Box::new(stored.identity),
        });
    }
    if &stored.provenance != provenance {
        return Err(StoredError::OtherBuild {
            path: path.to_path_buf(),
            theirs: Box::new(stored.provenance),
            ours: Box::new(provenance.clone()),
        });
    }
    Ok(stored)
}
