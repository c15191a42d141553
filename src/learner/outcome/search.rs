//! The outcome learner's search over θ for many targets at once: a shared screen of candidates
//! by the mean part of E[R], per target its best candidates and points on its ridge
//! ([`super::ridge`]) scored in full in batches, and the polishes of all targets in lockstep.

use nalgebra::{DMatrix, DVectorView};
use rand::Rng;

use super::{OutcomeLearner, RewardObjective, reward_moments};
use crate::gp::{Gp, GpError};
use crate::learner::lockstep::{ManyObjective, Start, polish_lockstep};
use crate::learner::optimise::{Search, SearchBox, maximise, to_array, to_launch, uniform_points};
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
    /// it — with its ridge points (one batched prediction for all targets; a greedy search with one
    /// polish makes only the variances that can decide a target's best,
    /// [`OutcomeLearner::candidate_vars`]), and the best `polish` of those polished with gradients.
    /// A search other than `Polished` runs per target.
    pub(super) fn best_in_env(
        &self,
        env: &[f64],
        targets: &[TargetContext],
        kappa: f64,
        search: Search,
        rng: &mut dyn Rng,
    ) -> Vec<Launch> {
        self.best_in_env_with(env, targets, kappa, search, rng, Pruning::Bound)
    }

    /// [`OutcomeLearner::best_in_env`] with the variances of the scored candidates pruned by
    /// their bound or all made (the tests hold the two to the same launches).
    fn best_in_env_with(
        &self,
        env: &[f64],
        targets: &[TargetContext],
        kappa: f64,
        search: Search,
        rng: &mut dyn Rng,
        pruning: Pruning,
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
        // stored launches' columns read in place from K(X, X) where it is kept.
        let kt = match self.self_cross() {
            Some(k0) => {
                (self.gp.cross_raw(&prefixed(env, &pts[..fresh], 3))).map(|uniform| Screen {
                    uniform,
                    kept: Some((k0, &own)),
                })
            }
            None => (self.gp.cross_raw(&prefixed(env, &pts, 3))).map(|uniform| Screen {
                uniform,
                kept: None,
            }),
        };
        let Ok((kt, mut mean)) = kt.and_then(|kt| kt.means(&self.gp).map(|mean| (kt, mean))) else {
            return vec![to_launch(&pts); targets.len()];
        };
        let frame = self.config.frame;
        frame.means_to_world(&mut mean, &pts);
        // Per target: the best screened candidates (indices into `pts`), and points on its ridge
        // (launches whose predicted impact is the target) started from the best candidate of
        // each elevation band; the posterior means and Jacobians where ridges start are computed
        // once however many targets start there.
        let mut kept: Vec<Vec<usize>> = Vec::with_capacity(targets.len());
        let mut ridge_starts: Vec<Vec<usize>> = Vec::with_capacity(targets.len());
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
            ridge_starts.push(self.band_starts(&pts, &v));
            kept.push(idx);
        }
        let ridges = self.ridge_points(env, targets, &pts, &ridge_starts);
        let all_ridges: Vec<f64> = ridges.iter().flatten().copied().collect();
        let Ok(rk) = self.gp.cross_raw(&prefixed(env, &all_ridges, 3)) else {
            return vec![to_launch(&pts); targets.len()];
        };
        let Ok(mut ridge_mean) = self.gp.means_of(&rk) else {
            return vec![to_launch(&pts); targets.len()];
        };
        frame.means_to_world(&mut ridge_mean, &all_ridges);
        // Per target its scored candidates: its kept ones (columns of `kt`), then its ridge points
        // (columns of `rk`), each with its posterior mean and launch.
        let mut offset = 0;
        let cands_of: Vec<Vec<Cand>> = (kept.iter().zip(&ridges))
            .map(|(idx, ridge)| {
                let kept_ones = idx.iter().map(|&j| Cand {
                    col: Col::Kept(j),
                    mu: [mean[(0, j)], mean[(1, j)]],
                    th: &pts[3 * j..3 * j + 3],
                });
                let first = offset;
                offset += ridge.len() / 3;
                let ridge_ones = ridge.chunks_exact(3).enumerate().map(|(k, th)| Cand {
                    col: Col::Ridge(first + k),
                    mu: [ridge_mean[(0, first + k)], ridge_mean[(1, first + k)]],
                    th,
                });
                kept_ones.chain(ridge_ones).collect()
            })
            .collect();
        let prune = pruning == Pruning::Bound && polish <= 1 && kappa == 0.0;
        let Some(vars) = self.candidate_vars(targets, &cands_of, &kt, &rk, prune) else {
            return vec![to_launch(&pts); targets.len()];
        };
        let objectives = RewardObjectives {
            per_target: targets
                .iter()
                .map(|t| self.objective(env, *t, kappa))
                .collect(),
        };
        // Per target: its best scored candidate, and its spread-out starts for the polish.
        let mut best: Vec<(Vec<f64>, f64)> = Vec::with_capacity(targets.len());
        let mut starts: Vec<Start> = Vec::new();
        for (ti, (t, cands)) in targets.iter().zip(&cands_of).enumerate() {
            let obj = &objectives.per_target[ti];
            let points: Vec<f64> = cands.iter().flat_map(|c| c.th.iter().copied()).collect();
            let values: Vec<f64> = (cands.iter())
                .map(|c| match vars.get(c.col) {
                    Some(var) => {
                        let (mean, var) = reward_moments(&self.reward, t, c.mu, var, c.th);
                        obj.combine(mean, var)
                    }
                    None => f64::NEG_INFINITY,
                })
                .collect();
            let (values, points) = spread_out(&self.sbox, &values, &points, polish.max(1));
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

    /// The latent variances of the targets' scored candidates, each candidate's once however
    /// many targets score it, in products with the factor of more than five columns (the
    /// blocked path, whose values do not depend on which other columns it is given: those of
    /// one `predict` of all of them, bit for bit). With `prune` — each target's best scored
    /// candidate is all that is kept (one greedy polish: κ = 0) — only the variances that can
    /// decide it are made: E[R] falls with the variance, so its value without it bounds a
    /// candidate from above; first each target's candidate of the highest bound, then those whose
    /// bound reaches the best value found (on 64 targets at 400 shots, about one more a target of
    /// its 40).
    fn candidate_vars(
        &self,
        targets: &[TargetContext],
        cands_of: &[Vec<Cand>],
        kt: &Screen,
        rk: &DMatrix<f64>,
        prune: bool,
    ) -> Option<CandidateVars> {
        let mut vars = CandidateVars {
            kept: vec![None; kt.ncols()],
            ridge: vec![None; rk.ncols()],
        };
        let mut all: Vec<Col> = cands_of.iter().flatten().map(|c| c.col).collect();
        all.sort_unstable();
        all.dedup();
        let bounds: Vec<Vec<f64>> = if prune
            && self.reward.scale * self.reward.distance_sq >= 0.0
            && all.len() > FEW_COLUMNS
        {
            (targets.iter().zip(cands_of))
                .map(|(t, cs)| {
                    (cs.iter())
                        .map(|c| reward_moments(&self.reward, t, c.mu, 0.0, c.th).0)
                        .collect()
                })
                .collect()
        } else {
            Vec::new()
        };
        if bounds.is_empty() || !bounds.iter().flatten().all(|b| b.is_finite()) {
            self.fill_vars(&all, &all, kt, rk, &mut vars)?;
            return Some(vars);
        }
        let mut first: Vec<Col> = (cands_of.iter().zip(&bounds))
            .filter_map(|(cs, bs)| {
                let top = (0..bs.len()).reduce(|a, b| if bs[b] > bs[a] { b } else { a })?;
                Some(cs[top].col)
            })
            .collect();
        first.sort_unstable();
        first.dedup();
        self.fill_vars(&first, &all, kt, rk, &mut vars)?;
        let mut second: Vec<Col> = Vec::new();
        for ((t, cs), bs) in targets.iter().zip(cands_of).zip(&bounds) {
            let best = (cs.iter())
                .filter_map(|c| {
                    let var = vars.get(c.col)?;
                    Some(reward_moments(&self.reward, t, c.mu, var, c.th).0)
                })
                .fold(f64::NEG_INFINITY, f64::max);
            second.extend(
                (cs.iter().zip(bs))
                    .filter(|(c, b)| **b >= best && vars.get(c.col).is_none())
                    .map(|(c, _)| c.col),
            );
        }
        second.sort_unstable();
        second.dedup();
        if !second.is_empty() {
            self.fill_vars(&second, &all, kt, rk, &mut vars)?;
        }
        Some(vars)
    }

    /// The variances of the candidates `cols` into `vars`, in one product with the factor;
    /// topped up from `all` (which has more than [`FEW_COLUMNS`] when pruning) to more than
    /// [`FEW_COLUMNS`] columns, so that it takes the blocked path.
    fn fill_vars(
        &self,
        cols: &[Col],
        all: &[Col],
        kt: &Screen,
        rk: &DMatrix<f64>,
        vars: &mut CandidateVars,
    ) -> Option<()> {
        let mut cols = cols.to_vec();
        for c in all {
            if cols.len() > FEW_COLUMNS {
                break;
            }
            if !cols.contains(c) {
                cols.push(*c);
            }
        }
        let mut both = DMatrix::zeros(self.gp.len(), cols.len());
        for (k, c) in cols.iter().enumerate() {
            match *c {
                Col::Kept(j) => both.set_column(k, &kt.column(j)),
                Col::Ridge(u) => both.set_column(k, &rk.column(u)),
            }
        }
        let got = self.gp.latent_vars_of(&both).ok()?;
        for (c, v) in cols.iter().zip(got) {
            match *c {
                Col::Kept(j) => vars.kept[j] = Some(v),
                Col::Ridge(u) => vars.ridge[u] = Some(v),
            }
        }
        Some(())
    }
}

