//! Experiment files (TOML): a preset, overrides of its fields, and `[set]` / `[sweep]` parameters
//! that make sweep points. Checked whole before anything runs.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use super::runner::{ARMS, Arm, ExperimentSpec, Preset};
use crate::sim::Physics;
use crate::world::World;

/// An experiment file (TOML): a preset to start from, any of its fields replaced, fixed parameters
/// (`[set]`) and swept ones (`[sweep]`, each a list; every combination is a sweep point with its own
/// curve per arm). Parameters are `world.<dotted path in the world file>` (e.g.
/// `world.terrain.cell_m`, `world.hills.height_m`) or `learner.<name>` (see
/// [`super::LEARNER_PARAMS`]).
///
/// ```toml
/// preset = "quick"
/// worlds = 3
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

/// The arm named `method:settings`.
pub fn arm_named(name: &str) -> Result<Arm, String> {
    ARMS.iter()
        .find(|a| a.label() == name.trim())
        .copied()
        .ok_or_else(|| {
            format!(
                "unknown arm `{name}`; allowed: {}",
                ARMS.iter().map(Arm::label).collect::<Vec<_>>().join(", ")
            )
        })
}

impl ExperimentSpec {
    /// Reads and checks an experiment file; errors name the file and the field.
    pub fn from_file(path: &Path) -> Result<Self, String> {
        let at = |m: String| format!("experiment file {}: {m}", path.display());
        let text = std::fs::read_to_string(path).map_err(|e| at(format!("cannot read: {e}")))?;
        let f: ExperimentFile = toml::from_str(&text).map_err(|e| at(e.to_string()))?;
        let mut spec = match f.preset.as_deref() {
            None | Some("quick") => Preset::Quick.spec(),
            Some("paper") => Preset::Paper.spec(),
            Some(other) => {
                return Err(at(format!(
                    "preset `{other}` is not allowed: paper or quick"
                )));
            }
        };
        if let Some(w) = f.world {
            spec.world = w;
        }
        match (f.worlds, f.seeds) {
            (Some(_), Some(_)) => return Err(at("give `worlds` or `seeds`, not both".into())),
            (Some(n), None) if (1..=10_000).contains(&n) => spec.seeds = (1..=n).collect(),
            (Some(n), None) => {
                return Err(at(format!(
                    "worlds = {n} is out of range: allowed 1 to 10000"
                )));
            }
            (None, Some(s)) if !s.is_empty() => spec.seeds = s,
            (None, Some(_)) => return Err(at("seeds is empty".into())),
            (None, None) => {}
        }
        if let Some(e) = f.episodes {
            if !(10..=100_000).contains(&e) {
                return Err(at(format!(
                    "episodes = {e} is out of range: allowed 10 to 100000"
                )));
            }
            spec.episodes = e;
        }
        if let Some(p) = f.physics {
            spec.physics = p;
        }
        if let Some(m) = f.methods {
            spec.arms = m
                .iter()
                .map(|n| arm_named(n))
                .collect::<Result<_, _>>()
                .map_err(at)?;
        }
        let mut points = vec![f.set.clone()];
        for (k, values) in &f.sweep {
            if values.is_empty() {
                return Err(at(format!("sweep `{k}` has no values")));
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
            for k in p.keys() {
                if !k.starts_with("world.") && !k.starts_with("learner.") {
                    return Err(at(format!(
                        "parameter `{k}` must start with `world.` or `learner.`"
                    )));
                }
            }
            super::LearnerOverrides::from_overrides(p).map_err(at)?;
            let seed = spec.seeds.first().copied().unwrap_or(1);
            World::load_with(&spec.world, seed, &super::world_overrides(p))
                .map_err(|e| at(e.to_string()))?;
        }
        spec.points = points;
        Ok(spec)
    }
}
