//! A run's learned policy as a thing to use (`fcps policy`). A result file keeps every shot the
//! learner was fed (its episodes) and, in [`PolicyState`], what else loading it back needs: the
//! world's concrete spec (the learner is built from its launch box, target square, reward and
//! environment — never its hills), the hyperparameters each of the learner's models ended with,
//! and where the evaluation stream stood at the last checkpoint.
//!
//! [`Policy::load`] builds a fresh learner of the run's method and settings and feeds it the run's
//! shots in order — refits happen where they happened — so the learner it gets back is the one the
//! run ended with, bit for bit; the hyperparameters it then holds are checked against the saved
//! ones, and a file another build wrote that no longer reproduces is refused, not served.

use std::path::{Path, PathBuf};

use serde::Serialize;

pub use super::episode::PolicyState;
use super::episode::{EpisodeRecord, RunError, RunResult};
use super::limits::{self, MemoryBudget};
use super::seeds::repeat_stream;
use crate::learner::registry::Registry;
use crate::learner::{Context, Learner, ModelState};
use crate::sim::{Flight, Shot};
use crate::task::{EnvContext, Launch, TargetContext};
use crate::world::{World, WorldSpec};

/// Why a policy could not be loaded or asked.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// Its episodes would not fit the memory budget.
    #[error("{path}: {too_big}")]
    Memory {
        /// The result file.
        path: PathBuf,
        /// What the episodes need and the budget.
        too_big: Box<crate::experiment::limits::TooMuchMemory>,
    },
    /// Nothing at the path.
    #[error(
        "{0}: no such run directory or result file (a run writes RUN_DIR/result.json; an experiment OUT/runs/*.json)"
    )]
    NotFound(PathBuf),
    /// A directory without a result file.
    #[error(
        "{0} is not a run directory: it has no result.json (the main run writes one into the directory it names under --out)"
    )]
    NoResult(PathBuf),
    /// Not a regular file.
    #[error("{0} is not a regular file")]
    NotAFile(PathBuf),
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a run's result.
    #[error("{path} is not a run's result file: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A result written before runs kept their learner's state.
    #[error(
        "{0} holds no learner state (it was written before runs kept it): run it again with this build"
    )]
    NoState(PathBuf),
    /// The saved world does not load.
    #[error("the world saved in {path}: {message}")]
    World {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The learner could not be rebuilt or fed.
    #[error("rebuilding the learner of {path}: {source}")]
    Rebuild {
        /// The file.
        path: PathBuf,
        /// Why.
        source: RunError,
    },
    /// The rebuilt learner is not the one the run ended with.
    #[error(
        "the learner rebuilt from {path} is not the one the run ended with ({what}); the file was written by build {written}, this is {this}"
    )]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// What differs.
        what: String,
        /// The writing build's commit, if known.
        written: String,
        /// This build's commit.
        this: String,
    },
    /// A target outside the world's square.
    #[error(
        "target ({x_m}, {y_m}) m is outside the world's target square; allowed: x in [{x_lo}, {x_hi}], y in [{y_lo}, {y_hi}]"
    )]
    TargetOutside {
        /// x given.
        x_m: f64,
        /// y given.
        y_m: f64,
        /// Square.
        x_lo: f64,
        /// Square.
        x_hi: f64,
        /// Square.
        y_lo: f64,
        /// Square.
        y_hi: f64,
    },
    /// An environment context the world does not have.
    #[error("environment context {given:?}: {allowed}")]
    Environment {
        /// Given.
        given: Vec<f64>,
        /// What is allowed.
        allowed: String,
    },
    /// The run had no checkpoint to compare with.
    #[error("{0} has no checkpoint: the grid's greedy launches of a run come from its checkpoints")]
    NoCheckpoint(PathBuf),
}

