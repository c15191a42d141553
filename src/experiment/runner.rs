//! The experiment: every registered arm (method × settings) on every world of a generator, in
//! parallel over (arm, world), with one oracle per world shared by all arms.
//!
//! Nothing is lost: each run's result is written atomically as it finishes, under a name derived
//! from its identity (method, settings, world, seed, episodes, physics, evaluation protocol);
//! rerunning the same command skips results that are complete and from this build, and redoes the
//! rest. A file that does not parse, or whose identity or provenance does not match, is reported,
//! moved aside (`*.rejected`) and redone — never mixed in. Threads and shards never change a
//! result: each run draws only from its own seeded streams.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::results::{read_oracle, write_atomic, write_oracle};
use super::{Method, NoObserver, Observer, RunConfig, RunResult, oracle::OracleTarget};
use crate::learner::Settings;
use crate::sim::Physics;
use crate::world::{World, WorldError};

/// One method under one settings: a curve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Arm {
    /// Method.
    pub method: Method,
    /// Settings.
    pub settings: Settings,
}

impl Arm {
    /// `method:settings`.
    pub fn label(&self) -> String {
        format!("{}:{}", self.method.name(), self.settings.name())
    }
}

/// Every arm an experiment runs by default. Adding a method is one line here.
pub const ARMS: &[Arm] = &[
    Arm {
        method: Method::Fcps,
        settings: Settings::Authors,
    },
    Arm {
        method: Method::Fcps,
        settings: Settings::Tuned,
    },
    Arm {
        method: Method::Bocps,
        settings: Settings::Authors,
    },
    Arm {
        method: Method::Bocps,
        settings: Settings::Tuned,
    },
];

/// Version of the result-file layout.
pub const SCHEMA_VERSION: u32 = 1;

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
            schema_version: SCHEMA_VERSION,
        }
    }
}

/// What makes two runs the same run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunIdentity {
    /// Method.
    pub method: Method,
    /// Settings.
    pub settings: Settings,
    /// World name (the generator's).
    pub world: String,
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
    /// Of a run config in a world.
    pub fn of(world: &str, c: &RunConfig) -> Self {
        Self {
            method: c.method,
            settings: c.settings,
            world: world.to_string(),
            world_seed: c.world_seed,
            episodes: c.episodes,
            physics: c.physics,
            initial: c.initial,
            eval_every: c.eval_every,
            grid: c.grid,
            learner_seed: c.learner_seed,
            overrides: c.overrides.clone(),
        }
    }

    /// The file name of its result.
    pub fn file_name(&self) -> String {
        let point = if self.overrides.is_empty() {
            String::new()
        } else {
            format!(
                "-p{:016x}",
                super::seeds::stream_seed(0, &point_label(&self.overrides))
            )
        };
        format!(
            "{}-seed{}-{}-{}-{}-e{}-i{}-x{}-g{}-l{}{point}.json",
            self.world,
            self.world_seed,
            self.method.name(),
            self.settings.name(),
            self.physics.name(),
            self.episodes,
            self.initial,
            self.eval_every,
            self.grid,
            self.learner_seed
        )
    }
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
}

/// An experiment: arms × worlds of one generator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExperimentSpec {
    /// Generator world (e.g. `paper`), a shipped name or a file.
    pub world: String,
    /// World seeds.
    pub seeds: Vec<u64>,
    /// Arms.
    pub arms: Vec<Arm>,
    /// Episodes per run.
    pub episodes: usize,
    /// Physics.
    pub physics: Physics,
    /// Random initial launches.
    pub initial: usize,
    /// Checkpoint interval.
    pub eval_every: usize,
    /// Evaluation grid side.
    pub grid: usize,
    /// Sweep points: each a set of `world.<path>` / `learner.<name>` values, its own curve per arm
    /// (one empty point for a plain experiment).
    pub points: Vec<BTreeMap<String, toml::Value>>,
}

/// The presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    /// The paper: 50 worlds × 400 episodes, every arm.
    Paper,
    /// A minute-long check: 4 worlds × 100 episodes, every arm.
    Quick,
}

impl Preset {
    /// The preset's spec.
    pub fn spec(self) -> ExperimentSpec {
        let (n, episodes) = match self {
            Preset::Paper => (50, 400),
            Preset::Quick => (4, 100),
        };
        ExperimentSpec {
            world: "paper".into(),
            seeds: (1..=n).collect(),
            arms: ARMS.to_vec(),
            episodes,
            physics: Physics::Rapier,
            initial: 9,
            eval_every: 10,
            grid: 8,
            points: vec![BTreeMap::new()],
        }
    }
}

