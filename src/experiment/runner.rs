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

use super::episode::{DrawnContexts, world_overrides};
use super::limits::{OutOfRange, RUNS};
use super::oracle::{ORACLE_FAMILY, OracleBudget, OracleTarget, oracle_for, oracle_for_contexts};
use super::results::{read_oracle, write_atomic, write_oracle};
use super::seeds::stream_seed;
use super::stored::{Provenance, RunIdentity, SCHEMA_VERSION, StoredResult, check_stored};
use super::{NoObserver, Observer, RunConfig, RunResult};
use crate::learner::method::{Chooses, MethodId};
use crate::learner::registry::Registry;
use crate::learner::{Context, Settings, SurfaceSpec};
use crate::sim::Physics;
use crate::world::{World, WorldError, text_hash};

/// One method under one settings: a curve.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Arm {
    /// Method.
    pub method: MethodId,
    /// Settings.
    pub settings: Settings,
}

impl Arm {
    /// `method:settings`.
    pub fn label(&self) -> String {
        format!("{}:{}", self.method, self.settings.name())
    }

    /// Every arm of `registry` (each method under each of its settings), in order.
    pub fn all(registry: &Registry) -> Vec<Arm> {
        registry
            .arms()
            .into_iter()
            .map(|(method, settings)| Arm { method, settings })
            .collect()
    }

    /// Every arm of the passive methods of `registry` (those that train in the drawn contexts):
    /// what the presets run. The active ones cost hundreds of times more per episode and are
    /// asked for by name (`--methods`).
    pub fn passive(registry: &Registry) -> Vec<Arm> {
        Self::all(registry)
            .into_iter()
            .filter(|a| {
                registry
                    .get(a.method.as_str())
                    .is_ok_and(|e| e.chooses == Chooses::Nothing)
            })
            .collect()
    }

    /// The arms named in `labels` (`method:settings` each, in that order), each at most once.
    pub fn all_named<S: AsRef<str>>(
        registry: &Registry,
        labels: &[S],
    ) -> Result<Vec<Arm>, crate::learner::registry::RegistryError> {
        use crate::learner::registry::RegistryError::RepeatedArm;
        let mut arms: Vec<Arm> = Vec::new();
        for label in labels.iter().map(|l| l.as_ref().trim()) {
            let arm = Self::named(registry, label)?;
            if arms.contains(&arm) {
                return Err(RepeatedArm(label.to_string()));
            }
            arms.push(arm);
        }
        Ok(arms)
    }

    /// The arm named `method:settings` in `registry`.
    pub fn named(
        registry: &Registry,
        label: &str,
    ) -> Result<Arm, crate::learner::registry::RegistryError> {
        registry
            .arm(label)
            .map(|(method, settings)| Arm { method, settings })
    }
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
    /// Runs per (arm, world, point): repeat r = 0, 1, … re-seeds the world's streams, same hills
    /// (see [`super::seeds`]); 1 for the paper's protocol.
    #[serde(default = "one")]
    pub repeats: usize,
}

fn one() -> usize {
    1
}

impl ExperimentSpec {
    /// Runs in all (worlds × `points` sweep points × repeats × arms), checked against [`RUNS`]:
    /// `points` is `self.points.len()` once they are made (counted before, for a sweep).
    pub fn check_runs(&self, points: usize) -> Result<usize, OutOfRange> {
        let (w, r, a) = (self.seeds.len(), self.repeats.max(1), self.arms.len());
        let counts = [w, points.max(1), r, a];
        let n = counts.iter().try_fold(1, |n: usize, &k| n.checked_mul(k));
        let what = "runs (worlds × sweep points × repeats × arms)";
        RUNS.check(what, n.unwrap_or(usize::MAX))
    }
}

/// The presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// The paper: 50 worlds × 400 episodes, every passive arm.
    Paper,
    /// A minute-long check: 4 worlds × 100 episodes, every passive arm.
    Quick,
}

impl Preset {
    /// Every preset.
    pub const ALL: [Preset; 2] = [Preset::Paper, Preset::Quick];