/// What the loaded learner says of one context.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Advice {
    /// The target.
    pub target: TargetContext,
    /// The environment context (empty for a world without one).
    pub env: Vec<f64>,
    /// The greedy launch.
    pub launch: Launch,
    /// The learner's expected reward of the launch (its posterior mean).
    pub expected_reward: f64,
    /// Its sd (latent: what the learner does not know, without the launch noise).
    pub reward_sd: f64,
    /// The predicted impact point (x, y), metres, for a learner that models it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub impact_m: Option<[f64; 2]>,
    /// Its sd per coordinate, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub impact_sd_m: Option<f64>,
}

/// A run's learner, loaded back.
pub struct Policy {
    /// The result file it came from.
    pub path: PathBuf,
    /// The run.
    pub result: RunResult,
    /// The run's world.
    pub world: World,
    /// The learner as the run ended.
    pub learner: Box<dyn Learner>,
    state: PolicyState,
    eval_word_pos: Option<u128>,
}

/// The shot of an episode as the learner was given it (the flight's trajectory and incidence are
/// not kept, and no learner reads them).
pub fn shot_of(e: &EpisodeRecord) -> Shot {
    Shot {
        commanded: e.commanded,
        realised: e.realised,
        flight: Flight {
            outcome: e.outcome,
            impact_in_world: e.impact_in_world,
            flight_secs: e.flight_secs,
            incidence_rad: None,
            trajectory: None,
        },
    }
}

impl Policy {
    /// Loads the run at `path` (a run directory holding `result.json`, or a result file itself)
    /// and rebuilds its learner with the methods of `registry`.
    pub fn load(registry: &Registry, path: &Path) -> Result<Self, PolicyError> {
        Self::load_within(registry, path, MemoryBudget::from_flag(None))
    }

    /// [`Policy::load`], refusing a run whose episodes would need more memory than `budget` to
    /// replay (checked before the learner is built).
    pub fn load_within(
        registry: &Registry,
        path: &Path,
        budget: MemoryBudget,
    ) -> Result<Self, PolicyError> {
        let file = if path.is_dir() {
            let f = path.join("result.json");
            if !f.exists() {
                return Err(PolicyError::NoResult(path.to_path_buf()));
            }
            f
        } else if path.exists() {
            path.to_path_buf()
        } else {
            return Err(PolicyError::NotFound(path.to_path_buf()));
        };
        if !file.is_file() {
            return Err(PolicyError::NotAFile(file));
        }
        let bytes = std::fs::read(&file).map_err(|source| PolicyError::Io {
            path: file.clone(),
            source,
        })?;
        let result = parse_result(&bytes).map_err(|message| PolicyError::Parse {
            path: file.clone(),
            message,
        })?;
        let Some(state) = result.policy.clone() else {
            return Err(PolicyError::NoState(file));
        };
        // Checked before any work: a position that is not a whole number is a damaged file, not
        // a run without checkpoints.
        let eval_word_pos = match state.eval_word_pos.as_deref() {
            None => None,
            Some(p) => Some(p.parse::<u128>().map_err(|_| PolicyError::Parse {
                path: file.clone(),
                message: format!("policy.eval_word_pos `{p}` is not a whole number"),
            })?),
        };
        let source = file.display().to_string();
        let world = WorldSpec::from_toml(&state.world, &source)
            .and_then(|spec| spec.check(&source, result.config.world_seed))
            .map_err(|e| PolicyError::World {
                path: file.clone(),
                message: e.to_string(),
            })?;
        let rebuild = |source: RunError| PolicyError::Rebuild {
            path: file.clone(),
            source,
        };
        if let Ok(entry) = registry.get(result.config.method.as_str()) {
            limits::check_memory(
                "result file",
                result.episodes.len(),
                limits::RUN_EPISODES,
                entry.name,
                entry.bytes_per_point2,
                1,
                budget,
            )
            .map_err(|too_big| PolicyError::Memory {
                path: file.clone(),
                too_big: Box::new(too_big),
            })?;
        }
        let mut learner = result.config.learner(registry, &world).map_err(rebuild)?;
        for e in &result.episodes {
            let ctx = Context {
                target: e.target,
                env: e.env.clone(),
            };
            learner
                .observe(&ctx, &shot_of(e), e.reward)
                .map_err(|err| rebuild(RunError::Learner(err)))?;
        }
        let now = learner.models();
        if now != state.models {
            let what = describe_difference(&state.models, &now);
            return Err(PolicyError::Mismatch {
                path: file,
                what,
                written: provenance_commit(&bytes),
                this: env!("FCPS_GIT_COMMIT").to_string(),
            });
        }
        Ok(Self {
            path: file,
            result,
            world,
            learner,
            state,
            eval_word_pos,
        })
    }

