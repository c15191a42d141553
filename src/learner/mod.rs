//! Learners: one ask/tell trait ([`Learner`]), BO-CPS ([`bocps`]) and FCPS-BO ([`fcps`]); the
//! acquisition optimiser is apart from them ([`optimise`]).
//!
//! Fed by the episode loop (a context to act in, then the shot and its reward); feeds it launches.
//! A learner never sees the hills: only contexts, launches, impact points and rewards.

pub mod bocps;
pub mod fcps;
pub mod optimise;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::gp::GpError;
use crate::sim::Shot;
use crate::task::{EnvContext, Launch, TargetContext};

/// The full context of one episode: where to land (target-type) and what the world is like
/// (environment-type; empty for the paper's cannon).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Context {
    /// Target-type context.
    pub target: TargetContext,
    /// Environment-type context.
    pub env: EnvContext,
}

/// What a learner shows of itself at a set of launches for a context (read-only).
#[derive(Debug, Clone, PartialEq)]
pub struct Inspection {
    /// Posterior mean of the reward at each θ.
    pub mean: Vec<f64>,
    /// Posterior sd of the reward at each θ (latent).
    pub sd: Vec<f64>,
    /// The training acquisition value at each θ.
    pub acquisition: Vec<f64>,
}

/// A learner failed (its model could not absorb a shot).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LearnerError {
    /// The GP refused the data.
    #[error("learner's GP: {0}")]
    Gp(#[from] GpError),
    /// An environment context of the wrong dimension.
    #[error("environment context has {got} values, the learner was built for {expected}")]
    EnvDimension {
        /// The learner's.
        expected: usize,
        /// Given.
        got: usize,
    },
}

/// Checks a context's environment dimension.
pub(crate) fn check_env(ctx: &Context, expected: usize) -> Result<(), LearnerError> {
    if ctx.env.0.len() == expected {
        Ok(())
    } else {
        Err(LearnerError::EnvDimension {
            expected,
            got: ctx.env.0.len(),
        })
    }
}

/// Each `width`-value row of `rows` with `prefix` in front (row-major).
pub(crate) fn prefixed(prefix: &[f64], rows: &[f64], width: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(rows.len() / width * (prefix.len() + width));
    for r in rows.chunks_exact(width) {
        out.extend_from_slice(prefix);
        out.extend_from_slice(r);
    }
    out
}

/// The two settings every method has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Settings {
    /// The authors' settings (DESIGN.md): fixed hyperparameters in their raw units, zero prior
    /// mean, κ = 1 with σ including noise, SE kernel, non-periodic azimuth, DIRECT-sized budgets.
    Authors,
    /// This project's: periodic azimuth, gradient-polished acquisition (see each method).
    Tuned,
}

impl Settings {
    /// Name in flags and files.
    pub fn name(self) -> &'static str {
        match self {
            Settings::Authors => "authors",
            Settings::Tuned => "tuned",
        }
    }
}

/// An ask/tell contextual policy-search learner.
pub trait Learner: Send {
    /// Short name, e.g. `fcps`.
    fn name(&self) -> &'static str;

    /// The environment context to train in. Passive learners (the default) take the one the
    /// world drew; an active learner (ACES) may choose its own, as the active setting allows.
    fn choose_env(&self, drawn: &EnvContext, _rng: &mut dyn Rng) -> EnvContext {
        drawn.clone()
    }

    /// The launch to try next in `ctx` (training: exploration allowed).
    fn propose(&self, ctx: &Context, rng: &mut dyn Rng) -> Launch;

    /// Absorbs the shot made in `ctx` and its reward.
    fn observe(&mut self, ctx: &Context, shot: &Shot, reward: f64) -> Result<(), LearnerError>;

    /// The launch believed best in `ctx` (argmax of the posterior mean).
    fn greedy(&self, ctx: &Context, rng: &mut dyn Rng) -> Launch;

    /// Greedy launches for many contexts (learners that share work across targets override it).
    fn greedy_many(&self, ctxs: &[Context], rng: &mut dyn Rng) -> Vec<Launch> {
        ctxs.iter().map(|c| self.greedy(c, rng)).collect()
    }

    /// Posterior mean and sd of the reward and the acquisition at each θ (row-major m × 3).
    fn inspect(&self, ctx: &Context, thetas: &[f64]) -> Inspection;

    /// Shots observed so far.
    fn n_observed(&self) -> usize;

    /// A copy of the learner as it is now (the viewer inspects copies off the loop's thread).
    fn snapshot(&self) -> Box<dyn Learner>;
}

/// When a learner refits its hyperparameters: after the n-th shot for n = first, 2·first, 4·first, …
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RefitSchedule {
    /// Shots before the first refit (> 0).
    pub first: usize,
}

impl RefitSchedule {
    /// True when a refit is due with `n` shots.
    pub fn due(&self, n: usize) -> bool {
        self.first > 0
            && n >= self.first
            && n.is_multiple_of(self.first)
            && (n / self.first).is_power_of_two()
    }
}

/// The fit used by the tuned settings: each log-parameter within ±1.2 (a factor of 3.3) of the
/// authors' value, the noise sd within [0.01, 0.3] m-reward units, a log-normal prior of sd 0.5
/// centred on the authors' value (MAP), the warm start plus one seeded start, 30 L-BFGS iterations.
/// Measured: with a box of e^±3 the fit at 40 shots picks length scales at the floor and a signal sd
/// at the ceiling — white noise, which the marginal likelihood prefers for rewards this spread
/// on few shots — and the greedy policy collapses until the next refit.
pub fn tuned_fit(authors_log_params: &[f64], seed: u64) -> crate::gp::FitSpec {
    let n = authors_log_params.len();
    let mut log_bounds: Vec<[f64; 2]> = authors_log_params
        .iter()
        .map(|&p| [p - 1.2, p + 1.2])
        .collect();
    log_bounds[n - 1] = [0.01_f64.ln(), 0.3_f64.ln()];
    crate::gp::FitSpec {
        log_bounds,
        priors: authors_log_params
            .iter()
            .map(|&mu| Some(crate::gp::LogNormalPrior { mu, sd: 0.5 }))
            .collect(),
        starts: 1,
        max_iters: 30,
        seed,
    }
}

#[cfg(test)]
mod tests {
    use super::RefitSchedule;

    #[test]
    fn refits_double() {
        let s = RefitSchedule { first: 10 };
        let due: Vec<usize> = (1..=400).filter(|n| s.due(*n)).collect();
        assert_eq!(due, vec![10, 20, 40, 80, 160, 320]);
    }
}
