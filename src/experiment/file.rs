//! Experiment files (TOML): a preset, overrides of its fields, and `[set]` / `[sweep]` parameters
//! that make sweep points. Checked whole before anything runs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::episode::world_overrides;
use super::limits::{EXPERIMENT_EPISODES, OutOfRange, REPEATS, WORLDS};
use super::runner::{Arm, ExperimentSpec, Preset};
use crate::learner::method::{LearnerOverrides, OverrideError};
use crate::learner::registry::{Registry, RegistryError};
use crate::sim::Physics;
use crate::world::{World, WorldError};

/// An experiment file (TOML): a preset to start from, any of its fields replaced, fixed parameters
/// (`[set]`) and swept ones (`[sweep]`, each a list; every combination is a sweep point with its own
/// curve per arm). Parameters are `world.<dotted path in the world file>` (e.g.
/// `world.terrain.cell_m`, `world.hills.height_m`) or `learner.<name>` (see
/// [`crate::learner::method::LEARNER_PARAMS`]).
///
/// ```toml
/// preset = "quick"
/// worlds = 3
/// repeats = 2
/// methods = ["fcps:authors"]
/// [sweep]
/// "learner.kappa" = [0.5, 1.0, 2.0]
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentFile {
    /// `paper` or `quick` (default `quick`).
    #[serde(default)]
    pub preset: Option<String>,
    /// Generator world.
    #[serde(default)]
    pub world: Option<String>,
    /// Number of worlds (seeds 1..=N).
    #[serde(default)]
    pub worlds: Option<u64>,
    /// Explicit seeds (instead of `worlds`).
    #[serde(default)]
    pub seeds: Option<Vec<u64>>,
    /// Episodes per run.
    #[serde(default)]
    pub episodes: Option<usize>,
    /// Runs per (arm, world, point), each with re-seeded targets, initial shots, noise and
    /// learner (default 1).
    #[serde(default)]
    pub repeats: Option<usize>,
    /// Physics.
    #[serde(default)]
    pub physics: Option<Physics>,
    /// Arms, as `method:settings`.
    #[serde(default)]
    pub methods: Option<Vec<String>>,
    /// Parameters fixed for every point.
    #[serde(default)]
    pub set: BTreeMap<String, toml::Value>,
    /// Parameters swept: each a list of values.
    #[serde(default)]
    pub sweep: BTreeMap<String, Vec<toml::Value>>,
}

/// An experiment file that cannot be used: the file and what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("experiment file {}: {problem}", path.display())]
pub struct ExperimentFileError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub problem: FileProblem,
}