/// How an experiment went.
#[derive(Debug, Clone, Default)]
pub struct ExperimentOutcome {
    /// Runs completed now.
    pub ran: usize,
    /// Runs skipped as already complete.
    pub skipped: usize,
    /// Problems found with existing files (each reported once), and runs whose observer could not
    /// deliver (a recording that failed).
    pub problems: Vec<String>,
}

/// An experiment could not run.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// A world did not load.
    #[error(transparent)]
    World(#[from] WorldError),
    /// A run failed.
    #[error("run {name}: {source}")]
    Run {
        /// Its file name.
        name: String,
        /// Why.
        source: super::RunError,
    },
    /// Writing failed.
    #[error("writing {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// The (arm, world seed) list in its fixed order (world-major), and the shard's part of it: a
/// shard K of N takes the worlds with index ≡ K − 1 (mod N), all arms of each, so each world's oracle
/// is computed by one shard only.
pub fn work_list(spec: &ExperimentSpec, shard: Option<(usize, usize)>) -> Vec<(Arm, u64, usize)> {
    spec.seeds
        .iter()
        .enumerate()
        .filter(|(i, _)| shard.is_none_or(|(k, n)| i % n == k - 1))
        .flat_map(|(_, &seed)| {
            (0..spec.points.len().max(1))
                .flat_map(move |p| spec.arms.iter().map(move |a| (*a, seed, p)))
        })
        .collect()
}

/// Reads a result file: it must parse, have this schema version, at least one checkpoint, and
/// an identity that gives back its own file name (otherwise it is foreign).
pub fn read_stored(path: &Path) -> Result<StoredResult, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: unreadable: {e}", path.display()))?;
    let stored: StoredResult = serde_json::from_slice(&bytes)
        .map_err(|e| format!("{}: corrupted (not a result file): {e}", path.display()))?;
    if stored.schema_version != SCHEMA_VERSION {
        return Err(format!(
            "{}: schema version {} (this build reads {SCHEMA_VERSION})",
            path.display(),
            stored.schema_version
        ));
    }
    if path.file_name().and_then(|n| n.to_str()) != Some(stored.identity.file_name().as_str()) {
        return Err(format!(
            "{}: foreign result: its identity names {}",
            path.display(),
            stored.identity.file_name()
        ));
    }
    if stored.result.checkpoints.is_empty() {
        return Err(format!("{}: no checkpoints", path.display()));
    }
    Ok(stored)
}

/// Why an existing result file cannot be used for `expected` by this build, if it cannot.
pub fn check_stored(
    path: &Path,
    expected: &RunIdentity,
    provenance: &Provenance,
) -> Result<StoredResult, String> {
    let stored = read_stored(path)?;
    if &stored.identity != expected {
        return Err(format!(
            "{}: foreign result: identity {:?} is not the expected run",
            path.display(),
            stored.identity
        ));
    }
    if &stored.provenance != provenance {
        return Err(format!(
            "{}: from another build (commit {} dirty {}), this is {} dirty {}",
            path.display(),
            stored.provenance.git_commit,
            stored.provenance.git_dirty,
            provenance.git_commit,
            provenance.git_dirty
        ));
    }
    Ok(stored)
}

/// Moves an unusable file aside so it is neither used nor lost.
fn reject(path: &Path) {
    let mut aside = path.as_os_str().to_owned();
    aside.push(".rejected");
    let _ = std::fs::rename(path, PathBuf::from(aside));
}

/// Progress callbacks of an experiment.
pub trait Progress: Sync {
    /// A run of `arm` finished (or was skipped as complete).
    fn run_done(&self, _arm: &Arm, _skipped: bool) {}
    /// The observer of one run about to start (default: none). A recorder plugs in here.
    fn observer<'w>(
        &self,
        _world: &'w World,
        _config: &RunConfig,
        _oracle: &[OracleTarget],
    ) -> Box<dyn Observer + 'w> {
        Box::new(NoObserver)
    }
}

/// No progress display.
pub struct Silent;
impl Progress for Silent {}

/// Where the oracle of `world` (drawn with `seed`) for a grid and a physics is cached under `out`:
/// the name carries a hash of the concrete world, so a changed world never reuses a stale oracle.
pub fn oracle_path(world: &World, grid: usize, physics: Physics, seed: u64, out: &Path) -> PathBuf {
    let key = super::seeds::stream_seed(
        0,
        &format!("{}|{grid}|{}", world.to_spec().to_toml(), physics.name()),
    );
    out.join("oracle").join(format!(
        "{}-seed{seed}-{}-{key:016x}.json",
        world.name,
        physics.name()
    ))
}