    /// The context for a target and an environment context (`env` empty for a world without
    /// one), checked against the world.
    pub fn context(&self, x_m: f64, y_m: f64, env: &[f64]) -> Result<Context, PolicyError> {
        let t = &self.world.targets;
        if !(x_m.is_finite() && y_m.is_finite() && t.x_m.contains(x_m) && t.y_m.contains(y_m)) {
            return Err(PolicyError::TargetOutside {
                x_m,
                y_m,
                x_lo: t.x_m.min,
                x_hi: t.x_m.max,
                y_lo: t.y_m.min,
                y_hi: t.y_m.max,
            });
        }
        let env = EnvContext(env.to_vec());
        let ok = match &self.world.environment {
            Some(e) => e.contains(&env),
            None => env.0.is_empty(),
        };
        if !ok {
            let allowed = match &self.world.environment {
                Some(e) => format!(
                    "allowed: {} value(s), within {}",
                    e.dim(),
                    e.bounds()
                        .iter()
                        .map(|i| format!("[{}, {}]", i.min, i.max))
                        .collect::<Vec<_>>()
                        .join(" × ")
                ),
                None => "this world has no environment context: give none".to_string(),
            };
            return Err(PolicyError::Environment {
                given: env.0,
                allowed,
            });
        }
        Ok(Context {
            target: TargetContext { x_m, y_m },
            env,
        })
    }

    /// The greedy launch for `ctx`. A search that draws random candidates draws them from the
    /// run's `policy` stream (seeded from the world seed and repeat): the same answer every
    /// time, not necessarily the grid's at a grid target (that one came from the checkpoint's
    /// own stream: see [`Policy::grid`]).
    pub fn launch_for(&self, ctx: &Context) -> Launch {
        let c = &self.result.config;
        let mut rng = repeat_stream(c.world_seed, c.repeat, "policy");
        self.learner.greedy(ctx, &mut rng)
    }

    /// The grid's contexts and the loaded learner's greedy launches, their searches drawing from
    /// where the evaluation stream stood at the run's last checkpoint: for a run that ended on a
    /// checkpoint (the paper's protocol always does) that checkpoint's launches, again.
    pub fn grid(&self) -> Result<(Vec<Context>, Vec<Launch>), PolicyError> {
        let c = &self.result.config;
        let pos = self
            .eval_word_pos
            .ok_or_else(|| PolicyError::NoCheckpoint(self.path.clone()))?;
        let mut rng = repeat_stream(c.world_seed, c.repeat, "eval");
        rng.set_word_pos(pos);
        let ctxs = self.world.evaluation_contexts(c.grid);
        let launches = self.learner.greedy_many(&ctxs, &mut rng);
        Ok((ctxs, launches))
    }

    /// What the learner expects of `launch` in `ctx`.
    pub fn advice(&self, ctx: &Context, launch: Launch) -> Advice {
        let theta = [launch.elevation_rad, launch.azimuth_rad, launch.speed_mps];
        let specs = self.learner.surfaces();
        let inspection = self.learner.inspect(ctx, &theta).ok();
        let value = |name: &str| {
            inspection
                .as_ref()
                .and_then(|i| i.get(specs, name))
                .and_then(|v| v.first().copied())
                .unwrap_or(f64::NAN)
        };
        let impact = self.learner.impact_prediction(ctx, &launch);
        Advice {
            target: ctx.target,
            env: ctx.env.0.clone(),
            launch,
            expected_reward: value("mean"),
            reward_sd: value("sd"),
            impact_m: impact.map(|i| i.0),
            impact_sd_m: impact.map(|i| i.1),
        }
    }