/// The screen's kernel columns, by candidate: K(X, X*) at the uniform candidates, then the
/// stored launches' — the columns `own` of K(X, X) read in place where it is kept, else more
/// columns of the same matrix.
struct Screen<'k> {
    uniform: DMatrix<f64>,
    kept: Option<(&'k DMatrix<f64>, &'k [usize])>,
}

impl Screen<'_> {
    fn ncols(&self) -> usize {
        self.uniform.ncols() + self.kept.map_or(0, |(_, own)| own.len())
    }

    fn column(&self, j: usize) -> DVectorView<'_, f64> {
        let m = self.uniform.ncols();
        match self.kept {
            Some((k0, own)) if j >= m => k0.column(own[j - m]),
            _ => self.uniform.column(j),
        }
    }

    /// The posterior means (2 × candidates) at every column: [`Gp::means_of`] of the whole
    /// matrix, bit for bit (each mean is its column's alone).
    fn means(&self, gp: &Gp) -> Result<DMatrix<f64>, GpError> {
        let first = gp.means_of(&self.uniform)?;
        let Some((k0, own)) = self.kept else {
            return Ok(first);
        };
        let rest = gp.means_at_training(k0, own)?;
        let (t, m) = first.shape();
        Ok(DMatrix::from_fn(t, m + rest.ncols(), |r, c| {
            if c < m {
                first[(r, c)]
            } else {
                rest[(r, c - m)]
            }
        }))
    }
}

