//! Maximising a function over a box of any dimension, periodic coordinates marked
//! ([`SearchBox`]): batched scoring of many candidates, then gradient polish of the best few with
//! argmin's L-BFGS. The learners' acquisition functions ([`super::acquisition`]) and the oracle
//! are searched with it; the launch box θ = (elevation, azimuth, speed) is one such box.
//!
//! The box is mapped to unbounded coordinates for the polish: bounded coordinates through a
//! sigmoid, periodic ones left free and wrapped back into their period afterwards (no bound is
//! needed). The authors' searches run [`super::direct`]: [`Search::DirectTwice`] for a training
//! launch, [`Search::DirectPolished`] for a greedy one; [`Search::RandomBudget`] spends DIRECT's
//! evaluation counts on random points instead (not the authors' search; kept to compare).

use std::cell::RefCell;

use argmin::core::{CostFunction, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use super::direct::{self, DirectOptions};
use crate::task::{Launch, LaunchBounds};

/// A function to maximise over a [`SearchBox`] of any dimension d.
pub trait Objective {
    /// Values at m points (row-major m × d).
    fn values(&self, points: &[f64]) -> Vec<f64>;
    /// Value and gradient (d values) at one point.
    fn value_grad(&self, x: &[f64]) -> (f64, Vec<f64>);
    /// The value at one point (`values(x)[0]`, bit for bit), with what
    /// [`Objective::grad_after`] can reuse for the gradient at the same point (`None`: nothing
    /// kept). A line search asks for the value and then the gradient at each point it tries.
    fn value_kept(&self, x: &[f64]) -> (f64, Option<Vec<f64>>) {
        (self.values(x)[0], None)
    }
    /// The gradient at `x` from what [`Objective::value_kept`] kept there: `value_grad(x).1`,
    /// bit for bit.
    fn grad_after(&self, x: &[f64], _kept: &[f64]) -> Vec<f64> {
        self.value_grad(x).1
    }
}

/// A box of any dimension: per coordinate a closed interval, or one period of a periodic
/// coordinate (an angle: `[lo, hi)` is one turn, and points outside wrap back in).
#[derive(Debug, Clone, PartialEq)]
pub struct SearchBox {
    /// Lower end of each coordinate.
    pub lo: Vec<f64>,
    /// Upper end of each coordinate.
    pub hi: Vec<f64>,
    /// Which coordinates are periodic.
    pub periodic: Vec<bool>,
}

impl SearchBox {
    /// The launch box θ = (elevation, azimuth, speed), the azimuth periodic.
    pub fn launch(bounds: &LaunchBounds) -> Self {
        let ivs = [bounds.elevation_rad, bounds.azimuth_rad, bounds.speed_mps];
        Self {
            lo: ivs.iter().map(|iv| iv.min).collect(),
            hi: ivs.iter().map(|iv| iv.max).collect(),
            periodic: vec![false, true, false],
        }
    }

    /// The same box with no coordinate periodic (the authors' search: the azimuth a plain box
    /// coordinate, as in their kernel).
    pub fn plain(mut self) -> Self {
        self.periodic.iter_mut().for_each(|p| *p = false);
        self
    }

    /// Its dimension.
    pub fn dim(&self) -> usize {
        self.lo.len()
    }

    /// Width of coordinate `k`.
    pub fn width(&self, k: usize) -> f64 {
        self.hi[k] - self.lo[k]
    }
}

/// How to search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Search {
    /// Score `candidates` uniform random points, polish the best `polish` with L-BFGS
    /// (`iters` iterations each).
    Polished {
        /// Random candidates scored in one batch.
        candidates: usize,
        /// How many of the best are polished.
        polish: usize,
        /// L-BFGS iterations per polish.
        iters: u64,
    },
    /// The authors' training search: DIRECT over the box, then DIRECT over a box of ±`half` of
    /// each width around the first result (clipped to the box), whose result is used as is.
    DirectTwice {
        /// The first run's budget.
        first: DirectOptions,
        /// The second run's budget.
        second: DirectOptions,
        /// Half the second box's width, as a fraction of the first's (the authors': 0.1).
        half: f64,
    },
    /// The authors' greedy search: DIRECT over the box, then a quasi-Newton polish (L-BFGS) of
    /// its result in the box's own coordinates, redone box-constrained if it leaves the box.
    DirectPolished {
        /// DIRECT's budget.
        direct: DirectOptions,
        /// L-BFGS iterations.
        iters: u64,
    },
    /// Not the authors' search: `first` uniform random points over the box, then `refine` in a
    /// ±10 % box around the best — DIRECT's evaluation counts spent at random, no gradients. Kept
    /// to compare with DIRECT.
    RandomBudget {
        /// Points over the whole box.
        first: usize,
        /// Points in the ±10 % box.
        refine: usize,
    },
}