    /// The saved hyperparameters (checked equal to the loaded learner's).
    pub fn models(&self) -> &[ModelState] {
        &self.state.models
    }
}

/// A run result from a file's bytes: the main run's `result.json` (the result itself) or an
/// experiment's result file (the result under `result`, beside its identity and provenance).
fn parse_result(bytes: &[u8]) -> Result<RunResult, String> {
    let value: serde_json::Value = serde_json::from_slice(bytes).map_err(|e| e.to_string())?;
    let inner = match value.get("result") {
        Some(r) if value.get("identity").is_some() => r.clone(),
        _ => value,
    };
    serde_json::from_value(inner).map_err(|e| e.to_string())
}

/// The commit named in an experiment file's provenance, if it has one.
fn provenance_commit(bytes: &[u8]) -> String {
    serde_json::from_slice::<serde_json::Value>(bytes)
        .ok()
        .and_then(|v| {
            v.get("provenance")
                .and_then(|p| p.get("git_commit"))
                .and_then(|c| c.as_str().map(str::to_string))
        })
        .unwrap_or_else(|| "unknown (a main run's result records none)".to_string())
}

/// What differs between the saved models and the rebuilt ones, in words.
fn describe_difference(saved: &[ModelState], now: &[ModelState]) -> String {
    if saved.len() != now.len() {
        return format!("{} models saved, {} rebuilt", saved.len(), now.len());
    }
    saved
        .iter()
        .zip(now)
        .find(|(a, b)| a != b)
        .map(|(a, b)| {
            if a.name != b.name {
                format!("model `{}` saved, `{}` rebuilt", a.name, b.name)
            } else if a.n != b.n {
                format!(
                    "model `{}` holds {} shots saved, {} rebuilt",
                    a.name, a.n, b.n
                )
            } else {
                format!("model `{}`'s hyperparameters differ", a.name)
            }
        })
        .unwrap_or_else(|| "the models differ".to_string())
}

#[cfg(test)]
mod tests {
    use super::describe_difference;
    use crate::gp::{Gp, GpSpec, InputScaling, PriorMean, Profile, Stationary};
    use crate::learner::ModelState;

    /// A rebuilt learner whose model differs says how: its name (the outcome model's frame), its
    /// shot count or its hyperparameters.
    #[test]
    fn a_differing_model_is_named() {
        let spec = GpSpec {
            kernel: Stationary::new(Profile::SquaredExp, vec![1.0], 1.0),
            noise_sd: 0.1,
            mean: PriorMean::OutputMean,
            scaling: InputScaling::identity(1),
        };
        let gp = Gp::new(spec, &[0.5], nalgebra::DMatrix::from_element(1, 1, 2.0))
            .unwrap_or_else(|e| panic!("{e}"));
        let a = ModelState::of("impact (world x, y)", &gp);
        let b = ModelState::of("impact (along, across the azimuth)", &gp);
        assert_eq!(
            describe_difference(std::slice::from_ref(&a), &[b]),
            "model `impact (world x, y)` saved, `impact (along, across the azimuth)` rebuilt"
        );
        let mut fewer = a.clone();
        fewer.n = 0;
        assert_eq!(
            describe_difference(std::slice::from_ref(&a), &[fewer]),
            "model `impact (world x, y)` holds 1 shots saved, 0 rebuilt"
        );
        let mut refit = a.clone();
        refit.spec.noise_sd = 0.2;
        assert_eq!(
            describe_difference(&[a], &[refit]),
            "model `impact (world x, y)`'s hyperparameters differ"
        );
    }
}
