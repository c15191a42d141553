//! The episode loop, the paper's evaluation protocol and the run's results.
//!
//! One run = one method in one world: episodes 1–9 are uniform random launches (as the authors
//! count them), every later one asks the learner; each episode draws a target, realises the launch
//! noise, flies the shot in the chosen physics and tells the learner. Every `eval_every` episodes
//! the protocol of the paper's Figure 1b runs: for each target of the 8 × 8 grid, the greedy launch
//! (argmax of the posterior mean), one noise-free shot, its reward. An [`Observer`] sees each shot
//! and each checkpoint (the viewer and the experiment runner plug in there).

pub mod file;
pub mod oracle;
pub mod results;
pub mod runner;
pub mod seeds;

use std::time::Instant;

use rand::RngExt;
use serde::{Deserialize, Serialize};

use crate::learner::bocps::{Bocps, BocpsConfig};
use crate::learner::fcps::{Fcps, FcpsConfig};
use crate::learner::optimise::to_launch;
use crate::learner::{Context, Learner, LearnerError, Settings};
use crate::sim::{Ballistics, Outcome, Physics, Record, SimError, TrajectorySample};
use crate::task::{EnvContext, Launch, TargetContext};
use crate::world::World;
use oracle::OracleTarget;
use seeds::stream;

/// The methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// BO-CPS: GP of reward over (target, θ).
    Bocps,
    /// FCPS-BO: impact points re-scored per target, GP over θ.
    Fcps,
}

impl Method {
    /// Name in flags and files.
    pub fn name(self) -> &'static str {
        match self {
            Method::Bocps => "bocps",
            Method::Fcps => "fcps",
        }
    }

    /// A fresh learner.
    pub fn learner(
        self,
        settings: Settings,
        world: &World,
    ) -> Result<Box<dyn Learner>, LearnerError> {
        self.learner_with(settings, world, &LearnerOverrides::default())
    }

    /// A fresh learner with some settings replaced.
    pub fn learner_with(
        self,
        settings: Settings,
        world: &World,
        o: &LearnerOverrides,
    ) -> Result<Box<dyn Learner>, LearnerError> {
        let env = world.env_length_scales();
        Ok(match self {
            Method::Bocps => {
                let mut c = BocpsConfig::new(settings, &env);
                o.apply(&mut c.kappa, &mut c.gp);
                Box::new(Bocps::new(c, world.launch)?)
            }
            Method::Fcps => {
                let mut c = FcpsConfig::new(settings, &env);
                o.apply(&mut c.kappa, &mut c.gp);
                Box::new(Fcps::new(c, world.launch, world.targets, world.reward)?)
            }
        })
    }
}

/// Learner settings a sweep may replace (`learner.kappa`, `learner.noise_sd`, `learner.signal_sd`,
/// `learner.length_scale_scale` — a factor on every length scale).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LearnerOverrides {
    /// UCB κ.
    pub kappa: Option<f64>,
    /// GP noise sd.
    pub noise_sd: Option<f64>,
    /// GP signal sd.
    pub signal_sd: Option<f64>,
    /// Factor on every length scale.
    pub length_scale_scale: Option<f64>,
}

/// The learner parameters a sweep accepts.
pub const LEARNER_PARAMS: [&str; 4] = ["kappa", "noise_sd", "signal_sd", "length_scale_scale"];