/// What is wrong with an experiment file.
#[derive(Debug, thiserror::Error)]
pub enum FileProblem {
    /// It cannot be read.
    #[error("cannot read: {0}")]
    Read(std::io::Error),
    /// It is not valid TOML of the expected shape.
    #[error("{0}")]
    Parse(Box<toml::de::Error>),
    /// No such preset.
    #[error("preset `{0}` is not allowed: paper or quick")]
    Preset(String),
    /// Both `worlds` and `seeds`.
    #[error("give `worlds` or `seeds`, not both")]
    WorldsAndSeeds,
    /// A seed listed twice.
    #[error("seeds lists {0} twice; each world runs once (`repeats` runs it again)")]
    RepeatedSeed(u64),
    /// `seeds = []`.
    #[error("seeds is empty")]
    NoSeeds,
    /// A count out of range.
    #[error(transparent)]
    Range(#[from] OutOfRange),
    /// An unknown arm.
    #[error(transparent)]
    Arm(#[from] RegistryError),
    /// One parameter both fixed and swept.
    #[error("parameter `{0}` is in both [set] and [sweep]; give it in one of them")]
    SetAndSwept(String),
    /// A sweep with no values.
    #[error("sweep `{0}` has no values")]
    EmptySweep(String),
    /// A parameter that is neither `world.` nor `learner.`.
    #[error("parameter `{0}` must start with `world.` or `learner.`")]
    Prefix(String),
    /// A refused `learner.*` parameter.
    #[error(transparent)]
    Learner(#[from] OverrideError),
    /// The world does not load with a sweep point's `world.*` parameters.
    #[error(transparent)]
    World(#[from] WorldError),
}

impl ExperimentSpec {
    /// Reads and checks an experiment file against `registry`; errors name the file and the
    /// field.
    pub fn from_file(path: &Path, registry: &Registry) -> Result<Self, ExperimentFileError> {
        Self::read(path, registry).map_err(|problem| ExperimentFileError {
            path: path.to_path_buf(),
            problem,
        })
    }

    fn read(path: &Path, registry: &Registry) -> Result<Self, FileProblem> {
        let text = crate::input::read_text(path, crate::input::TEXT_FILE_LIMIT)
            .map_err(FileProblem::Read)?;
        let f: ExperimentFile =
            toml::from_str(&text).map_err(|e| FileProblem::Parse(Box::new(e)))?;
        let mut spec = match f.preset.as_deref() {
            None => Preset::Quick.spec(registry),
            Some(name) => Preset::from_name(name)
                .ok_or_else(|| FileProblem::Preset(name.to_string()))?
                .spec(registry),
        };
        if let Some(w) = f.world {
            spec.world = w;
        }
        match (f.worlds, f.seeds) {
            (Some(_), Some(_)) => return Err(FileProblem::WorldsAndSeeds),
            (Some(n), None) => spec.seeds = (1..=WORLDS.check("worlds =", n)?).collect(),
            (None, Some(s)) if !s.is_empty() => {
                // A set, not a scan of the earlier seeds: a file can list millions.
                let mut seen = std::collections::BTreeSet::new();
                if let Some(&k) = s.iter().find(|&&k| !seen.insert(k)) {
                    return Err(FileProblem::RepeatedSeed(k));
                }
                spec.seeds = s
            }
            (None, Some(_)) => return Err(FileProblem::NoSeeds),
            (None, None) => {}
        }
        if let Some(e) = f.episodes {
            spec.episodes = EXPERIMENT_EPISODES.check("episodes =", e)?;
        }
        if let Some(r) = f.repeats {
            spec.repeats = REPEATS.check("repeats =", r)?;
        }
        if let Some(p) = f.physics {
            spec.physics = p;
        }
        if let Some(m) = f.methods {
            spec.arms = Arm::all_named(registry, &m)?;
        }
        if let Some(k) = f.sweep.keys().find(|k| f.set.contains_key(*k)) {
            return Err(FileProblem::SetAndSwept(k.clone()));
        }
        // Counted before they are made: a few long sweeps multiply to more points than memory.
        let n_points = (f.sweep.values())
            .try_fold(1usize, |n, v| n.checked_mul(v.len()))
            .unwrap_or(usize::MAX);
        spec.check_runs(n_points)?;
        let mut points = vec![f.set.clone()];
        for (k, values) in &f.sweep {
            if values.is_empty() {
                return Err(FileProblem::EmptySweep(k.clone()));
            }
            points = points
                .into_iter()
                .flat_map(|p| {
                    values.iter().map(move |v| {
                        let mut q = p.clone();
                        q.insert(k.clone(), v.clone());
                        q
                    })
                })
                .collect();
        }
        for p in &points {
            if let Some(k) = p
                .keys()
                .find(|k| !k.starts_with("world.") && !k.starts_with("learner."))
            {
                return Err(FileProblem::Prefix(k.clone()));
            }
            let o = LearnerOverrides::from_overrides(p)?;
            for arm in &spec.arms {
                o.check_for(registry.get(arm.method.as_str())?)?;
            }
            let seed = spec.seeds.first().copied().unwrap_or(1);
            World::load_with(&spec.world, seed, &world_overrides(p))?;
        }
        spec.points = points;
        Ok(spec)
    }
}
