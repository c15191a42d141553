//! The outcome learner's search over θ for many targets at once: a shared screen of candidates
//! by the mean part of E[R], per target its best candidates and points on its ridge, all scored
//! in full in one batch, and the polishes of all targets in lockstep.

use nalgebra::DMatrix;
use rand::Rng;

use super::{OutcomeLearner, RewardObjective, reward_moments};
use crate::learner::lockstep::{ManyObjective, Start, polish_lockstep};
use crate::learner::optimise::{
    Search, SearchBox, maximise, to_array, to_launch, uniform_points, wrap,
};
use crate::learner::prefixed;
use crate::task::{Launch, TargetContext};

/// The objectives of several targets in one environment, evaluated together: one batched
/// prediction ([`Gp::predict_with_grad_many`]) for all points, each scored for its own target.
struct RewardObjectives<'a> {
    per_target: Vec<RewardObjective<'a>>,
}

impl ManyObjective for RewardObjectives<'_> {
    fn value_grads(&self, problems: &[usize], points: &[f64]) -> Vec<(f64, Vec<f64>)> {
        let Some(first) = self.per_target.first() else {
            return Vec::new();
        };
        match first
            .gp
            .predict_with_grad_many(&prefixed(first.env, points, 3))
        {
            Ok(ps) => ps
                .iter()
                .zip(problems)
                .zip(points.chunks_exact(3))
                .map(|((p, &t), th)| self.per_target[t].scored(p, th))
                .collect(),
            Err(_) => vec![(f64::NEG_INFINITY, vec![0.0; 3]); problems.len()],
        }
    }
}

