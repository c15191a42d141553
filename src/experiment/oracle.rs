//! The oracle: for each evaluation target, the best launch found by direct global optimisation on
//! the noise-free simulator — seeded random candidates on the analytic model, the best few polished
//! by Nelder–Mead (argmin), the finalists re-scored in the run's physics and the winner polished
//! there. Shared by every
//! method of a world; regret = oracle reward − achieved reward.

use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::learner::optimise::{best_of, to_launch, uniform_points, wrap};
use crate::sim::Ballistics;
use crate::task::{Launch, LaunchBounds, RewardWeights, TargetContext};

/// The oracle's answer for one target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OracleTarget {
    /// The target.
    pub target: TargetContext,
    /// Best launch found.
    pub launch: Launch,
    /// Its noise-free reward on the analytic model.
    pub reward_analytic: f64,
    /// Its noise-free reward in the run's physics (the oracle value used for regret).
    pub reward: f64,
}

/// Candidates scored per target before polishing.
pub const CANDIDATES: usize = 3000;
/// Starts polished per target on the analytic model.
pub const POLISHED: usize = 4;
/// Raw candidates re-scored in the run's physics beside the polished ones.
pub const FINALISTS: usize = 16;

struct Neg<'a> {
    act: &'a (dyn Fn(&Launch) -> Launch + Sync),
    sim: &'a dyn Ballistics,
    reward: &'a RewardWeights,
    target: &'a TargetContext,
    bounds: &'a LaunchBounds,
}

impl Neg<'_> {
    fn value(&self, t: &[f64]) -> f64 {
        let b = self.bounds;
        let l = Launch {
            elevation_rad: t[0].clamp(b.elevation_rad.min, b.elevation_rad.max),
            azimuth_rad: wrap(t[1], b.azimuth_rad.min, b.azimuth_rad.width()),
            speed_mps: t[2].clamp(b.speed_mps.min, b.speed_mps.max),
        };
        match self.sim.impact(&(self.act)(&l)) {
            Ok(f) => self.reward.reward(self.target, f.impact_xy(), &l),
            Err(_) => f64::NEG_INFINITY,
        }
    }
}

impl CostFunction for Neg<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        Ok(-self.value(p))
    }
}

fn clamp_to(bounds: &LaunchBounds, p: &[f64]) -> [f64; 3] {
    let b = bounds;
    [
        p[0].clamp(b.elevation_rad.min, b.elevation_rad.max),
        wrap(p[1], b.azimuth_rad.min, b.azimuth_rad.width()),
        p[2].clamp(b.speed_mps.min, b.speed_mps.max),
    ]
}

/// Nelder–Mead from `start` on `neg`'s simulator; the better of start and end.
fn polish(neg: Neg<'_>, start: [f64; 3], start_value: f64, iters: u64) -> ([f64; 3], f64) {
    let step = [0.02, 0.05, 0.05];
    let simplex: Vec<Vec<f64>> = std::iter::once(start.to_vec())
        .chain((0..3).map(|k| {
            let mut v = start.to_vec();
            v[k] += step[k];
            v
        }))
        .collect();
    let bounds = neg.bounds;
    let Ok(nm) = NelderMead::new(simplex).with_sd_tolerance(1e-10) else {
        return (start, start_value);
    };
    let value_of = |p: &[f64]| neg.value(p);
    let run = Executor::new(Neg { ..neg }, nm)
        .configure(|s| s.max_iters(iters))
        .timer(false)
        .run();
    if let Ok(res) = run
        && let Some(p) = res.state().get_best_param()
    {
        let v = value_of(p);
        if v > start_value {
            return (clamp_to(bounds, p), v);
        }
    }
    (start, start_value)
}

/// The best launch for `target`: searched on `analytic` (cheap), then decided and polished on
/// `physics`. Near-optimal shots often just clear a hill, where the two surfaces' microscopic
/// differences decide whether the ball grazes it (README, "Parity"), so the analytic optimum alone
/// can be a graze in rapier: the finalists are re-scored in `physics` and the winner polished there.
pub fn solve_target(
    analytic: &dyn Ballistics,
    physics: &dyn Ballistics,
    bounds: &LaunchBounds,
    reward: &RewardWeights,
    target: &TargetContext,
    act: &(dyn Fn(&Launch) -> Launch + Sync),
    rng: &mut dyn Rng,
) -> OracleTarget {
    fn on<'a>(
        act: &'a (dyn Fn(&Launch) -> Launch + Sync),
        sim: &'a dyn Ballistics,
        reward: &'a RewardWeights,
        target: &'a TargetContext,
        bounds: &'a LaunchBounds,
    ) -> Neg<'a> {
        Neg {
            act,
            sim,
            reward,
            target,
            bounds,
        }
    }
    let on = |sim| on(act, sim, reward, target, bounds);
    let cands = uniform_points(bounds, None, 1.0, CANDIDATES, rng);
    let values: Vec<f64> = cands
        .chunks_exact(3)
        .map(|t| on(analytic).value(t))
        .collect();
    let mut finalists: Vec<[f64; 3]> = best_of(&values, &cands, FINALISTS)
        .into_iter()
        .map(|(p, _)| p)
        .collect();
    for (start, v) in best_of(&values, &cands, POLISHED) {
        finalists.push(polish(on(analytic), start, v, 300).0);
    }
    let mut best = ([0.0; 3], f64::NEG_INFINITY);
    for f in finalists {
        let v = on(physics).value(&f);
        if v > best.1 {
            best = (f, v);
        }
    }
    let (p, v) = polish(on(physics), best.0, best.1, 120);
    let launch = to_launch(&p);
    OracleTarget {
        target: *target,
        launch,
        reward_analytic: on(analytic).value(&p),
        reward: v,
    }
}
