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

/// A path under cargo's test scratch directory with nothing at it (whatever an earlier run left
/// there is removed).
pub fn fresh(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// [`fresh`], created as an empty directory (the recording tests').
#[cfg(feature = "viewer")]
pub fn scratch_dir(name: &str) -> PathBuf {
    let d = fresh(name);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// Runs the `fcps` binary.
pub fn fcps(args: &[&str]) -> Output {
    match Command::new(env!("CARGO_BIN_EXE_fcps")).args(args).output() {
        Ok(o) => o,
        Err(e) => panic!("cannot run fcps: {e}"),
    }
}

/// Runs the binary with `args`, its standard output and error pipes, the reading ends of those
/// asked for (`closed`: stdout, stderr) closed at once, before it writes anything.
pub fn fcps_closed(args: &[&str], closed: (bool, bool)) -> Output {
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_fcps"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run fcps: {e}"));
    if closed.0 {
        drop(child.stdout.take());
    }
    if closed.1 {
        drop(child.stderr.take());
    }
    child
        .wait_with_output()
        .unwrap_or_else(|e| panic!("fcps: {e}"))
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

/// The paper's protocol (9 initial shots, a checkpoint every 10 episodes on the 8 × 8 grid) for
/// `name` under `settings` in the world of `seed`, analytic physics.
pub fn analytic_config(
    name: &str,
    settings: fcps::learner::Settings,
    episodes: usize,
    seed: u64,
) -> fcps::experiment::RunConfig {
    fcps::experiment::RunConfig {
        method: method(name),
        settings,
        episodes,
        initial: 9,
        eval_every: 10,
        grid: 8,
        physics: fcps::sim::Physics::Analytic,
        world_seed: seed,
        learner_seed: 0,
        repeat: 0,
        overrides: Default::default(),
    }
}

/// The id of a shipped method.
pub fn method(name: &str) -> fcps::learner::method::MethodId {
    fcps::learner::method::MethodId::new(name)
}

/// FCPS-BO after `shots` noisy analytic shots in paper world 2, and those shots. Each is observed
/// with a reward that is no shot's (FCPS-BO must never use it) and a target that is none of the
/// query targets.
pub fn trained_fcps_with_shots(
    shots: usize,
) -> (fcps::learner::fcps::Fcps, World, Vec<fcps::sim::Shot>) {
    let w = world("random", 2);
    let sim = fcps::sim::Physics::Analytic.backend(&w);
    let mut learner = fcps::learner::fcps::Fcps::new(
        fcps::learner::fcps::FcpsConfig::new(fcps::learner::Settings::Authors, &[]),
        w.launch,
        w.targets,
        w.reward,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
    let launches = fcps::sim::parity::random_launches(&w.launch, shots, 5);
    let mut flown = Vec::new();
    for l in &launches {
        let shot = sim
            .shoot(l, &w.noise, &mut rng, fcps::sim::Record::ImpactOnly)
            .unwrap_or_else(|e| panic!("{e}"));
        let ctx = fcps::learner::Context {
            target: fcps::task::TargetContext { x_m: 0.0, y_m: 0.0 },
            env: fcps::task::EnvContext::default(),
        };
        fcps::learner::Learner::observe(&mut learner, &ctx, &shot, 1234.5)
            .unwrap_or_else(|e| panic!("{e}"));
        flown.push(shot);
    }
    (learner, w, flown)
}