impl OutcomeLearner {
    /// The best launches for `targets` sharing one environment context, maximising E[R] + κ·sd[R]
    /// (κ = 0: greedy). The prediction does not depend on the target, so one candidate set serves
    /// them all: uniform candidates and the stored shots' launches in this environment (a real shot
    /// that landed near a target is a good start), scored first by the mean part of E[R] alone
    /// (one kernel matrix, means only); each target's [`KEEP`] best are then scored in full —
    /// their variances from the same kernel matrix, once per candidate however many targets keep
    /// it — with its ridge points (one batched prediction for all targets), and the best `polish`
    /// of those polished with gradients. A search other than `Polished` runs per target.
    pub(super) fn best_in_env(
        &self,
        env: &[f64],
        targets: &[TargetContext],
        kappa: f64,
        search: Search,
        rng: &mut dyn Rng,
    ) -> Vec<Launch> {
        let Search::Polished {
            candidates,
            polish,
            iters,
        } = search
        else {
            return targets
                .iter()
                .map(|t| {
                    let obj = self.objective(env, *t, kappa);
                    to_launch(&maximise(&obj, &self.sbox, &search, &[], rng).0)
                })
                .collect();
        };
        let mut pts = uniform_points(&self.sbox, None, 1.0, candidates.max(1), rng);
        let fresh = pts.len();
        let own: Vec<usize> = (self.shots.iter().enumerate())
            .filter(|(_, s)| s.env == env)
            .map(|(k, _)| k)
            .collect();
        for &k in &own {
            pts.extend(to_array(&self.shots[k].commanded));
        }
        let m = pts.len() / 3;
        // One kernel matrix for the screen and for the full scores of the kept candidates; the
        // stored launches' columns from K(X, X) where it is kept.
        let kt = match self.self_cross() {
            Some(k0) => {
                let uniform = prefixed(env, &pts[..fresh], 3);
                self.gp.cross_raw_and_training(&uniform, k0, &own)
            }
            None => self.gp.cross_raw(&prefixed(env, &pts, 3)),
        };
        let Ok((kt, mut mean)) = kt.and_then(|kt| self.gp.means_of(&kt).map(|mean| (kt, mean)))
        else {
            return vec![to_launch(&pts); targets.len()];
        };
        let frame = self.config.frame;
        frame.means_to_world(&mut mean, &pts);
        // Per target: the best screened candidates (indices into `pts`), and points on its ridge
        // (launches whose predicted impact is the target) started from the best candidate of
        // each elevation band; the posterior means and Jacobians where ridges start are computed
        // once however many targets start there.
        let mut starts_at: Vec<Option<MeanGrad>> = vec![None; m];
        let mut kept: Vec<Vec<usize>> = Vec::with_capacity(targets.len());
        let mut ridges: Vec<Vec<f64>> = Vec::with_capacity(targets.len());
        for t in targets {
            let v: Vec<f64> = (0..m)
                .map(|j| {
                    let mu = [mean[(0, j)], mean[(1, j)]];
                    reward_moments(&self.reward, t, mu, 0.0, &pts[3 * j..3 * j + 3]).0
                })
                .collect();
            // The KEEP best in order: a partial selection, then a sort of those alone.
            let mut idx: Vec<usize> = (0..m).collect();
            let by_value = |a: &usize, b: &usize| v[*b].total_cmp(&v[*a]).then(a.cmp(b));
            if m > KEEP {
                idx.select_nth_unstable_by(KEEP, by_value);
                idx.truncate(KEEP);
            }
            idx.sort_by(by_value);
            ridges.push(self.ridge_points(env, t, &pts, &v, &mut starts_at));
            kept.push(idx);
        }
        // The kept candidates' variances, each once however many targets keep it (its mean is
        // the screen's), and the ridge points' in the same product with the factor, as one
        // `predict` took them before (never the few-column path: the union alone has KEEP).
        let mut union: Vec<usize> = kept.iter().flatten().copied().collect();
        union.sort_unstable();
        union.dedup();
        let mut slot = vec![usize::MAX; m];
        for (k, &j) in union.iter().enumerate() {
            slot[j] = k;
        }
        let all_ridges: Vec<f64> = ridges.iter().flatten().copied().collect();
        let Ok(rk) = self.gp.cross_raw(&prefixed(env, &all_ridges, 3)) else {
            return vec![to_launch(&pts); targets.len()];
        };
        let mut both = DMatrix::zeros(kt.nrows(), union.len() + rk.ncols());
        for (k, &j) in union.iter().enumerate() {
            both.set_column(k, &kt.column(j));
        }
        both.columns_mut(union.len(), rk.ncols()).copy_from(&rk);
        let (Ok(mut ridge_mean), Ok(vars)) = (self.gp.means_of(&rk), self.gp.latent_vars_of(&both))
        else {
            return vec![to_launch(&pts); targets.len()];
        };
        frame.means_to_world(&mut ridge_mean, &all_ridges);
        let (kept_var, ridge_var) = vars.split_at(union.len());
        let objectives = RewardObjectives {
            per_target: targets
                .iter()
                .map(|t| self.objective(env, *t, kappa))
                .collect(),
        };
        // Per target: its best scored candidate, and its spread-out starts for the polish.
        let mut offset = 0;
        let mut best: Vec<(Vec<f64>, f64)> = Vec::with_capacity(targets.len());
        let mut starts: Vec<Start> = Vec::new();
        for (ti, ((t, idx), ridge)) in targets.iter().zip(&kept).zip(&ridges).enumerate() {
            let obj = &objectives.per_target[ti];
            let score = |mu: [f64; 2], var: f64, th: &[f64]| {
                let (mean, var) = reward_moments(&self.reward, t, mu, var, th);
                obj.combine(mean, var)
            };
            let mut cands: Vec<f64> = Vec::with_capacity(3 * idx.len() + ridge.len());
            let mut values: Vec<f64> = Vec::with_capacity(idx.len() + ridge.len() / 3);
            for &j in idx {
                let th = &pts[3 * j..3 * j + 3];
                cands.extend_from_slice(th);
                values.push(score([mean[(0, j)], mean[(1, j)]], kept_var[slot[j]], th));
            }
            for (k, th) in ridge.chunks_exact(3).enumerate() {
                let u = offset + k;
                cands.extend_from_slice(th);
                let mu = [ridge_mean[(0, u)], ridge_mean[(1, u)]];
                values.push(score(mu, ridge_var[u], th));
            }
            offset += ridge.len() / 3;
            let (values, points) = spread_out(&self.sbox, &values, &cands, polish.max(1));
            best.push((points[..3].to_vec(), values[0]));
            let pairs = values.iter().zip(points.chunks_exact(3)).take(polish);
            starts.extend(pairs.map(|(v, x)| Start {
                problem: ti,
                x: x.to_vec(),
                value: *v,
            }));
        }
        let polished = polish_lockstep(&objectives, &self.sbox, &starts, iters);
        for (s, (x, v)) in starts.iter().zip(polished) {
            if v > best[s.problem].1 {
                best[s.problem] = (x, v);
            }
        }
        best.into_iter().map(|(x, _)| to_launch(&x)).collect()
    }