/// θ as an array.
pub fn to_array(l: &Launch) -> [f64; 3] {
    [l.elevation_rad, l.azimuth_rad, l.speed_mps]
}

/// The first three values as θ.
pub fn to_launch(t: &[f64]) -> Launch {
    Launch {
        elevation_rad: t[0],
        azimuth_rad: t[1],
        speed_mps: t[2],
    }
}

/// `m` uniform points in the box (row-major m × d), or in a box of `frac` of each width around
/// `centre` (clipped; periodic coordinates wrap).
pub fn uniform_points(
    sbox: &SearchBox,
    centre: Option<&[f64]>,
    frac: f64,
    m: usize,
    rng: &mut dyn Rng,
) -> Vec<f64> {
    let d = sbox.dim();
    let mut out = Vec::with_capacity(d * m);
    for _ in 0..m {
        for k in 0..d {
            let (min, max, width) = (sbox.lo[k], sbox.hi[k], sbox.width(k));
            let (lo, hi) = match centre {
                None => (min, max),
                Some(c) => {
                    let half = 0.5 * frac * width;
                    if sbox.periodic[k] {
                        (c[k] - half, c[k] + half)
                    } else {
                        ((c[k] - half).max(min), (c[k] + half).min(max))
                    }
                }
            };
            let v = if hi > lo {
                rng.random_range(lo..hi)
            } else {
                lo
            };
            out.push(if sbox.periodic[k] {
                wrap(v, min, width)
            } else {
                v
            });
        }
    }
    out
}

/// Wraps an angle into [min, min + width).
pub fn wrap(x: f64, min: f64, width: f64) -> f64 {
    if width <= 0.0 {
        return min;
    }
    min + (x - min).rem_euclid(width)
}

/// The `k` best (point, value) pairs of `values` at `points` (row-major, `d` values a point).
pub fn best_of(values: &[f64], points: &[f64], d: usize, k: usize) -> Vec<(Vec<f64>, f64)> {
    let mut idx: Vec<usize> = (0..values.len()).collect();
    idx.sort_by(|a, b| values[*b].total_cmp(&values[*a]));
    idx.into_iter()
        .take(k)
        .map(|i| (points[d * i..d * (i + 1)].to_vec(), values[i]))
        .collect()
}

/// Maximises `obj` over the box; returns the best point and its value. `seeds` are extra points
/// scored with the candidates (e.g. the last optimum).
pub fn maximise(
    obj: &dyn Objective,
    sbox: &SearchBox,
    search: &Search,
    seeds: &[Vec<f64>],
    rng: &mut dyn Rng,
) -> (Vec<f64>, f64) {
    let d = sbox.dim();
    match *search {
        Search::RandomBudget { first, refine } => {
            let mut pts = uniform_points(sbox, None, 1.0, first.max(1), rng);
            pts.extend(seeds.iter().flatten());
            let v = obj.values(&pts);
            let (c, cv) = best_of(&v, &pts, d, 1).swap_remove(0);
            let local = uniform_points(sbox, Some(&c), 0.2, refine, rng);
            let lv = obj.values(&local);
            match best_of(&lv, &local, d, 1).pop() {
                Some((p, pv)) if pv > cv => (p, pv),
                _ => (c, cv),
            }
        }
        Search::Polished {
            candidates,
            polish,
            iters,
        } => {
            let mut pts = uniform_points(sbox, None, 1.0, candidates.max(1), rng);
            pts.extend(seeds.iter().flatten());
            let v = obj.values(&pts);
            polish_best(obj, sbox, &v, &pts, polish, iters)
        }
        Search::DirectTwice {
            first,
            second,
            half,
        } => {
            let (c, _) = direct_max(obj, &sbox.lo, &sbox.hi, &first);
            let lo: Vec<f64> = (0..d)
                .map(|k| (c[k] - half * sbox.width(k)).max(sbox.lo[k]))
                .collect();
            let hi: Vec<f64> = (0..d)
                .map(|k| (c[k] + half * sbox.width(k)).min(sbox.hi[k]))
                .collect();
            direct_max(obj, &lo, &hi, &second)
        }
        Search::DirectPolished { direct, iters } => {
            let (c, _) = direct_max(obj, &sbox.lo, &sbox.hi, &direct);
            polish_plain(obj, sbox, c, iters)
        }
    }
}