impl LearnerOverrides {
    /// From the `learner.*` entries of a sweep point; an unknown name or a value that is not a
    /// finite positive number is an error naming it.
    pub fn from_overrides(
        o: &std::collections::BTreeMap<String, toml::Value>,
    ) -> Result<Self, String> {
        let mut out = Self::default();
        for (k, v) in o {
            let Some(name) = k.strip_prefix("learner.") else {
                continue;
            };
            let x = v
                .as_float()
                .or_else(|| v.as_integer().map(|i| i as f64))
                .filter(|x| x.is_finite() && *x > 0.0)
                .ok_or_else(|| format!("`{k}` = {v}: allowed a finite number > 0"))?;
            match name {
                "kappa" => out.kappa = Some(x),
                "noise_sd" => out.noise_sd = Some(x),
                "signal_sd" => out.signal_sd = Some(x),
                "length_scale_scale" => out.length_scale_scale = Some(x),
                _ => {
                    return Err(format!(
                        "unknown learner parameter `{k}`; allowed: learner.{}",
                        LEARNER_PARAMS.join(", learner.")
                    ));
                }
            }
        }
        Ok(out)
    }

    fn apply(&self, kappa: &mut f64, gp: &mut crate::gp::GpSpec) {
        if let Some(k) = self.kappa {
            *kappa = k;
        }
        if let Some(n) = self.noise_sd {
            gp.noise_sd = n;
        }
        if let Some(sd) = self.signal_sd {
            gp.kernel.signal_sd = sd;
        }
        if let Some(f) = self.length_scale_scale {
            for l in &mut gp.kernel.length_scales {
                *l *= f;
            }
        }
    }
}

/// The `world.*` entries of a sweep point as (path in the world file, value).
pub fn world_overrides(
    o: &std::collections::BTreeMap<String, toml::Value>,
) -> Vec<(String, toml::Value)> {
    o.iter()
        .filter_map(|(k, v)| k.strip_prefix("world.").map(|p| (p.to_string(), v.clone())))
        .collect()
}

/// What defines a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Method.
    pub method: Method,
    /// Settings.
    pub settings: Settings,
    /// Episodes in all (initial ones included).
    pub episodes: usize,
    /// Random initial launches (authors: 9).
    pub initial: usize,
    /// Evaluate every this many episodes (paper: 10).
    pub eval_every: usize,
    /// Evaluation grid side (paper: 8).
    pub grid: usize,
    /// Physics of training and evaluation shots.
    pub physics: Physics,
    /// Seed of the world's hills (also the root of every stream).
    pub world_seed: u64,
    /// Extra seed mixed into the learner's own stream.
    pub learner_seed: u64,
    /// Sweep-point parameters (`world.<path>` and `learner.<name>`), empty for a plain run.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub overrides: std::collections::BTreeMap<String, toml::Value>,
}

/// One training episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// 1-based episode number.
    pub episode: usize,
    /// True for the random initial launches.
    pub initial: bool,
    /// The episode's target.
    pub target: TargetContext,
    /// The episode's environment context (empty for the paper's cannon).
    pub env: EnvContext,
    /// Commanded launch.
    pub commanded: Launch,
    /// Realised launch.
    pub realised: Launch,
    /// Outcome.
    pub outcome: Outcome,
    /// Impact point, world frame.
    pub impact_in_world: [f64; 3],
    /// Flight time, s.
    pub flight_secs: f64,
    /// Reward for the episode's target.
    pub reward: f64,
}

/// One evaluation checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// After this many episodes.
    pub episode: usize,
    /// Mean reward over the grid.
    pub mean_reward: f64,
    /// Mean regret over the grid, if an oracle is known.
    pub mean_regret: Option<f64>,
    /// Each grid target's reward (row-major by y).
    pub rewards: Vec<f64>,
    /// Each grid target's greedy launch.
    pub greedy: Vec<Launch>,
    /// Where each greedy launch landed (world frame, the run's physics).
    #[serde(default)]
    pub impacts_in_world: Vec<[f64; 3]>,
}

/// What the learner chose in one episode, before the shot is flown and observed.
#[derive(Debug, Clone, Copy)]
pub struct Proposal<'a> {
    /// 1-based episode number.
    pub episode: usize,
    /// True for the random initial launches (the learner did not choose).
    pub initial: bool,
    /// The episode's context.
    pub ctx: &'a Context,
    /// The commanded launch.
    pub commanded: &'a Launch,
}

