//! The oracle: for each evaluation target, the best launch found by direct global optimisation on
//! the noise-free simulator — seeded random candidates on the analytic model (those its miss bound
//! rules out of the best few not flown), the best few polished by Nelder–Mead (argmin), the
//! finalists re-scored in the run's physics and the winner polished there. Shared by every method
//! of a world; regret = oracle reward − achieved reward. The
//! drivers ([`oracle_for`], [`oracle_for_contexts`]) solve many contexts in parallel.

use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;
use rand::Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::seeds::stream;
use crate::learner::Context;
use crate::learner::optimise::{SearchBox, best_of, to_launch, uniform_points, wrap};
use crate::sim::{Ballistics, Physics};
use crate::task::{Launch, LaunchBounds, RewardWeights, TargetContext};
use crate::world::World;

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
    /// What knowing the physics without the hills buys: the noise-free reward, in the run's
    /// physics and the real world, of the best launch for this target on flat ground (the same
    /// world with its hills removed, solved on the analytic model). Grid oracles only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flat_ground_reward: Option<f64>,
}

/// How hard an oracle searches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OracleBudget {
    /// Random candidates scored on the analytic model.
    pub candidates: usize,
    /// Best starts polished by Nelder–Mead on the analytic model.
    pub polished: usize,
    /// Of those, how many are polished again from a fresh simplex.
    pub restarts: usize,
    /// Nelder–Mead iterations per polish.
    pub iters: u64,
    /// Raw candidates re-scored in the run's physics beside the polished ones.
    pub finalists: usize,
}

impl OracleBudget {
    /// The evaluation grid's oracle (the regret of every checkpoint rests on it).
    pub const GRID: OracleBudget = OracleBudget {
        candidates: CANDIDATES,
        polished: POLISHED,
        restarts: RESTARTS,
        iters: 250,
        finalists: FINALISTS,
    };
    /// The training targets' oracle (hundreds per world, for cumulative training regret): the
    /// landing family does most of the work.
    pub const TRAINING: OracleBudget = OracleBudget {
        candidates: 200,
        polished: 2,
        restarts: 0,
        iters: 120,
        finalists: 2,
    };
}