/// DIRECT's maximum of `obj` over [lo, hi]: the point and its value.
fn direct_max(
    obj: &dyn Objective,
    lo: &[f64],
    hi: &[f64],
    opts: &DirectOptions,
) -> (Vec<f64>, f64) {
    let mut negated = |p: &[f64]| -> Vec<f64> { obj.values(p).into_iter().map(|v| -v).collect() };
    let r = direct::minimise(&mut negated, lo, hi, opts);
    (r.x, -r.value)
}

/// A quasi-Newton polish of `start` as the authors ran it: L-BFGS in the box's own coordinates,
/// unconstrained; if it ends outside the box, the box-constrained polish ([`polish_one`]) from
/// `start` instead. Returns the better of the start and the end.
pub fn polish_plain(
    obj: &dyn Objective,
    sbox: &SearchBox,
    start: Vec<f64>,
    iters: u64,
) -> (Vec<f64>, f64) {
    let v0 = obj.values(&start)[0];
    let plain = Plain {
        obj,
        memo: Memo::default(),
    };
    let run = Executor::new(plain, LBFGS::new(MoreThuenteLineSearch::new(), 5))
        .configure(|s| s.param(start.clone()).max_iters(iters))
        .timer(false)
        .run();
    let end = match run {
        Ok(res) => res
            .state()
            .get_best_param()
            .map(|x| (x.clone(), -res.state().get_best_cost())),
        Err(_) => None,
    };
    let inside = |x: &[f64]| (0..sbox.dim()).all(|k| x[k] >= sbox.lo[k] && x[k] <= sbox.hi[k]);
    match end {
        Some((x, v)) if inside(&x) => {
            if v > v0 {
                (x, v)
            } else {
                (start, v0)
            }
        }
        Some(_) => polish_one(obj, sbox, start, iters),
        None => (start, v0),
    }
}

/// What a polish remembers of its last points: the line search asks for the value and then the
/// gradient at each point it tries, and L-BFGS asks for the gradient at the accepted point again.
/// The gradient comes from the work the value kept ([`Objective::value_kept`]) and is computed
/// once per point; the same numbers, bit for bit, as asking the objective each time.
#[derive(Default)]
struct Memo {
    /// The parameter of the last value and what the objective kept there.
    kept: RefCell<Option<(Vec<f64>, Vec<f64>)>>,
    /// The parameter of the last gradient and the gradient.
    grad: RefCell<Option<(Vec<f64>, Vec<f64>)>>,
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

impl Memo {
    /// The objective's value at `x` (the polish's parameter `param` maps to it).
    fn value(&self, obj: &dyn Objective, param: &[f64], x: &[f64]) -> f64 {
        let (v, kept) = obj.value_kept(x);
        *self.kept.borrow_mut() = kept.map(|k| (param.to_vec(), k));
        v
    }

    /// The gradient at `x` (the polish's parameter `param` maps to it).
    fn grad(&self, obj: &dyn Objective, param: &[f64], x: &[f64]) -> Vec<f64> {
        if let Some((p, g)) = &*self.grad.borrow()
            && same_bits(p, param)
        {
            return g.clone();
        }
        let g = match &*self.kept.borrow() {
            Some((p, kept)) if same_bits(p, param) => obj.grad_after(x, kept),
            _ => obj.value_grad(x).1,
        };
        *self.grad.borrow_mut() = Some((param.to_vec(), g.clone()));
        g
    }
}

/// The objective in its own coordinates, negated for argmin's minimisers.
struct Plain<'a> {
    obj: &'a dyn Objective,
    memo: Memo,
}

impl CostFunction for Plain<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        Ok(-self.memo.value(self.obj, x, x))
    }
}