    /// Name in flags and files.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Quick => "quick",
        }
    }

    /// One line for help texts.
    pub fn about(self) -> &'static str {
        match self {
            Preset::Paper => {
                "the paper: 50 worlds × 400 episodes, every passive arm (active arms by --methods)"
            }
            Preset::Quick => {
                "a minute-long check: 4 worlds × 100 episodes, every passive arm (active arms by --methods)"
            }
        }
    }

    /// The preset named `name`, if any.
    pub fn from_name(name: &str) -> Option<Preset> {
        Preset::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The preset's spec, with every passive arm of `registry` ([`Arm::passive`]).
    pub fn spec(self, registry: &Registry) -> ExperimentSpec {
        let (n, episodes) = match self {
            Preset::Paper => (50, 400),
            Preset::Quick => (4, 100),
        };
        ExperimentSpec {
            world: "paper".into(),
            seeds: (1..=n).collect(),
            arms: Arm::passive(registry),
            episodes,
            physics: Physics::Rapier,
            initial: 9,
            eval_every: 10,
            grid: 8,
            points: vec![BTreeMap::new()],
            repeats: 1,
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

/// One run of an experiment: an arm in a world, at a sweep point, in a repeat.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Work {
    /// The arm.
    pub arm: Arm,
    /// World seed.
    pub seed: u64,
    /// Index into [`ExperimentSpec::points`].
    pub point: usize,
    /// Repeat, 0 to [`ExperimentSpec::repeats`] − 1.
    pub repeat: usize,
}

/// The run list in its fixed order (world-major, then point, repeat, arm), and the shard's part of
/// it: a shard K of N takes the worlds with index ≡ K − 1 (mod N), every point, repeat and arm of
/// each, so each world's oracle is computed by one shard only.
pub fn work_list(spec: &ExperimentSpec, shard: Option<(usize, usize)>) -> Vec<Work> {
    let mut work = Vec::new();
    for (i, &seed) in spec.seeds.iter().enumerate() {
        if shard.is_some_and(|(k, n)| i % n != k - 1) {
            continue;
        }
        for point in 0..spec.points.len().max(1) {
            for repeat in 0..spec.repeats.max(1) {
                for arm in &spec.arms {
                    work.push(Work {
                        arm: arm.clone(),
                        seed,
                        point,
                        repeat,
                    });
                }
            }
        }
    }
    work
}

/// Moves an unusable file aside so it is neither used nor lost: to `NAME.rejected`, or
/// `NAME.rejected.2`, `.3`, … when an earlier rejection holds that name.
fn reject(path: &Path) {
    let aside = |k: usize| {
        let mut a = path.as_os_str().to_owned();
        a.push(if k == 1 {
            ".rejected".to_string()
        } else {
            format!(".rejected.{k}")
        });
        PathBuf::from(a)
    };
    if let Some(free) = (1..).map(aside).find(|p| !p.exists()) {
        let _ = std::fs::rename(path, free);
    }
}

/// Progress callbacks of an experiment.
pub trait Progress: Sync {
    /// A run of `arm` finished (or was skipped as complete).
    fn run_done(&self, _arm: &Arm, _skipped: bool) {}
    /// The observer of one run about to start (default: none), given the surfaces its learner
    /// offers. A recorder plugs in here.
    fn observer<'w>(
        &self,
        _world: &'w World,
        _config: &RunConfig,
        _surfaces: &'static [SurfaceSpec],
        _oracle: &[OracleTarget],
    ) -> Box<dyn Observer + 'w> {
        Box::new(NoObserver)
    }
}

/// No progress display.
pub struct Silent;
impl Progress for Silent {}

/// What an oracle cache's key covers besides the world, the grid or contexts and the physics: the
/// search (its budget and landing family) and the build (a fix of the search or the simulators
/// changes the answer).
fn oracle_key_extra(budget: &OracleBudget) -> String {
    let p = Provenance::current();
    format!(
        "{budget:?}|family {ORACLE_FAMILY}|{} {}|{}|{}",
        p.git_commit, p.git_dirty, p.cargo_lock_hash, p.source_hash
    )
}