/// Hooks into the loop; every method has a no-op default.
pub trait Observer {
    /// True if the observer wants each training flight's sampled trajectory
    /// ([`Observer::on_trajectory`]); recording it does not change the flight.
    fn wants_trajectories(&self) -> bool {
        false
    }
    /// After the launch is chosen and before the shot is flown: the learner still holds the
    /// posterior it chose with.
    fn on_proposal(&mut self, _proposal: &Proposal<'_>, _learner: &dyn Learner) {}
    /// The sampled trajectory of a training shot, just before [`Observer::on_shot`] (only if
    /// [`Observer::wants_trajectories`]).
    fn on_trajectory(&mut self, _episode: usize, _samples: &[TrajectorySample]) {}
    /// After each training shot.
    fn on_shot(&mut self, _record: &EpisodeRecord, _learner: &dyn Learner) {}
    /// After each checkpoint.
    fn on_checkpoint(&mut self, _checkpoint: &Checkpoint, _learner: &dyn Learner) {}
    /// The run completed; the observer closes what it holds and returns a problem worth a
    /// warning, if any (a recording that could not be delivered).
    fn on_finish(&mut self) -> Option<String> {
        None
    }
}

/// Two observers in turn.
pub struct Tee<'a, 'b>(pub &'a mut dyn Observer, pub &'b mut dyn Observer);

impl Observer for Tee<'_, '_> {
    fn wants_trajectories(&self) -> bool {
        self.0.wants_trajectories() || self.1.wants_trajectories()
    }
    fn on_proposal(&mut self, p: &Proposal<'_>, learner: &dyn Learner) {
        self.0.on_proposal(p, learner);
        self.1.on_proposal(p, learner);
    }
    fn on_trajectory(&mut self, episode: usize, samples: &[TrajectorySample]) {
        self.0.on_trajectory(episode, samples);
        self.1.on_trajectory(episode, samples);
    }
    fn on_shot(&mut self, record: &EpisodeRecord, learner: &dyn Learner) {
        self.0.on_shot(record, learner);
        self.1.on_shot(record, learner);
    }
    fn on_checkpoint(&mut self, checkpoint: &Checkpoint, learner: &dyn Learner) {
        self.0.on_checkpoint(checkpoint, learner);
        self.1.on_checkpoint(checkpoint, learner);
    }
    fn on_finish(&mut self) -> Option<String> {
        match (self.0.on_finish(), self.1.on_finish()) {
            (Some(a), Some(b)) => Some(format!("{a}; {b}")),
            (a, b) => a.or(b),
        }
    }
}

/// An observer that does nothing.
pub struct NoObserver;
impl Observer for NoObserver {}

/// A failed run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The simulator refused a launch.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The learner failed.
    #[error(transparent)]
    Learner(#[from] LearnerError),
    /// A sweep parameter is not allowed.
    #[error("sweep parameter: {0}")]
    Config(String),
}

/// A finished run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// Its configuration.
    pub config: RunConfig,
    /// World name.
    pub world: String,
    /// Every training episode.
    pub episodes: Vec<EpisodeRecord>,
    /// Every checkpoint.
    pub checkpoints: Vec<Checkpoint>,
    /// Oracle per grid target, if computed.
    pub oracle: Option<Vec<OracleTarget>>,
    /// Wall time of the episodes and checkpoints, seconds.
    pub wall_secs: f64,
}

/// The evaluation contexts of a world: every grid target in every evaluation environment
/// (environment-major; just the grid for the paper's cannon).
pub fn evaluation_contexts(world: &World, grid: usize) -> Vec<Context> {
    let targets = world.target_grid(grid);
    world
        .evaluation_envs()
        .into_iter()
        .flat_map(|env| {
            targets.iter().map(move |t| Context {
                target: *t,
                env: env.clone(),
            })
        })
        .collect()
}

