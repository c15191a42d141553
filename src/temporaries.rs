//! The files a run has begun and not yet finished (a result's temporary name, a recording's
//! `.partial`), so that an interrupted process can remove them before it exits.
//!
//! A writer [`register`]s its temporary path and holds the [`Temporary`] while it writes; it
//! [`Temporary::keep`]s it once the file has been renamed to its final name. A `Temporary` dropped
//! without `keep` (an error on the way) removes its file — except one registered with
//! [`register_partial`] (a recording, whose unfinished file may still be worth reading after an
//! error), which only an interrupt removes. On SIGINT, SIGTERM or SIGHUP the binary
//! calls [`remove_all`] and exits; nothing complete is touched, since only unfinished files are
//! registered.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, PoisonError};

/// A set of unfinished files. The process has one, [`GLOBAL`]; tests make their own.
#[derive(Debug, Default)]
pub struct Registry {
    open: Mutex<BTreeSet<PathBuf>>,
}

/// The process's unfinished files, removed on interrupt.
pub static GLOBAL: Registry = Registry::new();

impl Registry {
    /// An empty set.
    pub const fn new() -> Self {
        Self {
            open: Mutex::new(BTreeSet::new()),
        }
    }

    fn open(&self) -> MutexGuard<'_, BTreeSet<PathBuf>> {
        self.open.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Registers `path` as unfinished (before the file is created); dropped without
    /// [`Temporary::keep`], it removes the file.
    pub fn register(&'static self, path: &Path) -> Temporary {
        self.open().insert(path.to_path_buf());
        Temporary {
            registry: self,
            path: path.to_path_buf(),
            kept: false,
        }
    }

    /// Registers `path` as unfinished for an interrupt only: dropped, it leaves the file in place.
    pub fn register_partial(&'static self, path: &Path) -> Temporary {
        let mut t = self.register(path);
        t.kept = true;
        t
    }

    /// Removes every registered file that is a regular file and forgets them all; returns how
    /// many were removed.
    pub fn remove_all(&self) -> usize {
        let paths = std::mem::take(&mut *self.open());
        paths
            .iter()
            .filter(|p| std::fs::symlink_metadata(p).is_ok_and(|m| m.is_file()))
            .filter(|p| std::fs::remove_file(p).is_ok())
            .count()
    }

    /// How many files are registered now.
    pub fn count(&self) -> usize {
        self.open().len()
    }
}

/// An unfinished file, registered for removal on interrupt until [`Temporary::keep`].
#[derive(Debug)]
#[must_use = "a Temporary dropped at once removes its file"]
pub struct Temporary {
    registry: &'static Registry,
    path: PathBuf,
    kept: bool,
}

/// [`Registry::register`] on the process's registry.
pub fn register(path: &Path) -> Temporary {
    GLOBAL.register(path)
}

/// [`Registry::register_partial`] on the process's registry.
pub fn register_partial(path: &Path) -> Temporary {
    GLOBAL.register_partial(path)
}

/// [`Registry::remove_all`] on the process's registry: called on interrupt, just before the
/// process exits.
pub fn remove_all() -> usize {
    GLOBAL.remove_all()
}

impl Temporary {
    /// The file was renamed to its final name (or is to stay where it is): forget it.
    pub fn keep(mut self) {
        self.kept = true;
    }
}

impl Drop for Temporary {
    fn drop(&mut self) {
        self.registry.open().remove(&self.path);
        if !self.kept {
            // Best effort: a file never created, or already gone, is fine.
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("fcps-temporaries-{}", std::process::id()));
        assert!(std::fs::create_dir_all(&dir).is_ok());
        dir.join(name)
    }

    #[test]
    fn kept_stays_dropped_goes_and_remove_all_clears_the_rest() {
        // A registry of its own: the process's is shared with the tests that write files.
        let reg: &'static Registry = Box::leak(Box::new(Registry::new()));
        let kept = scratch("kept");
        let failed = scratch("failed");
        let partial = scratch("partial");
        let open_a = scratch("open-a");
        let open_b = scratch("open-b");
        for p in [&kept, &failed, &partial, &open_a, &open_b] {
            assert!(std::fs::write(p, b"x").is_ok());
        }
        let t = reg.register(&kept);
        assert_eq!(reg.count(), 1);
        t.keep();
        assert!(kept.is_file(), "a kept file was removed");
        assert_eq!(reg.count(), 0);
        drop(reg.register(&failed));
        assert!(!failed.exists(), "an abandoned temporary was left");
        drop(reg.register_partial(&partial));
        assert!(partial.is_file(), "a dropped partial file was removed");
        let a = reg.register(&open_a);
        let b = reg.register_partial(&open_b);
        assert_eq!(reg.count(), 2);
        assert_eq!(reg.remove_all(), 2);
        assert!(!open_a.exists() && !open_b.exists());
        assert_eq!(reg.count(), 0);
        // Dropping after remove_all is harmless.
        drop((a, b));
        assert!(kept.is_file() && partial.is_file());
        let _ = std::fs::remove_dir_all(kept.parent().unwrap_or(&kept));
    }
}