/// Where the oracle of `world` (drawn with `seed`) for a grid and a physics is cached under `out`:
/// the name carries a hash of the concrete world, the grid, the physics, the search and the build,
/// so a changed world or a new build never reuses a stale oracle.
pub fn oracle_path(world: &World, grid: usize, physics: Physics, seed: u64, out: &Path) -> PathBuf {
    let key = stream_seed(
        0,
        &format!(
            "{}|{grid}|{}|{}",
            world.to_spec().to_toml(),
            physics.name(),
            oracle_key_extra(&OracleBudget::GRID)
        ),
    );
    out.join("oracle").join(format!(
        "{}-seed{seed}-{}-{key:016x}.json",
        world.name,
        physics.name()
    ))
}

/// The oracle of one world's evaluation grid, cached under `out/oracle/` ([`oracle_path`]);
/// `computing` is told the path before a missing one is computed.
pub fn cached_oracle(
    world: &World,
    grid: usize,
    physics: Physics,
    seed: u64,
    out: &Path,
    computing: &dyn Fn(&Path),
) -> Result<Vec<OracleTarget>, ExperimentError> {
    let path = oracle_path(world, grid, physics, seed, out);
    let len = world.evaluation_contexts(grid).len();
    cached(path, len, |path| {
        computing(path);
        oracle_for(world, physics, grid, seed)
    })
}

/// The oracle cached at `path` if it holds `len` targets (one per context it was solved for; a
/// truncated or foreign file is not used), otherwise `compute`d and cached there.
fn cached(
    path: PathBuf,
    len: usize,
    compute: impl FnOnce(&Path) -> Vec<OracleTarget>,
) -> Result<Vec<OracleTarget>, ExperimentError> {
    if let Some(o) = read_oracle(&path).filter(|o| o.len() == len) {
        return Ok(o);
    }
    let o = compute(&path);
    write_oracle(&path, &o).map_err(|source| ExperimentError::Io { path, source })?;
    Ok(o)
}

/// The training oracle of `contexts` in `world` (the cheaper [`OracleBudget::TRAINING`] search),
/// cached under `out/oracle/` by a hash of the concrete world, the physics and the contexts:
/// every passive arm of a world trains in the same contexts and shares one.
pub fn cached_training_oracle(
    world: &World,
    physics: Physics,
    contexts: &[Context],
    seed: u64,
    out: &Path,
) -> Result<Vec<OracleTarget>, ExperimentError> {
    let contexts_json = serde_json::to_string(contexts).map_err(|e| ExperimentError::Io {
        path: out.to_path_buf(),
        source: std::io::Error::other(e),
    })?;
    let key = stream_seed(
        0,
        &format!(
            "{}|{}|{contexts_json}|{}",
            world.to_spec().to_toml(),
            physics.name(),
            oracle_key_extra(&OracleBudget::TRAINING)
        ),
    );
    let path = out.join("oracle").join(format!(
        "training-{}-seed{seed}-{}-{key:016x}.json",
        world.name,
        physics.name()
    ));
    cached(path, contexts.len(), |_| {
        oracle_for_contexts(
            world,
            physics,
            contexts,
            seed,
            "training-oracle",
            &OracleBudget::TRAINING,
        )
    })
}

/// Per episode, the oracle's reward minus the run's.
fn training_regret(result: &RunResult, oracle: &[OracleTarget]) -> Vec<f64> {
    oracle
        .iter()
        .zip(&result.episodes)
        .map(|(o, e)| o.reward - e.reward)
        .collect()
}

/// The contexts a run trained in.
fn trained_in(result: &RunResult) -> Vec<Context> {
    result
        .episodes
        .iter()
        .map(|e| Context {
            target: e.target,
            env: e.env.clone(),
        })
        .collect()
}

