//! Many L-BFGS polishes run in lockstep, so that each round's trial points are evaluated in one
//! batch: for a GP objective one kernel matrix and two matrix products for all of them, where one
//! polish at a time pays two matrix–vector products per evaluation (the variance's gradient is
//! O(n²) a point). The polishes are independent: each has its own problem (e.g. its own target),
//! start, curvature memory and step; only the evaluation is shared. Deterministic: no random
//! numbers, the same order of work whatever the batch.
//!
//! Each polish minimises −value in the box's unbounded coordinates ([`SearchBox::to_free`]) with
//! L-BFGS (memory [`MEMORY`], two-loop recursion, Nocedal & Wright algorithm 7.4) and a
//! backtracking line search under the Armijo condition: the first step of a polish is capped at
//! one unit of the unbounded coordinates, later ones start at 1 (the quasi-Newton step) and halve
//! on failure.

use std::collections::VecDeque;

use super::optimise::SearchBox;

/// Objectives of several problems over one [`SearchBox`], evaluated together.
pub trait ManyObjective {
    /// Value and gradient (box coordinates) at each point (row-major, d values a point), point
    /// j belonging to problem `problems[j]`. A point that cannot be evaluated has value −∞.
    fn value_grads(&self, problems: &[usize], points: &[f64]) -> Vec<(f64, Vec<f64>)>;
}

/// A polish to run: its problem, its start (box coordinates) and the start's value.
#[derive(Debug, Clone)]
pub struct Start {
    /// Which problem of the [`ManyObjective`].
    pub problem: usize,
    /// The start point.
    pub x: Vec<f64>,
    /// Its value.
    pub value: f64,
}

/// Curvature pairs kept per polish.
const MEMORY: usize = 5;
/// Halvings of a step before a polish gives up.
const MAX_HALVINGS: u32 = 12;
/// Armijo's sufficient-decrease constant.
const ARMIJO: f64 = 1e-4;
/// A polish ends when the decrease its next unit step promises (−gᵀd) is below this fraction of
/// |f|: at the optimum to rounding, where further steps only fail the Armijo test by noise
/// (measured on the outcome learner's greedy searches: a fifth of the evaluations saved, no
/// change in the values reached beyond 1e-9).
const FLAT: f64 = 1e-9;

