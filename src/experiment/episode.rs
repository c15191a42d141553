//! One run = one method in one world: episodes 1–`initial` are uniform random launches (as the
//! authors count them; the learner is not asked), every later one asks the learner for its
//! context and launch; each episode draws a target (and an environment), realises the launch
//! noise, flies the shot in the chosen physics and tells the learner. Checkpoints follow the
//! evaluation [`protocol`](super::protocol).

use std::collections::BTreeMap;
use std::time::Instant;

use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::oracle::OracleTarget;
use super::protocol::{Checkpoint, score};
use super::seeds::{self, repeat_stream};
use super::{Observer, Proposal};
use crate::learner::method::{LearnerOverrides, MethodId, OverrideError};
use crate::learner::optimise::to_launch;
use crate::learner::registry::{Registry, RegistryError};
use crate::learner::{Context, Learner, LearnerError, ModelState, Settings};
use crate::sim::{Outcome, Physics, Record, SimError};
use crate::task::{EnvContext, Launch, TargetContext};
use crate::world::World;

/// What defines a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Method.
    pub method: MethodId,
    /// Settings.
    pub settings: Settings,
    /// Episodes in all (initial ones included).
    pub episodes: usize,
    /// Random initial launches (authors: 9).
    pub initial: usize,
    /// Evaluate every this many episodes (paper: 10), and after the last episode when it is not
    /// one of those ([`RunConfig::checkpoint_after`]); 0: never.
    pub eval_every: usize,
    /// Evaluation grid side (paper: 8).
    pub grid: usize,
    /// Physics of training and evaluation shots.
    pub physics: Physics,
    /// Seed of the world's hills (also the root of every stream).
    pub world_seed: u64,
    /// Extra seed mixed into the learner's own stream.
    pub learner_seed: u64,
    /// Repeat of the world (0: its own streams; r > 0 re-seeds targets, initial shots, noise, the
    /// learner and the evaluation candidates, same hills: see [`seeds`]).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub repeat: usize,
    /// Sweep-point parameters (`world.<path>` and `learner.<name>`), empty for a plain run.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub overrides: BTreeMap<String, toml::Value>,
}

impl RunConfig {
    /// Whether the greedy policy is evaluated after `episode` (1-based): at the multiples of
    /// `eval_every` (the paper's every 10), and after the last episode, so that a run whose length
    /// is not a multiple still ends on its final policy; never with `eval_every` = 0.
    pub fn checkpoint_after(&self, episode: usize) -> bool {
        self.eval_every > 0 && (episode.is_multiple_of(self.eval_every) || episode == self.episodes)
    }

    /// A fresh learner for this run from `registry`, its `learner.*` overrides applied.
    pub fn learner(
        &self,
        registry: &Registry,
        world: &World,
    ) -> Result<Box<dyn Learner>, RunError> {
        let overrides = LearnerOverrides::from_overrides(&self.overrides)?;
        Ok(registry.build(self.method.as_str(), self.settings, world, &overrides)?)
    }
}

/// Whether a count is 0 (what serde leaves out of a file).
pub(crate) fn is_zero(r: &usize) -> bool {
    *r == 0
}

/// The `world.*` entries of a sweep point as (path in the world file, value).
pub fn world_overrides(o: &BTreeMap<String, toml::Value>) -> Vec<(String, toml::Value)> {
    o.iter()
        .filter_map(|(k, v)| k.strip_prefix("world.").map(|p| (p.to_string(), v.clone())))
        .collect()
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
    Override(#[from] OverrideError),
    /// The method or its settings are not registered.
    #[error(transparent)]
    Registry(#[from] RegistryError),
    /// The learner handed in is not the configured method's.
    #[error("the run is configured for method `{configured}`, the learner is `{given}`")]
    WrongLearner {
        /// The config's method.
        configured: String,
        /// The learner's name.
        given: &'static str,
    },
    /// A learner chose a context the world does not have.
    #[error(
        "episode {episode}: the learner chose target ({x_m}, {y_m}) m, environment {env:?}; allowed: targets in the world's square, environments in its range"
    )]
    ChosenContext {
        /// The episode.
        episode: usize,
        /// Target x, m.
        x_m: f64,
        /// Target y, m.
        y_m: f64,
        /// Environment context.
        env: Vec<f64>,
    },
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
    /// Where that time went (zero in a result written before it was recorded).
    #[serde(default)]
    pub phase_secs: PhaseSecs,
    /// The learner's CPU-seconds on the run's thread from the start to each checkpoint (one per
    /// checkpoint, after its greedy searches): its choices, its observations (refits included)
    /// and the greedy searches of every checkpoint so far — not the flights. Unmoved by other
    /// processes on the machine, unlike the wall times. Empty where the platform has no
    /// per-thread clock, and in files written before it was recorded.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub learner_cpu_secs: Vec<f64>,
    /// What loading the learned policy back needs beyond the episodes (`fcps policy`); `None`
    /// in files written before it was kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<PolicyState>,
}

