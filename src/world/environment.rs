//! Environment-type contexts s^e: something about the world that changes what a launch does and
//! varies from episode to episode, known to the learner when it acts. The paper's cannon has none;
//! `speed_factor` (a powder charge that scales the muzzle speed, s^e ∈ [lo, hi]) is the simple one
//! that proves the environment path through the learners and the loop.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::task::{EnvContext, Interval, Launch};

/// An environment of a world file (`[environment]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Environment {
    /// The flown speed is the launch speed times s^e, s^e ~ U[range] each episode.
    SpeedFactor {
        /// Range of the factor (0 < min ≤ max ≤ 10).
        range: Interval,
    },
}

impl Environment {
    /// Dimension of s^e.
    pub fn dim(&self) -> usize {
        1
    }

    /// A context drawn for one episode.
    pub fn draw(&self, rng: &mut dyn Rng) -> EnvContext {
        match *self {
            Environment::SpeedFactor { range } => EnvContext(vec![if range.width() > 0.0 {
                rng.random_range(range.min..=range.max)
            } else {
                range.min
            }]),
        }
    }

    /// The range of each dimension (an active learner searches its contexts there).
    pub fn bounds(&self) -> Vec<Interval> {
        match *self {
            Environment::SpeedFactor { range } => vec![range],
        }
    }

    /// True when `env` is a context of this environment (right dimension, inside the range).
    pub fn contains(&self, env: &EnvContext) -> bool {
        match *self {
            Environment::SpeedFactor { range } => {
                env.0.len() == self.dim() && env.0.iter().all(|v| range.contains(*v))
            }
        }
    }

    /// What the launch becomes in context `env`.
    pub fn act(&self, launch: &Launch, env: &EnvContext) -> Launch {
        match *self {
            Environment::SpeedFactor { .. } => Launch {
                speed_mps: launch.speed_mps * env.0.first().copied().unwrap_or(1.0),
                ..*launch
            },
        }
    }

    /// The learners' length scale per dimension: half the range.
    pub fn length_scales(&self) -> Vec<f64> {
        match *self {
            Environment::SpeedFactor { range } => vec![(0.5 * range.width()).max(1e-3)],
        }
    }

    /// The contexts the evaluation protocol tests each grid target in: the range's ends and middle.
    pub fn evaluation_contexts(&self) -> Vec<EnvContext> {
        match *self {
            Environment::SpeedFactor { range } => {
                [range.min, 0.5 * (range.min + range.max), range.max]
                    .into_iter()
                    .map(|v| EnvContext(vec![v]))
                    .collect()
            }
        }
    }
}
