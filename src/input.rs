//! What a user names on the command line: a text file (a world file, an experiment file), read
//! with a bound on its length — a device or an endless stream (`--world /dev/zero`) is refused once
//! the bound is passed instead of read until memory runs out; a pipe (`--world <(fcps world …)`)
//! still works — and an output path, checked for where it would have to be made from.

use std::io::{self, Read};
use std::path::Path;

/// The longest text file accepted, bytes (16 MiB). The largest world the checks allow (10,000
/// listed hills) is about 1 MB of TOML; an experiment file is a few hundred bytes.
pub const TEXT_FILE_LIMIT: u64 = 16 << 20;

/// The text of the file at `path`, refused with [`io::ErrorKind::FileTooLarge`] if it is longer
/// than `limit` bytes (at most `limit + 1` are read) and with [`io::ErrorKind::InvalidData`] if
/// it is not UTF-8.
pub fn read_text(path: &Path, limit: u64) -> io::Result<String> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)?
        .take(limit.saturating_add(1))
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(io::Error::new(
            io::ErrorKind::FileTooLarge,
            format!(
                "it is longer than {} (allowed: a text file of at most that many bytes)",
                show_bytes(limit)
            ),
        ));
    }
    String::from_utf8(bytes).map_err(|e| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "it is not UTF-8 text (byte {} starts an invalid sequence)",
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

/// The nearest part of `path` that exists — itself or its closest ancestor (a symlink counts as
/// existing, dangling or not) — where anything missing below it would have to be made from.
pub fn nearest_existing(path: &Path) -> Option<&Path> {
    path.ancestors()
        .find(|a| !a.as_os_str().is_empty() && std::fs::symlink_metadata(a).is_ok())
}

/// A byte count as people read it: `16 MiB`, `512 bytes`.
fn show_bytes(n: u64) -> String {
    if n >= 1 << 20 && n.is_multiple_of(1 << 20) {
        format!("{} MiB", n >> 20)
    } else {
        format!("{n} bytes")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str, bytes: &[u8]) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("fcps-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap_or_else(|e| panic!("{e}"));
        path
    }

    /// A file of exactly the limit is read whole; one byte more is refused as too large (an
    /// off-by-one in the bound fails one of the two); invalid UTF-8 is refused as such.
    #[test]
    fn the_limit_is_the_longest_file_read() {
        let at = scratch("at-limit.txt", &[b'a'; 64]);
        assert_eq!(read_text(&at, 64).map(|t| t.len()).ok(), Some(64));
        let over = scratch("over-limit.txt", &[b'a'; 65]);
        let e = read_text(&over, 64)
            .err()
            .map(|e| (e.kind(), e.to_string()));
        assert_eq!(
            e,
            Some((
                io::ErrorKind::FileTooLarge,
                "it is longer than 64 bytes (allowed: a text file of at most that many bytes)"
                    .to_string()
            ))
        );
        let bad = scratch("not-utf8.txt", b"ab\xffcd");
        let e = read_text(&bad, 64).err().map(|e| (e.kind(), e.to_string()));
        assert_eq!(
            e,
            Some((
                io::ErrorKind::InvalidData,
                "it is not UTF-8 text (byte 2 starts an invalid sequence)".to_string()
            ))
        );
        assert_eq!(show_bytes(TEXT_FILE_LIMIT), "16 MiB");
    }
}
