//! The outcome learner's ridge search: launches whose predicted impact is the target, found by
//! Gauss–Newton steps at fixed elevations from the best screened candidates, for many targets in
//! lockstep.

use super::OutcomeLearner;
use crate::gp::MeanGrad;
use crate::learner::optimise::wrap;
use crate::learner::prefixed;
use crate::task::TargetContext;

/// Elevation bands of the ridge search, and its Gauss–Newton steps: three (a fourth took the
/// best start closer to its target, which the polish after it does anyway; with four, the 50
/// paper worlds' mean regret differed by −0.0011 to +0.0007 at episodes 10, 20, 30, 50 and
/// 100, paired per world, every 95 % interval holding 0).
const BANDS: usize = 16;
const RIDGE_STEPS: usize = 3;
/// A ridge point closer than this to its target (predicted impact, m) takes no further step.
const RIDGE_TOL_M: f64 = 1e-3;

impl OutcomeLearner {
    /// The best of `pts` (by `values`) in each of [`BANDS`] elevation bands (indices into
    /// `pts`, bands in order, empty bands left out).
    pub(super) fn band_starts(&self, pts: &[f64], values: &[f64]) -> Vec<usize> {
        let (lo, width) = (self.sbox.lo[0], self.sbox.width(0));
        let mut best: Vec<Option<usize>> = vec![None; BANDS];
        for (j, th) in pts.chunks_exact(3).enumerate() {
            let band = (((th[0] - lo) / width.max(1e-300)) * BANDS as f64) as usize;
            let slot = &mut best[band.min(BANDS - 1)];
            if slot.is_none_or(|b| values[j] > values[b]) {
                *slot = Some(j);
            }
        }
        best.into_iter().flatten().collect()
    }

    /// Points on the ridge of each target (row-major, 3 per point): from each of its band
    /// starts (indices into `pts`, [`OutcomeLearner::band_starts`]), Gauss–Newton steps in
    /// (azimuth, speed) at that elevation towards a predicted impact on the target (the posterior
    /// mean's Jacobian, steps capped, speed kept in the box). The ridge is thin in θ (two equations
    /// in three unknowns), so random candidates seldom lie on it; along it the penalties and the
    /// variance decide, and the polish takes over. The steps of all targets' runs go in lockstep,
    /// each step's means and Jacobians in one batched call; a start shared by several targets
    /// is evaluated once.
    pub(super) fn ridge_points(
        &self,
        env: &[f64],
        targets: &[TargetContext],
        pts: &[f64],
        starts: &[Vec<usize>],
    ) -> Vec<Vec<f64>> {
        let e = env.len();
        struct Run {
            target: usize,
            x: [f64; 3],
            done: bool,
        }
        let mut runs: Vec<Run> = (starts.iter().enumerate())
            .flat_map(|(target, js)| {
                js.iter().map(move |&j| Run {
                    target,
                    x: [pts[3 * j], pts[3 * j + 1], pts[3 * j + 2]],
                    done: false,
                })
            })
            .collect();
        // The first step's points are candidates: each evaluated once.
        let mut first: Vec<usize> = starts.iter().flatten().copied().collect();
        first.sort_unstable();
        first.dedup();
        let at_first = self.means_and_jacobians(env, &first, |j| &pts[3 * j..3 * j + 3]);
        let first_of = |j: usize| {
            first
                .binary_search(&j)
                .ok()
                .and_then(|u| at_first[u].as_ref())
        };
        let run_starts: Vec<usize> = starts.iter().flatten().copied().collect();
        for step in 0..RIDGE_STEPS {
            let active: Vec<usize> = (0..runs.len()).filter(|&r| !runs[r].done).collect();
            if active.is_empty() {
                break;
            }
            let later = if step == 0 {
                Vec::new()
            } else {
                self.means_and_jacobians(env, &active, |r| &runs[r].x)
            };
            for (u, &r) in active.iter().enumerate() {
                let found = if step == 0 {
                    first_of(run_starts[r])
                } else {
                    later[u].as_ref()
                };
                let run = &mut runs[r];
                let Some((mu, g)) = found else {
                    run.done = true;
                    continue;
                };
                let target = &targets[run.target];
                let res = [mu[0] - target.x_m, mu[1] - target.y_m];
                if res[0].hypot(res[1]) < RIDGE_TOL_M {
                    run.done = true;
                    continue;
                }
                let (j00, j01, j10, j11) =
                    (g[(0, e + 1)], g[(0, e + 2)], g[(1, e + 1)], g[(1, e + 2)]);
                let det = j00 * j11 - j01 * j10;
                if !det.is_finite() || det.abs() < 1e-12 {
                    run.done = true;
                    continue;
                }
                let da = (-(j11 * res[0] - j01 * res[1]) / det).clamp(-0.5, 0.5);
                let dv = (-(-j10 * res[0] + j00 * res[1]) / det).clamp(-1.0, 1.0);
                let x = &mut run.x;
                x[1] = if self.sbox.periodic[1] {
                    wrap(x[1] + da, self.sbox.lo[1], self.sbox.width(1))
                } else {
                    (x[1] + da).clamp(self.sbox.lo[1], self.sbox.hi[1])
                };
                x[2] = (x[2] + dv).clamp(self.sbox.lo[2], self.sbox.hi[2]);
            }
        }
        let mut out = vec![Vec::with_capacity(3 * BANDS); targets.len()];
        for run in runs {
            out[run.target].extend(run.x);
        }
        out
    }

    /// The posterior means of the impact (world x, y) and their Jacobians at the points `point(i)`
    /// for each of `items`, in one batched call; `None` where the point is not finite (or the
    /// call fails).
    fn means_and_jacobians<'p>(
        &self,
        env: &[f64],
        items: &[usize],
        point: impl Fn(usize) -> &'p [f64],
    ) -> Vec<Option<MeanGrad>> {
        let finite: Vec<usize> = (0..items.len())
            .filter(|&u| point(items[u]).iter().all(|v| v.is_finite()))
            .collect();
        let xs: Vec<f64> = (finite.iter())
            .flat_map(|&u| prefixed(env, point(items[u]), 3))
            .collect();
        let mut out: Vec<Option<MeanGrad>> = vec![None; items.len()];
        let Ok(all) = self.gp.means_with_grad_many(self.gp.outputs_ref(), &xs) else {
            return out;
        };
        for (&u, (mut mu, mut g)) in finite.iter().zip(all) {
            let th = point(items[u]);
            self.config
                .frame
                .point_to_world(&mut mu, &mut g, th, env.len());
            out[u] = Some((mu, g));
        }
        out
    }
}