/// The launch a world flies for `launch` in `env` (its environment acts, if it has one).
pub fn flown(world: &World, launch: &Launch, env: &EnvContext) -> Launch {
    world.environment.map_or(*launch, |e| e.act(launch, env))
}

/// The paper's evaluation: greedy launches for all contexts, one noise-free shot each.
pub fn evaluate(
    learner: &dyn Learner,
    sim: &dyn Ballistics,
    world: &World,
    contexts: &[Context],
    oracle: Option<&[OracleTarget]>,
    episode: usize,
    rng: &mut dyn rand::Rng,
) -> Result<Checkpoint, RunError> {
    let greedy = learner.greedy_many(contexts, rng);
    let mut rewards = Vec::with_capacity(contexts.len());
    let mut impacts_in_world = Vec::with_capacity(contexts.len());
    for (c, l) in contexts.iter().zip(&greedy) {
        let f = sim.impact(&flown(world, l, &c.env))?;
        rewards.push(world.reward.reward(&c.target, f.impact_xy(), l));
        impacts_in_world.push(f.impact_in_world);
    }
    let mean_reward = rewards.iter().sum::<f64>() / rewards.len().max(1) as f64;
    let mean_regret = oracle.map(|o| {
        o.iter()
            .zip(&rewards)
            .map(|(o, r)| o.reward - r)
            .sum::<f64>()
            / rewards.len().max(1) as f64
    });
    Ok(Checkpoint {
        episode,
        mean_reward,
        mean_regret,
        rewards,
        greedy,
        impacts_in_world,
    })
}

/// Runs one method in one world.
pub fn run(
    world: &World,
    config: &RunConfig,
    oracle: Option<Vec<OracleTarget>>,
    observer: &mut dyn Observer,
) -> Result<RunResult, RunError> {
    let started = Instant::now();
    let sim = config.physics.backend(world);
    let overrides =
        LearnerOverrides::from_overrides(&config.overrides).map_err(RunError::Config)?;
    let mut learner = config
        .method
        .learner_with(config.settings, world, &overrides)?;
    let seed = config.world_seed;
    let (mut targets_rng, mut initial_rng, mut noise_rng) = (
        stream(seed, "targets"),
        stream(seed, "initial"),
        stream(seed, "noise"),
    );
    let mut learner_rng = stream(
        seed ^ seeds::stream_seed(config.learner_seed, "learner-seed"),
        "learner",
    );
    let mut eval_rng = stream(seed, "eval");
    let mut env_rng = stream(seed, "env");
    let contexts = evaluation_contexts(world, config.grid);
    let mut episodes = Vec::with_capacity(config.episodes);
    let mut checkpoints = Vec::new();
    let b = world.launch;
    let record_as = if observer.wants_trajectories() {
        Record::Trajectory
    } else {
        Record::ImpactOnly
    };
    for episode in 1..=config.episodes {
        let target = TargetContext {
            x_m: targets_rng.random_range(world.targets.x_m.min..=world.targets.x_m.max),
            y_m: targets_rng.random_range(world.targets.y_m.min..=world.targets.y_m.max),
        };
        let env = world
            .environment
            .map_or_else(EnvContext::default, |e| e.draw(&mut env_rng));
        let ctx = Context {
            target,
            env: learner.choose_env(&env, &mut learner_rng),
        };
        // The initial stream is drawn every episode, so every method's initial shots coincide.
        let random = to_launch(&[
            initial_rng.random_range(b.elevation_rad.min..=b.elevation_rad.max),
            initial_rng.random_range(b.azimuth_rad.min..b.azimuth_rad.max),
            initial_rng.random_range(b.speed_mps.min..=b.speed_mps.max),
        ]);
        let initial = episode <= config.initial;
        let commanded = if initial {
            random
        } else {
            learner.propose(&ctx, &mut learner_rng)
        };
        observer.on_proposal(
            &Proposal {
                episode,
                initial,
                ctx: &ctx,
                commanded: &commanded,
            },
            learner.as_ref(),
        );
        // Noise, then the environment, act on the commanded launch; the shot records the result.
        let realised = flown(
            world,
            &world.noise.realise(&commanded, &mut noise_rng),
            &ctx.env,
        );
        let mut flight = sim.fly(&realised, record_as)?;
        if let Some(samples) = flight.trajectory.take() {
            observer.on_trajectory(episode, &samples);
        }
        let shot = crate::sim::Shot {
            commanded,
            realised,
            flight,
        };
        let reward = world
            .reward
            .reward(&target, shot.flight.impact_xy(), &commanded);
        learner.observe(&ctx, &shot, reward)?;
        let record = EpisodeRecord {
            episode,
            initial,
            target,
            env: ctx.env.clone(),
            commanded,
            realised: shot.realised,
            outcome: shot.flight.outcome,
            impact_in_world: shot.flight.impact_in_world,
            flight_secs: shot.flight.flight_secs,
            reward,
        };
        observer.on_shot(&record, learner.as_ref());
        episodes.push(record);
        if config.eval_every > 0 && episode % config.eval_every == 0 {
            let cp = evaluate(
                learner.as_ref(),
                sim.as_ref(),
                world,
                &contexts,
                oracle.as_deref(),
                episode,
                &mut eval_rng,
            )?;
            observer.on_checkpoint(&cp, learner.as_ref());
            checkpoints.push(cp);
        }
    }
    Ok(RunResult {
        config: config.clone(),
        world: world.name.clone(),
        episodes,
        checkpoints,
        oracle,
        wall_secs: started.elapsed().as_secs_f64(),
    })
}