/// What a result file keeps for loading its learner back, beyond the episodes (see
/// [`super::policy`], which loads it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyState {
    /// The world's concrete spec (world-file TOML, hills listed).
    pub world: String,
    /// The learner's models and their hyperparameters at the end of the run.
    pub models: Vec<ModelState>,
    /// The evaluation stream's position (in 32-bit words, decimal) when the last checkpoint's
    /// greedy searches began; none for a run without a checkpoint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eval_word_pos: Option<String>,
}

impl PolicyState {
    /// Of `learner` at the end of a run in `world`, the last checkpoint's searches having begun
    /// at word `eval_word_pos` of the evaluation stream.
    pub fn of(world: &World, learner: &dyn Learner, eval_word_pos: Option<u128>) -> Self {
        Self {
            world: world.to_spec().to_toml(),
            models: learner.models(),
            eval_word_pos: eval_word_pos.map(|p| p.to_string()),
        }
    }
}

/// Wall time of a run by phase, seconds (the rest of `wall_secs` is the loop's own work and the
/// observer's).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PhaseSecs {
    /// The learner choosing (context and) launch.
    pub choose: f64,
    /// Training flights.
    pub fly: f64,
    /// The learner taking in a shot (refits included).
    pub observe: f64,
    /// Checkpoints: the greedy launches for the grid and their flights.
    pub checkpoints: f64,
}

impl PhaseSecs {
    /// The phases summed.
    pub fn total(&self) -> f64 {
        self.choose + self.fly + self.observe + self.checkpoints
    }

    /// `self + other`, phase by phase.
    pub fn plus(&self, other: &PhaseSecs) -> PhaseSecs {
        PhaseSecs {
            choose: self.choose + other.choose,
            fly: self.fly + other.fly,
            observe: self.observe + other.observe,
            checkpoints: self.checkpoints + other.checkpoints,
        }
    }
}

/// The contexts a world draws for a run's episodes, in order: the `targets` and `env` streams of
/// the world seed and repeat (every method sees the same ones; a passive learner trains in exactly
/// these).
pub struct DrawnContexts {
    targets: rand_chacha::ChaCha8Rng,
    env: rand_chacha::ChaCha8Rng,
}

impl DrawnContexts {
    /// The stream of a world seed's repeat.
    pub fn new(world_seed: u64, repeat: usize) -> Self {
        Self {
            targets: repeat_stream(world_seed, repeat, "targets"),
            env: repeat_stream(world_seed, repeat, "env"),
        }
    }

    /// The next episode's context in `world`.
    pub fn next(&mut self, world: &World) -> Context {
        let target = TargetContext {
            x_m: self
                .targets
                .random_range(world.targets.x_m.min..=world.targets.x_m.max),
            y_m: self
                .targets
                .random_range(world.targets.y_m.min..=world.targets.y_m.max),
        };
        let env = world
            .environment
            .map_or_else(EnvContext::default, |e| e.draw(&mut self.env));
        Context { target, env }
    }

    /// The first `n` contexts of `world_seed`'s repeat in `world`.
    pub fn first(world: &World, world_seed: u64, repeat: usize, n: usize) -> Vec<Context> {
        let mut s = Self::new(world_seed, repeat);
        (0..n).map(|_| s.next(world)).collect()
    }
}