    /// Points on the ridge of `target` (row-major, 3 per point): from the best of `pts` (by
    /// `values`) in each of [`BANDS`] elevation bands, Gauss–Newton steps in (azimuth, speed) at
    /// that elevation towards a predicted impact on the target (the posterior mean's Jacobian,
    /// steps capped, speed kept in the box). The ridge is thin in θ (two equations in three
    /// unknowns), so random candidates seldom lie on it; along it the penalties and the variance
    /// decide, and the polish takes over.
    fn ridge_points(
        &self,
        env: &[f64],
        target: &TargetContext,
        pts: &[f64],
        values: &[f64],
        starts_at: &mut [Option<MeanGrad>],
    ) -> Vec<f64> {
        let (lo, width) = (self.sbox.lo[0], self.sbox.width(0));
        let e = env.len();
        let mut best: Vec<Option<usize>> = vec![None; BANDS];
        for (j, th) in pts.chunks_exact(3).enumerate() {
            let band = (((th[0] - lo) / width.max(1e-300)) * BANDS as f64) as usize;
            let slot = &mut best[band.min(BANDS - 1)];
            if slot.is_none_or(|b| values[j] > values[b]) {
                *slot = Some(j);
            }
        }
        let mut out = Vec::with_capacity(3 * BANDS);
        let at = |x: &[f64; 3]| {
            let (mut mu, mut g) = self
                .gp
                .means_with_grad_for(self.gp.outputs_ref(), &prefixed(env, x, 3))
                .ok()?;
            self.config.frame.point_to_world(&mut mu, &mut g, x, e);
            Some((mu, g))
        };
        for j in best.into_iter().flatten() {
            let mut x = [pts[3 * j], pts[3 * j + 1], pts[3 * j + 2]];
            for step in 0..RIDGE_STEPS {
                let found = if step == 0 {
                    if starts_at[j].is_none() {
                        starts_at[j] = at(&x);
                    }
                    starts_at[j].clone()
                } else {
                    at(&x)
                };
                let Some((mu, g)) = found else {
                    break;
                };
                let r = [mu[0] - target.x_m, mu[1] - target.y_m];
                if r[0].hypot(r[1]) < RIDGE_TOL_M {
                    break;
                }
                let (j00, j01, j10, j11) =
                    (g[(0, e + 1)], g[(0, e + 2)], g[(1, e + 1)], g[(1, e + 2)]);
                let det = j00 * j11 - j01 * j10;
                if !det.is_finite() || det.abs() < 1e-12 {
                    break;
                }
                let da = (-(j11 * r[0] - j01 * r[1]) / det).clamp(-0.5, 0.5);
                let dv = (-(-j10 * r[0] + j00 * r[1]) / det).clamp(-1.0, 1.0);
                x[1] = if self.sbox.periodic[1] {
                    wrap(x[1] + da, self.sbox.lo[1], self.sbox.width(1))
                } else {
                    (x[1] + da).clamp(self.sbox.lo[1], self.sbox.hi[1])
                };
                x[2] = (x[2] + dv).clamp(self.sbox.lo[2], self.sbox.hi[2]);
            }
            out.extend(x);
        }
        out
    }
}

/// The posterior means of the impact and their Jacobian at one point.
type MeanGrad = (Vec<f64>, DMatrix<f64>);

/// Elevation bands of the ridge search, and its Gauss–Newton steps.
const BANDS: usize = 16;
const RIDGE_STEPS: usize = 4;
/// A ridge point closer than this to its target (predicted impact, m) takes no further step.
const RIDGE_TOL_M: f64 = 1e-3;

/// Candidates per target scored in full (with the variance) after the mean-only screen.
const KEEP: usize = 24;