struct Run {
    problem: usize,
    u: Vec<f64>,
    f: f64,
    g: Vec<f64>,
    pairs: VecDeque<(Vec<f64>, Vec<f64>, f64)>,
    dir: Vec<f64>,
    step: f64,
    slope: f64,
    halvings: u32,
    iters: u64,
    done: bool,
    best: (Vec<f64>, f64),
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Run {
    /// The L-BFGS direction −H g (two-loop recursion; H₀ = γ I with γ = sᵀy / yᵀy of the newest
    /// pair, or I).
    fn direction(&self) -> Vec<f64> {
        let mut q: Vec<f64> = self.g.iter().map(|v| -v).collect();
        let mut a = Vec::with_capacity(self.pairs.len());
        for (s, y, rho) in self.pairs.iter().rev() {
            let ai = rho * dot(s, &q);
            q.iter_mut().zip(y).for_each(|(qi, yi)| *qi -= ai * yi);
            a.push(ai);
        }
        if let Some((s, y, _)) = self.pairs.back() {
            let gamma = dot(s, y) / dot(y, y);
            q.iter_mut().for_each(|qi| *qi *= gamma);
        }
        for ((s, y, rho), ai) in self.pairs.iter().zip(a.iter().rev()) {
            let b = rho * dot(y, &q);
            q.iter_mut()
                .zip(s)
                .for_each(|(qi, si)| *qi += (ai - b) * si);
        }
        q
    }

    /// Sets the next direction and first step; false when there is no descent left.
    fn plan(&mut self) -> bool {
        let mut dir = self.direction();
        let mut slope = dot(&self.g, &dir);
        if slope.is_nan() || slope >= 0.0 {
            self.pairs.clear();
            dir = self.g.iter().map(|v| -v).collect();
            slope = dot(&self.g, &dir);
        }
        if !slope.is_finite() || slope >= 0.0 {
            return false;
        }
        if -slope <= FLAT * self.f.abs().max(1e-300) {
            return false;
        }
        let longest = dir.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        self.step = if self.pairs.is_empty() {
            (1.0 / longest).min(1.0)
        } else {
            1.0
        };
        self.dir = dir;
        self.slope = slope;
        self.halvings = 0;
        true
    }

    fn trial(&self) -> Vec<f64> {
        self.u
            .iter()
            .zip(&self.dir)
            .map(|(u, d)| u + self.step * d)
            .collect()
    }
}

/// Polishes every start with L-BFGS for at most `iters` accepted steps, all in lockstep; returns,
/// per start, the best point it evaluated (box coordinates) and its value — the start itself when
/// nothing beat it.
pub fn polish_lockstep(
    obj: &dyn ManyObjective,
    sbox: &SearchBox,
    starts: &[Start],
    iters: u64,
) -> Vec<(Vec<f64>, f64)> {
    let d = sbox.dim();
    let mut runs: Vec<Run> = starts
        .iter()
        .map(|s| Run {
            problem: s.problem,
            u: sbox.to_free(&s.x),
            f: f64::INFINITY,
            g: vec![0.0; d],
            pairs: VecDeque::with_capacity(MEMORY),
            dir: vec![0.0; d],
            step: 0.0,
            slope: 0.0,
            halvings: 0,
            iters: 0,
            done: iters == 0,
            best: (s.x.clone(), s.value),
        })
        .collect();
    // The first round evaluates the starts (in the unbounded coordinates' image of them).
    let mut first = true;
    loop {
        let active: Vec<usize> = (0..runs.len()).filter(|&i| !runs[i].done).collect();
        if active.is_empty() {
            break;
        }
        let trials: Vec<Vec<f64>> = active
            .iter()
            .map(|&i| {
                if first {
                    runs[i].u.clone()
                } else {
                    runs[i].trial()
                }
            })
            .collect();
        let points: Vec<f64> = trials.iter().flat_map(|u| sbox.from_free(u)).collect();
        let problems: Vec<usize> = active.iter().map(|&i| runs[i].problem).collect();
        let evals = obj.value_grads(&problems, &points);
        if evals.len() != active.len() {
            // An objective that answers for fewer (or more) points than asked breaks the
            // lockstep: every run keeps the best it has evaluated, rather than waiting forever.
            break;
        }
        for ((&i, u), (k, (value, grad))) in
            active.iter().zip(trials).zip(evals.into_iter().enumerate())
        {
            let run = &mut runs[i];
            let x = &points[k * d..(k + 1) * d];
            if value.is_finite() && value > run.best.1 {
                run.best = (x.to_vec(), value);
            }
            let f = -value;
            let neg: Vec<f64> = grad.iter().map(|v| -v).collect();
            let g = sbox.free_gradient(&u, &neg);
            let usable = f.is_finite() && g.iter().all(|v| v.is_finite());
            if first {
                if !usable {
                    run.done = true;
                    continue;
                }
                run.f = f;
                run.g = g;
            } else if usable && f <= run.f + ARMIJO * run.step * run.slope {
                let s: Vec<f64> = u.iter().zip(&run.u).map(|(a, b)| a - b).collect();
                let y: Vec<f64> = g.iter().zip(&run.g).map(|(a, b)| a - b).collect();
                let sy = dot(&s, &y);
                if sy > 1e-12 * dot(&y, &y).sqrt() * dot(&s, &s).sqrt() {
                    if run.pairs.len() == MEMORY {
                        run.pairs.pop_front();
                    }
                    run.pairs.push_back((s, y, 1.0 / sy));
                }
                let decrease = run.f - f;
                run.u = u;
                run.f = f;
                run.g = g;
                run.iters += 1;
                if run.iters >= iters || decrease <= 1e-15 * run.f.abs().max(1.0) {
                    run.done = true;
                    continue;
                }
            } else {
                run.halvings += 1;
                run.step *= 0.5;
                if run.halvings > MAX_HALVINGS {
                    run.done = true;
                }
                continue;
            }
            if !run.plan() {
                run.done = true;
            }
        }
        first = false;
    }
    runs.into_iter().map(|r| r.best).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{PI, TAU};

    /// Problem p: maximise −Σ w_k (x_k − c_p,k)², ill-conditioned by w; the second coordinate's
    /// difference taken the shorter way round the circle when `periodic`.
    struct Bowls {
        centres: Vec<[f64; 2]>,
        periodic: bool,
        calls: std::cell::Cell<usize>,
    }

    impl Bowls {
        fn new(centres: Vec<[f64; 2]>, periodic: bool) -> Self {
            Self {
                centres,
                periodic,
                calls: std::cell::Cell::new(0),
            }
        }

        fn value(&self, p: usize, x: &[f64]) -> f64 {
            self.value_grads(&[p], x)[0].0
        }

        fn start(&self, p: usize, x: &[f64]) -> Start {
            Start {
                problem: p,
                x: x.to_vec(),
                value: self.value(p, x),
            }
        }
    }

    impl ManyObjective for Bowls {
        fn value_grads(&self, problems: &[usize], points: &[f64]) -> Vec<(f64, Vec<f64>)> {
            self.calls.set(self.calls.get() + 1);
            problems
                .iter()
                .zip(points.chunks_exact(2))
                .map(|(&p, x)| {
                    let c = self.centres[p];
                    let mut diff = [x[0] - c[0], x[1] - c[1]];
                    if self.periodic {
                        diff[1] = (diff[1] + PI).rem_euclid(TAU) - PI;
                    }
                    let w = [1.0, 30.0];
                    let v = -(0..2).map(|k| w[k] * diff[k] * diff[k]).sum::<f64>();
                    let g = (0..2).map(|k| -2.0 * w[k] * diff[k]).collect();
                    (v, g)
                })
                .collect()
        }
    }

    fn sbox(periodic: bool) -> SearchBox {
        SearchBox {
            lo: vec![0.0, -PI],
            hi: vec![4.0, PI],
            periodic: vec![false, periodic],
        }
    }

    #[test]
    fn each_polish_finds_its_own_problem_optimum_with_one_evaluation_call_a_round() {
        let obj = Bowls::new(vec![[1.0, 0.5], [3.2, -2.0], [0.3, 3.0]], false);
        let starts = [
            obj.start(0, &[3.5, -2.5]),
            obj.start(1, &[0.5, 1.0]),
            obj.start(2, &[2.0, 0.0]),
        ];
        obj.calls.set(0);
        let iters = 60;
        let out = polish_lockstep(&obj, &sbox(false), &starts, iters);
        for (p, (x, v)) in out.iter().enumerate() {
            let c = obj.centres[p];
            assert!(
                (x[0] - c[0]).abs() < 1e-4 && (x[1] - c[1]).abs() < 1e-4,
                "problem {p}: {x:?} vs {c:?}"
            );
            assert!(*v > -1e-7 && *v > starts[p].value, "problem {p}: {v}");
        }
        // Rounds: the starts, then at most one per accepted step or halving of the slowest run.
        let most = 1 + iters as usize * (1 + MAX_HALVINGS as usize);
        assert!(obj.calls.get() <= most, "{} calls", obj.calls.get());
    }

    #[test]
    fn a_polish_does_not_depend_on_its_batch_and_never_returns_worse_than_its_start() {
        let obj = Bowls::new(vec![[1.0, 0.5], [2.0, 2.0]], false);
        let b = sbox(false);
        let s = obj.start(0, &[3.0, -1.0]);
        let other = obj.start(1, &[0.2, 0.2]);
        let together = polish_lockstep(&obj, &b, &[other, s.clone()], 15);
        let alone = polish_lockstep(&obj, &b, std::slice::from_ref(&s), 15);
        assert_eq!(together[1], alone[0]);
        // No steps allowed: the start comes back as given.
        assert_eq!(
            polish_lockstep(&obj, &b, std::slice::from_ref(&s), 0)[0],
            (s.x, s.value)
        );
        // On the optimum: nothing beats it, so it comes back.
        let at = obj.start(0, &[1.0, 0.5]);
        assert_eq!(
            polish_lockstep(&obj, &b, std::slice::from_ref(&at), 15)[0],
            (at.x, at.value)
        );
    }

    /// Answers for one point fewer than asked.
    struct Short;

    impl ManyObjective for Short {
        fn value_grads(&self, problems: &[usize], _points: &[f64]) -> Vec<(f64, Vec<f64>)> {
            vec![(0.0, vec![1.0, 1.0]); problems.len().saturating_sub(1)]
        }
    }

    #[test]
    fn an_objective_that_answers_for_too_few_points_ends_the_polish_with_the_starts() {
        let s = Start {
            problem: 0,
            x: vec![1.0, 0.5],
            value: -3.0,
        };
        let out = polish_lockstep(&Short, &sbox(false), &[s.clone(), s.clone()], 15);
        assert_eq!(out, vec![(s.x.clone(), s.value), (s.x, s.value)]);
    }

    #[test]
    fn a_periodic_coordinate_is_polished_across_its_seam() {
        // The optimum at 3.1 rad lies 0.06 rad from the start at −3.12 the short way, across ±π.
        let obj = Bowls::new(vec![[2.0, 3.1]], true);
        let s = obj.start(0, &[2.5, -3.12]);
        let (x, v) = polish_lockstep(&obj, &sbox(true), &[s], 30).swap_remove(0);
        assert!((-PI..PI).contains(&x[1]), "{x:?} left the period");
        assert!(
            (x[1] - 3.1).abs() < 1e-4 && (x[0] - 2.0).abs() < 1e-4,
            "{x:?}"
        );
        assert!(v > -1e-7);
        // A plain box cannot cross: the same start ends at its edge, far from the optimum.
        let s = obj.start(0, &[2.5, -3.12]);
        let (x, _) = polish_lockstep(&obj, &sbox(false), &[s], 30).swap_remove(0);
        assert!(x[1] < -3.1, "{x:?}");
    }
}
