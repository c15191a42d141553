//! Helpers shared by the test modules.

use std::path::PathBuf;
use std::process::{Command, Output};

use fcps::world::World;

/// A shipped or random world, which must load.
pub fn world(name: &str, seed: u64) -> World {
    match World::load(name, seed) {
        Ok(w) => w,
        Err(e) => panic!("world {name} seed {seed} must load: {e}"),
    }
}

/// Runs the `fcps` binary.
pub fn fcps(args: &[&str]) -> Output {
    match Command::new(env!("CARGO_BIN_EXE_fcps")).args(args).output() {
        Ok(o) => o,
        Err(e) => panic!("cannot run fcps: {e}"),
    }
}

/// Writes `text` to a fresh file under cargo's test scratch directory.
pub fn scratch_file(name: &str, text: &str) -> PathBuf {
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    if let Err(e) = std::fs::write(&path, text) {
        panic!("cannot write {}: {e}", path.display());
    }
    path
}

/// The name of the flat world's main run (its result directory and its recording).
pub const FLAT_RUN: &str = "flat-seed1-fcps-authors-rapier";

/// The flags of a short quiet main run in the flat world (no oracle) into `out`, then `extra`.
pub fn flat_run<'a>(episodes: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![
        "--world",
        "flat",
        "--episodes",
        episodes,
        "--no-oracle",
        "--quiet",
        "--out",
        out,
    ];
    v.extend_from_slice(extra);
    v
}

/// Runs `config` in `w` with a learner of the shipped registry.
pub fn run_builtin(
    w: &World,
    config: &fcps::experiment::RunConfig,
    oracle: Option<Vec<fcps::experiment::oracle::OracleTarget>>,
    observer: &mut dyn fcps::experiment::Observer,
) -> Result<fcps::experiment::RunResult, fcps::experiment::RunError> {
    let learner = config.learner(&fcps::learner::registry::Registry::builtin(), w)?;
    fcps::experiment::run(w, config, learner, oracle, observer)
}

/// The id of a shipped method.
pub fn method(name: &str) -> fcps::learner::method::MethodId {
    fcps::learner::method::MethodId::new(name)
}