/// A scored candidate's kernel column: the screen's (`kt`, by candidate) or a ridge point's
/// (`rk`, in the order of all targets' ridge points).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Col {
    Kept(usize),
    Ridge(usize),
}

/// One target's scored candidate: its column, posterior mean (world x, y) and launch.
struct Cand<'a> {
    col: Col,
    mu: [f64; 2],
    th: &'a [f64],
}

/// Whether [`OutcomeLearner::best_in_env_with`] makes only the variances that can decide a
/// greedy target's best candidate ([`OutcomeLearner::candidate_vars`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pruning {
    Bound,
    /// Every variance made: what the tests hold the pruned search to.
    #[cfg(test)]
    Off,
}

/// The latent variances made so far, by column.
struct CandidateVars {
    kept: Vec<Option<f64>>,
    ridge: Vec<Option<f64>>,
}

impl CandidateVars {
    fn get(&self, c: Col) -> Option<f64> {
        match c {
            Col::Kept(j) => self.kept[j],
            Col::Ridge(u) => self.ridge[u],
        }
    }
}

/// Up to this many columns the product with the factor takes its few-column path, whose sums
/// run in another order: the variances a pruned search compares are never made there.
const FEW_COLUMNS: usize = crate::gp::factor::FEW;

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
    /// The greedy search that makes only the variances that can decide each target's best
    /// candidate ends where the one that makes all of them ends, bit for bit: on three paper
    /// worlds at 30 and 200 noisy shots, and in `powder`'s environments, for the 64 grid targets.
    /// A bound that is not one (a candidate left out that would have been best) moves a launch.
    #[test]
    fn pruned_variances_change_no_greedy_search() {
        use crate::learner::optimise::Search;
        use crate::sim::Record;
        let search = Search::Polished {
            candidates: 512,
            polish: 1,
            iters: 15,
        };
        for (name, seed) in [("paper", 1), ("paper", 2), ("paper", 3), ("powder", 1)] {
            let w = World::load(name, seed).unwrap_or_else(|e| panic!("{e}"));
            let config = OutcomeConfig::new(Settings::Tuned, &w.env_length_scales());
            let mut learner =
                OutcomeLearner::new(config, w.launch, w.reward).unwrap_or_else(|e| panic!("{e}"));
            let sim = Physics::Analytic.backend(&w);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let env_of = |k: usize| match w.environment {
                Some(_) => EnvContext(vec![0.8 + 0.1 * (k % 5) as f64]),
                None => EnvContext::default(),
            };
            let launches = crate::sim::parity::random_launches(&w.launch, 200, seed + 10);
            let grid: Vec<TargetContext> =
                w.evaluation_contexts(8).iter().map(|c| c.target).collect();
            for (k, l) in launches.iter().enumerate() {
                let env = env_of(k);
                // Noise on the launch as the environment flies it, stored under the command.
                let mut shot = sim
                    .shoot(&w.flown(l, &env), &w.noise, &mut rng, Record::ImpactOnly)
                    .unwrap_or_else(|e| panic!("{e}"));
                shot.commanded = *l;
                let ctx = Context {
                    target: grid[k % grid.len()],
                    env,
                };
                learner
                    .observe(&ctx, &shot, 0.0)
                    .unwrap_or_else(|e| panic!("{e}"));
                if k + 1 != 30 && k + 1 != 200 {
                    continue;
                }
                for env in [env_of(0), env_of(3)] {
                    let run = |pruning| {
                        let mut r = ChaCha8Rng::seed_from_u64(5);
                        learner.best_in_env_with(&env.0, &grid, 0.0, search, &mut r, pruning)
                    };
                    assert_eq!(
                        run(super::Pruning::Bound),
                        run(super::Pruning::Off),
                        "{name} {seed}, {} shots, environment {:?}",
                        k + 1,
                        env.0
                    );
                }
            }
        }
    }
}