/// Checks a context a learner chose against the world.
fn check_chosen(world: &World, episode: usize, ctx: &Context) -> Result<(), RunError> {
    let t = &ctx.target;
    let env_ok = match world.environment {
        Some(e) => e.contains(&ctx.env),
        None => ctx.env.0.is_empty(),
    };
    if world.targets.x_m.contains(t.x_m) && world.targets.y_m.contains(t.y_m) && env_ok {
        Ok(())
    } else {
        Err(RunError::ChosenContext {
            episode,
            x_m: t.x_m,
            y_m: t.y_m,
            env: ctx.env.0.clone(),
        })
    }
}

/// Runs one method in one world with `learner` (fresh, of the configured method: see
/// [`RunConfig::learner`]).
pub fn run(
    world: &World,
    config: &RunConfig,
    mut learner: Box<dyn Learner>,
    oracle: Option<Vec<OracleTarget>>,
    observer: &mut dyn Observer,
) -> Result<RunResult, RunError> {
    let started = Instant::now();
    if learner.name() != config.method.as_str() {
        return Err(RunError::WrongLearner {
            configured: config.method.to_string(),
            given: learner.name(),
        });
    }
    let sim = config.physics.backend(world);
    let (seed, r) = (config.world_seed, config.repeat);
    let mut drawn_contexts = DrawnContexts::new(seed, r);
    let mut initial_rng = repeat_stream(seed, r, "initial");
    let mut noise_rng = repeat_stream(seed, r, "noise");
    let mut learner_rng = repeat_stream(
        seed ^ seeds::stream_seed(config.learner_seed, "learner-seed"),
        r,
        "learner",
    );
    let mut eval_rng = repeat_stream(seed, r, "eval");
    let contexts = world.evaluation_contexts(config.grid);
    let mut episodes = Vec::with_capacity(config.episodes);
    let mut checkpoints = Vec::new();
    let mut phase = PhaseSecs::default();
    // The learner's CPU time on this thread: its choices, observations and greedy searches.
    let mut cpu = super::cpu::CpuMeter::default();
    let mut learner_cpu_secs = Vec::new();
    // Where the evaluation stream stood when the last checkpoint's searches began: a loaded
    // policy draws from there and gives that checkpoint's launches again.
    let mut last_eval_pos = None;
    let timed = |slot: &mut f64, t: Instant| *slot += t.elapsed().as_secs_f64();
    let b = world.launch;
    let record_as = if observer.wants_trajectories() {
        Record::Trajectory
    } else {
        Record::ImpactOnly
    };
    for episode in 1..=config.episodes {
        let drawn = drawn_contexts.next(world);
        // The initial stream is drawn every episode, so every method's initial shots coincide.
        let random = to_launch(&[
            initial_rng.random_range(b.elevation_rad.min..=b.elevation_rad.max),
            initial_rng.random_range(b.azimuth_rad.min..b.azimuth_rad.max),
            initial_rng.random_range(b.speed_mps.min..=b.speed_mps.max),
        ]);
        let initial = episode <= config.initial;
        let (ctx, commanded) = if initial {
            (drawn, random)
        } else {
            let t = Instant::now();
            let choice = cpu.time(|| learner.choose(&drawn, &mut learner_rng))?;
            timed(&mut phase.choose, t);
            check_chosen(world, episode, &choice.ctx)?;
            (choice.ctx, choice.launch)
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
        let realised = world.flown(&world.noise.realise(&commanded, &mut noise_rng), &ctx.env);
        let t = Instant::now();
        let mut flight = sim.fly(&realised, record_as)?;
        timed(&mut phase.fly, t);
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
            .reward(&ctx.target, shot.flight.impact_xy(), &commanded);
        let t = Instant::now();
        cpu.time(|| learner.observe(&ctx, &shot, reward))?;
        timed(&mut phase.observe, t);
        let record = EpisodeRecord {
            episode,
            initial,
            target: ctx.target,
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
        if config.checkpoint_after(episode) {
            let t = Instant::now();
            last_eval_pos = Some(eval_rng.get_word_pos());
            let greedy = cpu.time(|| learner.greedy_many(&contexts, &mut eval_rng));
            let cp = score(
                sim.as_ref(),
                world,
                &contexts,
                oracle.as_deref(),
                episode,
                greedy,
            )?;
            timed(&mut phase.checkpoints, t);
            learner_cpu_secs.extend(cpu.secs());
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
        phase_secs: phase,
        learner_cpu_secs,
        policy: Some(PolicyState::of(world, learner.as_ref(), last_eval_pos)),
    })
}
