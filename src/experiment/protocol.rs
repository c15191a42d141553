//! The paper's evaluation protocol (Figure 1b): every `eval_every` episodes (and after a run's
//! last episode when its length is not a multiple of it), for each target of
//! the grid (in every evaluation environment), the greedy launch (argmax of the posterior mean),
//! one noise-free shot and its reward; regret against the oracle where one is known.

use serde::{Deserialize, Serialize};

use super::RunError;
use super::oracle::OracleTarget;
use crate::learner::{Context, Learner};
use crate::sim::Ballistics;
use crate::task::Launch;
use crate::world::World;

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
    score(sim, world, contexts, oracle, episode, greedy)
}

/// A checkpoint of the greedy launches `greedy` (one per context, the learner's): one noise-free
/// shot each, its reward and regret.
pub fn score(
    sim: &dyn Ballistics,
    world: &World,
    contexts: &[Context],
    oracle: Option<&[OracleTarget]>,
    episode: usize,
    greedy: Vec<Launch>,
) -> Result<Checkpoint, RunError> {
    let mut rewards = Vec::with_capacity(contexts.len());
    let mut impacts_in_world = Vec::with_capacity(contexts.len());
    // All the grid's shots in one batch (rapier flies them in one physics world).
    let flown: Vec<Launch> = contexts
        .iter()
        .zip(&greedy)
        .map(|(c, l)| world.flown(l, &c.env))
        .collect();
    for ((c, l), f) in contexts.iter().zip(&greedy).zip(sim.impacts(&flown)) {
        let f = f?;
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