/// Runs the experiment into `out` (results under `out/runs/`), in parallel on the current rayon
/// pool, building each arm's learner from `registry`. Each run's result carries its training
/// regret: the oracle of the contexts every passive arm of a world trains in is computed once,
/// before the arms; a method that chooses its contexts gets the oracle of its own after its run.
pub fn run_experiment(
    registry: &Registry,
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
    // What a stopped earlier process left half-written is never read; it is cleared here.
    for dir in [&runs_dir, &out.join("oracle")] {
        super::results::remove_stale_temporaries(dir);
    }
    let problems = Mutex::new(Vec::new());
    let counts = Mutex::new((0usize, 0usize));
    // (world seed, sweep point) groups in parallel; each group's runs in parallel after its
    // oracles (one evaluation oracle per world, one training oracle per repeat's drawn contexts).
    let mut groups: Vec<(u64, usize)> = work.iter().map(|w| (w.seed, w.point)).collect();
    groups.dedup();
    let empty = BTreeMap::new();
    groups
        .par_iter()
        .try_for_each(|&(seed, point)| -> Result<(), ExperimentError> {
            let overrides = spec.points.get(point).unwrap_or(&empty);
            let (world_spec, source_name) =
                World::spec_with(&spec.world, &world_overrides(overrides))?;
            let world_source = format!("{:016x}", text_hash(&world_spec.to_toml()));
            let world = world_spec.check(&source_name, seed)?;
            let pending: Vec<(Arm, RunConfig, PathBuf)> = work
                .iter()
                .filter(|w| w.seed == seed && w.point == point)
                .filter_map(|w| {
                    let config = RunConfig {
                        method: w.arm.method.clone(),
                        settings: w.arm.settings,
                        episodes: spec.episodes,
                        initial: spec.initial,
                        eval_every: spec.eval_every,
                        grid: spec.grid,
                        physics: spec.physics,
                        world_seed: seed,
                        learner_seed: 0,
                        repeat: w.repeat,
                        overrides: overrides.clone(),
                    };
                    let id = RunIdentity::of(&world, &world_source, &config);
                    let path = runs_dir.join(id.file_name());
                    if path.exists() {
                        match check_stored(&path, &id, &provenance) {
                            Ok(_) => {
                                if let Ok(mut c) = counts.lock() {
                                    c.1 += 1;
                                }
                                progress.run_done(&w.arm, true);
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
                    Some((w.arm.clone(), config, path))
                })
                .collect();
            if pending.is_empty() {
                return Ok(());
            }
            let oracle = cached_oracle(&world, spec.grid, spec.physics, seed, out, &|_| {})?;
            // Per repeat with a passive arm pending: the contexts it trains in and their oracle.
            let mut passive_repeats: Vec<usize> = pending
                .iter()
                .filter(|(arm, _, _)| {
                    registry
                        .get(arm.method.as_str())
                        .is_ok_and(|e| e.chooses == Chooses::Nothing)
                })
                .map(|(_, c, _)| c.repeat)
                .collect();
            passive_repeats.sort_unstable();
            passive_repeats.dedup();
            let drawn: BTreeMap<usize, (Vec<Context>, Vec<OracleTarget>)> = passive_repeats
                .par_iter()
                .map(|&r| {
                    let contexts = DrawnContexts::first(&world, seed, r, spec.episodes);
                    let o = cached_training_oracle(&world, spec.physics, &contexts, seed, out)?;
                    Ok((r, (contexts, o)))
                })
                .collect::<Result<_, ExperimentError>>()?;
            pending
                .par_iter()
                .try_for_each(|(arm, config, path)| -> Result<(), ExperimentError> {
                    let run_err = |source| ExperimentError::Run {
                        name: path.display().to_string(),
                        source,
                    };
                    let learner = config.learner(registry, &world).map_err(run_err)?;
                    let mut observer =
                        progress.observer(&world, config, learner.surfaces(), &oracle);
                    let result = super::run(
                        &world,
                        config,
                        learner,
                        Some(oracle.clone()),
                        observer.as_mut(),
                    )
                    .map_err(run_err)?;
                    if let Some(problem) = observer.on_finish()
                        && let Ok(mut p) = problems.lock()
                    {
                        p.push(problem);
                    }
                    let contexts = trained_in(&result);
                    let training_regret = match drawn.get(&config.repeat) {
                        Some((c, o)) if *c == contexts => training_regret(&result, o),
                        _ => training_regret(
                            &result,
                            &cached_training_oracle(&world, spec.physics, &contexts, seed, out)?,
                        ),
                    };
                    let stored = StoredResult {
                        schema_version: SCHEMA_VERSION,
                        identity: RunIdentity::of(&world, &world_source, config),
                        provenance: provenance.clone(),
                        result,
                        training_regret,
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