/// The oracle of one world, cached under `out/oracle/`.
pub fn cached_oracle(
    world: &World,
    spec: &ExperimentSpec,
    seed: u64,
    out: &Path,
) -> Result<Vec<OracleTarget>, ExperimentError> {
    let path = oracle_path(world, spec.grid, spec.physics, seed, out);
    if let Some(o) = read_oracle(&path) {
        return Ok(o);
    }
    let o = super::oracle_for(world, spec.physics, spec.grid, seed);
    write_oracle(&path, &o).map_err(|source| ExperimentError::Io { path, source })?;
    Ok(o)
}

/// Runs the experiment into `out` (results under `out/runs/`), in parallel on the current rayon pool.
pub fn run_experiment(
    spec: &ExperimentSpec,
    out: &Path,
    shard: Option<(usize, usize)>,
    progress: &dyn Progress,
) -> Result<ExperimentOutcome, ExperimentError> {
    let provenance = Provenance::current();
    let work = work_list(spec, shard);
    let runs_dir = out.join("runs");
    std::fs::create_dir_all(&runs_dir).map_err(|source| ExperimentError::Io {
        path: runs_dir.clone(),
        source,
    })?;
    let problems = Mutex::new(Vec::new());
    let counts = Mutex::new((0usize, 0usize));
    // Worlds in parallel; each world's arms in parallel after its oracle.
    // (world seed, sweep point) groups in parallel; each group's arms in parallel after its oracle.
    let mut groups: Vec<(u64, usize)> = work.iter().map(|(_, s, p)| (*s, *p)).collect();
    groups.dedup();
    let empty = BTreeMap::new();
    groups
        .par_iter()
        .try_for_each(|&(seed, point)| -> Result<(), ExperimentError> {
            let overrides = spec.points.get(point).unwrap_or(&empty);
            let world = World::load_with(&spec.world, seed, &super::world_overrides(overrides))?;
            let arms: Vec<Arm> = work
                .iter()
                .filter(|(_, s, p)| *s == seed && *p == point)
                .map(|(a, _, _)| *a)
                .collect();
            let pending: Vec<(Arm, RunConfig, PathBuf)> = arms
                .iter()
                .filter_map(|arm| {
                    let config = RunConfig {
                        method: arm.method,
                        settings: arm.settings,
                        episodes: spec.episodes,
                        initial: spec.initial,
                        eval_every: spec.eval_every,
                        grid: spec.grid,
                        physics: spec.physics,
                        world_seed: seed,
                        learner_seed: 0,
                        overrides: overrides.clone(),
                    };
                    let id = RunIdentity::of(&world.name, &config);
                    let path = runs_dir.join(id.file_name());
                    if path.exists() {
                        match check_stored(&path, &id, &provenance) {
                            Ok(_) => {
                                if let Ok(mut c) = counts.lock() {
                                    c.1 += 1;
                                }
                                progress.run_done(arm, true);
                                return None;
                            }
                            Err(problem) => {
                                if let Ok(mut p) = problems.lock() {
                                    p.push(format!("{problem}; moved aside and redone"));
                                }
                                reject(&path);
                            }
                        }
                    }
                    Some((*arm, config, path))
                })
                .collect();
            if pending.is_empty() {
                return Ok(());
            }
            let oracle = cached_oracle(&world, spec, seed, out)?;
            pending
                .par_iter()
                .try_for_each(|(arm, config, path)| -> Result<(), ExperimentError> {
                    let mut observer = progress.observer(&world, config, &oracle);
                    let result =
                        super::run(&world, config, Some(oracle.clone()), observer.as_mut())
                            .map_err(|source| ExperimentError::Run {
                                name: path.display().to_string(),
                                source,
                            })?;
                    if let Some(problem) = observer.on_finish()
                        && let Ok(mut p) = problems.lock()
                    {
                        p.push(problem);
                    }
                    let stored = StoredResult {
                        schema_version: SCHEMA_VERSION,
                        identity: RunIdentity::of(&world.name, config),
                        provenance: provenance.clone(),
                        result,
                    };
                    let bytes = serde_json::to_vec(&stored).map_err(|e| ExperimentError::Io {
                        path: path.clone(),
                        source: std::io::Error::other(e),
                    })?;
                    write_atomic(path, &bytes).map_err(|source| ExperimentError::Io {
                        path: path.clone(),
                        source,
                    })?;
                    if let Ok(mut c) = counts.lock() {
                        c.0 += 1;
                    }
                    progress.run_done(arm, false);
                    Ok(())
                })
        })?;
    let (ran, skipped) = counts.into_inner().unwrap_or((0, 0));
    Ok(ExperimentOutcome {
        ran,
        skipped,
        problems: problems.into_inner().unwrap_or_default(),
    })
}