/// Candidates scored per target before polishing.
pub const CANDIDATES: usize = 1500;
/// Starts polished per target on the analytic model.
pub const POLISHED: usize = 4;
/// Of those, how many are polished a second time from a fresh simplex.
pub const RESTARTS: usize = 1;
/// Rewards this close in both models count as agreeing (no polish in the run's physics).
pub const AGREE: f64 = 1e-4;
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
        let l = to_launch(&clamp_to(self.bounds, t));
        self.score(&l, self.sim.impact(&(self.act)(&l)))
    }

    /// [`Self::value`] of each point, the flights in one batch.
    fn values(&self, ts: &[[f64; 3]]) -> Vec<f64> {
        let launches: Vec<Launch> = ts
            .iter()
            .map(|t| to_launch(&clamp_to(self.bounds, t)))
            .collect();
        let flown: Vec<Launch> = launches.iter().map(|l| (self.act)(l)).collect();
        launches
            .iter()
            .zip(self.sim.impacts(&flown))
            .map(|(l, f)| self.score(l, f))
            .collect()
    }

    /// An upper bound on [`Self::value`] from the simulator's bound on the miss distance, where
    /// it has one (no flight).
    fn bound(&self, t: &[f64]) -> Option<f64> {
        let l = to_launch(&clamp_to(self.bounds, t));
        let target = [self.target.x_m, self.target.y_m];
        let miss = self.sim.impact_distance_bound(&(self.act)(&l), target)?;
        Some(self.reward.reward_bound(miss, &l))
    }

    fn score(&self, l: &Launch, flight: Result<crate::sim::Flight, crate::sim::SimError>) -> f64 {
        match flight {
            Ok(f) => self.reward.reward(self.target, f.impact_xy(), l),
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

/// `p` brought into the launch box: elevation and speed clamped, the azimuth wrapped.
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

/// The analytic value of every candidate (row-major triples) that can be among the `keep` best;
/// the others −∞. The seeds (from `first_seed` on) are flown first; after that a candidate whose
/// bound ([`Neg::bound`]) is below the `keep`-th best value so far is not flown: its value is
/// below that, so it is not among the `keep` best. Those best — the only values the search reads —
/// and their order (ties in index order) are the same as with every candidate flown.
fn screen(neg: &Neg<'_>, cands: &[f64], first_seed: usize, keep: usize) -> Vec<f64> {
    let n = cands.len() / 3;
    let mut values = vec![f64::NEG_INFINITY; n];
    // The `keep` best values so far, best first.
    let mut best: Vec<f64> = Vec::with_capacity(keep + 1);
    for i in (first_seed.min(n)..n).chain(0..first_seed.min(n)) {
        let t = &cands[3 * i..3 * i + 3];
        if keep > 0 && best.len() == keep && neg.bound(t).is_some_and(|b| b < best[keep - 1]) {
            continue;
        }
        let v = neg.value(t);
        values[i] = v;
        let at = best.partition_point(|b| b.total_cmp(&v).is_ge());
        if at < keep {
            best.insert(at, v);
            best.truncate(keep);
        }
    }
    values
}

/// Launches that would land on `target` if nothing were in the way: along the target's azimuth, for
/// `n` elevations across the bounds, the speed of the parabola from the cannon at `cannon_z` through
/// the target at `target_z` (v² = g D² / (2 cos²θ (D tan θ − Δz))), divided by `speed_factor` (the
/// environment's, 1 without). The optimum usually lies on this family — which elevations clear the
/// hills decides where — so these seed the random candidates.
pub fn landing_family(
    bounds: &LaunchBounds,
    target: &TargetContext,
    gravity_mps2: f64,
    cannon_z: f64,
    target_z: f64,
    speed_factor: f64,
    n: usize,
) -> Vec<[f64; 3]> {
    let d = target.x_m.hypot(target.y_m);
    let az = wrap(
        target.y_m.atan2(target.x_m),
        bounds.azimuth_rad.min,
        bounds.azimuth_rad.width(),
    );
    let dz = target_z - cannon_z;
    (0..n)
        .filter_map(|i| {
            let e = bounds.elevation_rad.min
                + bounds.elevation_rad.width() * i as f64 / (n.max(2) - 1) as f64;
            let lift = d * e.tan() - dz;
            if d <= 0.0 || lift <= 0.0 {
                return None;
            }
            let v = (gravity_mps2 * d * d / (2.0 * e.cos().powi(2) * lift)).sqrt() / speed_factor;
            bounds.speed_mps.contains(v).then_some([e, az, v])
        })
        .collect()
}

/// One oracle search: the target, the two simulators, the launch box, the reward, how the
/// environment acts on a launch, and seed launches scored with the random candidates.
#[derive(Clone, Copy)]
pub struct OracleProblem<'a> {
    /// The cheap model searched on.
    pub analytic: &'a dyn Ballistics,
    /// The run's physics, which decides.
    pub physics: &'a dyn Ballistics,
    /// Launch box.
    pub bounds: &'a LaunchBounds,
    /// Reward weights.
    pub reward: &'a RewardWeights,
    /// The target.
    pub target: &'a TargetContext,
    /// The launch flown for a commanded one (the environment's action; identity without one).
    pub act: &'a (dyn Fn(&Launch) -> Launch + Sync),
    /// Extra candidates, e.g. [`landing_family`].
    pub seeds: &'a [[f64; 3]],
}

/// The best launch for `target`: searched on `analytic` (cheap), then decided and polished on
/// `physics`. Near-optimal shots often just clear a hill, where the two surfaces' microscopic
/// differences decide whether the ball grazes it (README, "Parity"), so the analytic optimum alone
/// can be a graze in rapier: the finalists are re-scored in `physics` and the winner polished there.
pub fn solve_target(problem: &OracleProblem<'_>, rng: &mut dyn Rng) -> OracleTarget {
    solve_target_with(problem, &OracleBudget::GRID, rng)
}

/// [`solve_target`] with a given search budget.
pub fn solve_target_with(
    problem: &OracleProblem<'_>,
    budget: &OracleBudget,
    rng: &mut dyn Rng,
) -> OracleTarget {
    let OracleProblem {
        analytic,
        physics,
        bounds,
        reward,
        target,
        act,
        seeds,
    } = *problem;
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
    let mut cands = uniform_points(
        &SearchBox::launch(bounds),
        None,
        1.0,
        budget.candidates,
        rng,
    );
    cands.extend(seeds.iter().flatten());
    let keep = budget.finalists.max(budget.polished);
    let values = screen(&on(analytic), &cands, budget.candidates, keep);
    let mut finalists: Vec<[f64; 3]> = best_of(&values, &cands, 3, budget.finalists)
        .into_iter()
        .map(|(p, _)| [p[0], p[1], p[2]])
        .collect();
    // Polish the best starts, then restart Nelder–Mead from each end point (a fresh simplex
    // escapes the collapsed one's stall); the analytic model is cheap, so this is thorough.
    let mut polished: Vec<([f64; 3], f64)> = best_of(&values, &cands, 3, budget.polished)
        .into_iter()
        .map(|(start, v)| {
            polish(
                on(analytic),
                [start[0], start[1], start[2]],
                v,
                budget.iters,
            )
        })
        .collect();
    polished.sort_by(|a, b| b.1.total_cmp(&a.1));
    for (p, v) in polished.iter_mut().take(budget.restarts) {
        (*p, *v) = polish(on(analytic), *p, *v, budget.iters);
    }
    finalists.extend(polished.iter().map(|(p, _)| *p));
    let mut best = ([0.0; 3], f64::NEG_INFINITY);
    for (f, v) in finalists.iter().zip(on(physics).values(&finalists)) {
        if v > best.1 {
            best = (*f, v);
        }
    }
    // Where the two models agree on the winner (the usual case: a steep, clean landing), the
    // analytic polish already found the physics optimum to within the models' millimetre gap;
    // polish in the physics only where they disagree.
    let (p, v) = if (best.1 - on(analytic).value(&best.0)).abs() < AGREE {
        best
    } else {
        polish(on(physics), best.0, best.1, 60)
    };
    let launch = to_launch(&p);
    OracleTarget {
        target: *target,
        launch,
        reward_analytic: on(analytic).value(&p),
        reward: v,
        flat_ground_reward: None,
    }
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
    let contexts = world.evaluation_contexts(grid);
    let mut oracle = oracle_for_contexts(
        world,
        physics,
        &contexts,
        world_seed,
        "oracle",
        &OracleBudget::GRID,
    );
    for (o, r) in oracle
        .iter_mut()
        .zip(flat_ground_rewards(world, physics, &contexts, world_seed))
    {
        o.flat_ground_reward = r;
    }
    oracle
}

/// Per context, the noise-free reward in `world` (flown in `physics`) of the best launch on flat
/// ground: the oracle of the same world with its hills removed, on the analytic model (a policy
/// that knows the ballistics exactly and nothing of the hills). `None` where the flat world does
/// not load or a flight fails.
pub fn flat_ground_rewards(
    world: &World,
    physics: Physics,
    contexts: &[Context],
    world_seed: u64,
) -> Vec<Option<f64>> {
    let mut spec = world.to_spec();
    spec.hills = crate::world::HillsSpec::Fixed { hill: Vec::new() };
    let Ok(flat) = spec.check(&world.name, world_seed) else {
        return vec![None; contexts.len()];
    };
    let on_flat = oracle_for_contexts(
        &flat,
        Physics::Analytic,
        contexts,
        world_seed,
        "flat-ground",
        &OracleBudget::TRAINING,
    );
    let sim = physics.backend(world);
    let flown: Vec<Launch> = on_flat
        .iter()
        .zip(contexts)
        .map(|(o, c)| world.flown(&o.launch, &c.env))
        .collect();
    on_flat
        .iter()
        .zip(contexts)
        .zip(sim.impacts(&flown))
        .map(|((o, c), flight)| {
            let flight = flight.ok()?;
            Some(
                world
                    .reward
                    .reward(&c.target, flight.impact_xy(), &o.launch),
            )
        })
        .collect()
}

/// The oracle for any contexts of `world`, each from its own stream (`{stream_name}-K`), so the
/// result does not depend on the thread count.
pub fn oracle_for_contexts(
    world: &World,
    physics: Physics,
    contexts: &[Context],
    world_seed: u64,
    stream_name: &str,
    budget: &OracleBudget,
) -> Vec<OracleTarget> {
    let analytic = Physics::Analytic.backend(world);
    let phys = physics.backend(world);
    contexts
        .par_iter()
        .enumerate()
        .map(|(k, c)| {
            let mut rng = stream(world_seed, &format!("{stream_name}-{k}"));
            let act = |l: &Launch| world.flown(l, &c.env);
            let unit = Launch {
                elevation_rad: 0.5,
                azimuth_rad: 0.0,
                speed_mps: 1.0,
            };
            let seeds = landing_family(
                &world.launch,
                &c.target,
                world.gravity_mps2,
                world.ball_start_in_world()[2],
                world.terrain.height(c.target.x_m, c.target.y_m) + world.ball_radius_m,
                world.flown(&unit, &c.env).speed_mps,
                ORACLE_FAMILY,
            );
            let problem = OracleProblem {
                analytic: analytic.as_ref(),
                physics: phys.as_ref(),
                bounds: &world.launch,
                reward: &world.reward,
                target: &c.target,
                act: &act,
                seeds: &seeds,
            };
            solve_target_with(&problem, budget, &mut rng)
        })
        .collect()
}