/// The best `k` of scored points (row-major, 3 per point) that lie apart: each farther than a tenth
/// of the box (in box-normalised units, periodic coordinates by their shorter way round) from the
/// better ones kept, so the polishes start in different basins; topped up with the best of the
/// rest when too few are apart.
fn spread_out(sbox: &SearchBox, values: &[f64], points: &[f64], k: usize) -> (Vec<f64>, Vec<f64>) {
    let mut idx: Vec<usize> = (0..values.len()).collect();
    idx.sort_by(|a, b| values[*b].total_cmp(&values[*a]));
    let gap = |a: usize, b: usize| -> f64 {
        (0..3)
            .map(|c| {
                let w = sbox.width(c).max(1e-300);
                let mut d = (points[3 * a + c] - points[3 * b + c]).abs() / w;
                if sbox.periodic[c] {
                    d = d.min(1.0 - d);
                }
                d * d
            })
            .sum::<f64>()
            .sqrt()
    };
    let mut chosen: Vec<usize> = Vec::with_capacity(k);
    for &i in &idx {
        if chosen.len() == k {
            break;
        }
        if chosen.iter().all(|&j| gap(i, j) > 0.1) {
            chosen.push(i);
        }
    }
    for &i in &idx {
        if chosen.len() >= k {
            break;
        }
        if !chosen.contains(&i) {
            chosen.push(i);
        }
    }
    (
        chosen.iter().map(|&i| values[i]).collect(),
        chosen
            .iter()
            .flat_map(|&i| points[3 * i..3 * i + 3].iter().copied())
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::super::{OutcomeConfig, OutcomeLearner};
    use crate::learner::optimise::to_array;
    use crate::learner::{Context, Learner, Settings, prefixed};
    use crate::sim::Physics;
    use crate::task::{EnvContext, TargetContext};
    use crate::world::World;

    /// The kept K(X, X) is the kernel at the stored launches bit for bit, through appends and
    /// refits (the first at 10 and 20 shots, in `powder`'s five environments), and every search
    /// with it ends where one that evaluates the kernel there ends: a wrong column (another
    /// shot's, a shot from another environment) or a matrix kept across a refit moves them.
    #[test]
    fn kept_training_kernel_changes_no_search() {
        let w = World::load("powder", 1).unwrap_or_else(|e| panic!("{e}"));
        let config = OutcomeConfig::new(Settings::Tuned, &w.env_length_scales());
        let mut learner =
            OutcomeLearner::new(config, w.launch, w.reward).unwrap_or_else(|e| panic!("{e}"));
        let sim = Physics::Analytic.backend(&w);
        assert!(w.environment.is_some(), "powder has one");
        let env_of = |k: usize| EnvContext(vec![0.8 + 0.1 * (k % 5) as f64]);
        let target = TargetContext { x_m: 6.0, y_m: 4.0 };
        for (k, l) in crate::sim::parity::random_launches(&w.launch, 27, 5)
            .iter()
            .enumerate()
        {
            let env = env_of(k);
            let shot = sim
                .shoot_noise_free(&w, l, &env)
                .unwrap_or_else(|e| panic!("{e}"));
            let ctx = Context { target, env };
            learner
                .observe(&ctx, &shot, 0.0)
                .unwrap_or_else(|e| panic!("{e}"));
            let raw: Vec<f64> = (learner.shots.iter())
                .flat_map(|s| prefixed(&s.env, &to_array(&s.commanded), 3))
                .collect();
            let fresh = learner.gp.cross_raw(&raw).unwrap_or_else(|e| panic!("{e}"));
            let kept = learner
                .self_cross()
                .unwrap_or_else(|| panic!("kept at {k}"));
            assert_eq!(kept.as_slice(), fresh.as_slice(), "after shot {k}");
        }
        let mut without = learner.clone();
        without.self_cross = None;
        for e in [0.8, 1.0, 1.15] {
            let ctxs: Vec<Context> = [(2.0, 1.0), (6.0, 4.0), (9.0, -3.0), (-4.0, 7.0)]
                .iter()
                .map(|&(x_m, y_m)| Context {
                    target: TargetContext { x_m, y_m },
                    env: EnvContext(vec![e]),
                })
                .collect();
            let seeded = || ChaCha8Rng::seed_from_u64(7);
            assert_eq!(
                learner.greedy_many(&ctxs, &mut seeded()),
                without.greedy_many(&ctxs, &mut seeded()),
                "greedy, environment {e}"
            );
            let chosen = learner.choose(&ctxs[1], &mut seeded());
            let chosen_without = without.choose(&ctxs[1], &mut seeded());
            let launch = |c: Result<crate::learner::Choice, _>| {
                c.map(|c| c.launch).unwrap_or_else(|e| panic!("{e}"))
            };
            assert_eq!(launch(chosen), launch(chosen_without), "training, {e}");
        }
    }
}