/// Launches of the landing family seeded per oracle target.
pub const ORACLE_FAMILY: usize = 60;

/// The oracle for every evaluation context of `world` (analytic search, decided in `physics`).
/// Contexts are solved in parallel, each from its own stream (`oracle-K`), so the result does not
/// depend on the thread count.
pub fn oracle_for(
    world: &World,
    physics: Physics,
    grid: usize,
    world_seed: u64,
) -> Vec<OracleTarget> {
    oracle_for_contexts(
        world,
        physics,
        &evaluation_contexts(world, grid),
        world_seed,
        "oracle",
        &oracle::OracleBudget::GRID,
    )
}

/// The oracle for any contexts of `world`, each from its own stream (`{stream_name}-K`), so the
/// result does not depend on the thread count.
pub fn oracle_for_contexts(
    world: &World,
    physics: Physics,
    contexts: &[Context],
    world_seed: u64,
    stream_name: &str,
    budget: &oracle::OracleBudget,
) -> Vec<OracleTarget> {
    use rayon::prelude::*;
    let analytic = Physics::Analytic.backend(world);
    let phys = physics.backend(world);
    contexts
        .par_iter()
        .enumerate()
        .map(|(k, c)| {
            let mut rng = stream(world_seed, &format!("{stream_name}-{k}"));
            let act = |l: &Launch| flown(world, l, &c.env);
            let unit = Launch {
                elevation_rad: 0.5,
                azimuth_rad: 0.0,
                speed_mps: 1.0,
            };
            let seeds = oracle::landing_family(
                &world.launch,
                &c.target,
                world.gravity_mps2,
                world.ball_start_in_world()[2],
                world.terrain.height(c.target.x_m, c.target.y_m) + world.ball_radius_m,
                flown(world, &unit, &c.env).speed_mps,
                ORACLE_FAMILY,
            );
            let problem = oracle::OracleProblem {
                analytic: analytic.as_ref(),
                physics: phys.as_ref(),
                bounds: &world.launch,
                reward: &world.reward,
                target: &c.target,
                act: &act,
                seeds: &seeds,
            };
            oracle::solve_target_with(&problem, budget, &mut rng)
        })
        .collect()
}