impl Gradient for Plain<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, x: &Vec<f64>) -> Result<Vec<f64>, argmin::core::Error> {
        Ok(self
            .memo
            .grad(self.obj, x, x)
            .into_iter()
            .map(|g| -g)
            .collect())
    }
}

/// The best of scored candidates after polishing the best `polish` of them with L-BFGS.
pub fn polish_best(
    obj: &dyn Objective,
    sbox: &SearchBox,
    values: &[f64],
    points: &[f64],
    polish: usize,
    iters: u64,
) -> (Vec<f64>, f64) {
    let d = sbox.dim();
    let mut best = best_of(values, points, d, 1).swap_remove(0);
    for (start, _) in best_of(values, points, d, polish) {
        let (p, pv) = polish_one(obj, sbox, start, iters);
        if pv > best.1 {
            best = (p, pv);
        }
    }
    best
}

/// The unbounded coordinates of the polish: u = logit for bounded coordinates, the coordinate
/// itself for periodic ones (wrapped back afterwards, so no bound is needed).
struct Polish<'a> {
    obj: &'a dyn Objective,
    sbox: &'a SearchBox,
    memo: Memo,
}

fn sigmoid(u: f64) -> f64 {
    1.0 / (1.0 + (-u).exp())
}

impl SearchBox {
    /// The point of the box at unbounded coordinates `u` (see [`SearchBox::to_free`]).
    pub fn from_free(&self, u: &[f64]) -> Vec<f64> {
        (0..self.dim())
            .map(|k| {
                if self.periodic[k] {
                    wrap(u[k], self.lo[k], self.width(k))
                } else {
                    self.lo[k] + self.width(k) * sigmoid(u[k])
                }
            })
            .collect()
    }

    /// The polish's unbounded coordinates of `x`: the logit of a bounded coordinate's place in
    /// its interval (kept 1e-6 inside the ends), a periodic coordinate as it is.
    pub fn to_free(&self, x: &[f64]) -> Vec<f64> {
        let logit = |x: f64, lo: f64, w: f64| {
            let p = if w > 0.0 {
                ((x - lo) / w).clamp(1e-6, 1.0 - 1e-6)
            } else {
                0.5
            };
            (p / (1.0 - p)).ln()
        };
        (0..self.dim())
            .map(|k| {
                if self.periodic[k] {
                    x[k]
                } else {
                    logit(x[k], self.lo[k], self.width(k))
                }
            })
            .collect()
    }

    /// A gradient in the box's coordinates carried to the unbounded ones at `u` (chain rule).
    pub fn free_gradient(&self, u: &[f64], g: &[f64]) -> Vec<f64> {
        (0..self.dim())
            .map(|k| {
                if self.periodic[k] {
                    g[k]
                } else {
                    let s = sigmoid(u[k]);
                    g[k] * self.width(k) * s * (1.0 - s)
                }
            })
            .collect()
    }
}

impl CostFunction for Polish<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, u: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        Ok(-self.memo.value(self.obj, u, &self.sbox.from_free(u)))
    }
}

impl Gradient for Polish<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, u: &Vec<f64>) -> Result<Vec<f64>, argmin::core::Error> {
        let g = self.memo.grad(self.obj, u, &self.sbox.from_free(u));
        let neg: Vec<f64> = g.iter().map(|v| -v).collect();
        Ok(self.sbox.free_gradient(u, &neg))
    }
}

/// L-BFGS from `start`; returns the better of the start and the end point.
pub fn polish_one(
    obj: &dyn Objective,
    sbox: &SearchBox,
    start: Vec<f64>,
    iters: u64,
) -> (Vec<f64>, f64) {
    let u0 = sbox.to_free(&start);
    let v0 = obj.values(&start)[0];
    let run = Executor::new(
        Polish {
            obj,
            sbox,
            memo: Memo::default(),
        },
        LBFGS::new(MoreThuenteLineSearch::new(), 5),
    )
    .configure(|s| s.param(u0).max_iters(iters))
    .timer(false)
    .run();
    match run {
        Ok(res) => match res.state().get_best_param() {
            Some(u) if -res.state().get_best_cost() > v0 => {
                (sbox.from_free(u), -res.state().get_best_cost())
            }
            _ => (start, v0),
        },
        Err(_) => (start, v0),
    }
}
