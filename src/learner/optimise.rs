//! Maximising a function of θ over the launch box (azimuth periodic): batched scoring of many
//! candidates, then gradient polish of the best few with argmin's L-BFGS.
//!
//! The box is mapped to unbounded coordinates for the polish: elevation and speed through a
//! sigmoid, the azimuth left free and wrapped back into its turn afterwards (it is periodic, so no
//! bound is needed). [`Search::Budget`] matches the authors' DIRECT budgets instead: `first` points
//! over the box, then `refine` points in a ±10 % box around the best, no gradients.

use argmin::core::{CostFunction, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::task::{Launch, LaunchBounds};

/// A function of θ = [elevation, azimuth, speed] to maximise.
pub trait Objective {
    /// Values at m points (row-major m × 3).
    fn values(&self, thetas: &[f64]) -> Vec<f64>;
    /// Value and gradient at one point.
    fn value_grad(&self, theta: &[f64; 3]) -> (f64, [f64; 3]);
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
    /// The authors' DIRECT budget, matched by evaluation count: `first` points over the box, then
    /// `refine` in a ±10 % box around the best.
    Budget {
        /// Points over the whole box.
        first: usize,
        /// Points in the ±10 % box.
        refine: usize,
    },
}

/// UCB μ + κσ with σ² = the latent variance plus `noise_var` (the authors' σ includes the noise).
pub fn ucb(mean: f64, var_latent: f64, noise_var: f64, kappa: f64) -> f64 {
    mean + kappa * (var_latent + noise_var).sqrt()
}

/// [`ucb`] and its gradient in θ from the gradients of the mean and the latent variance:
/// ∇ = ∇μ + κ∇σ²/(2σ).
pub fn ucb_with_grad(
    mean: f64,
    mean_grad: [f64; 3],
    var_latent: f64,
    var_grad: [f64; 3],
    noise_var: f64,
    kappa: f64,
) -> (f64, [f64; 3]) {
    let sd = (var_latent + noise_var).sqrt();
    let mut g = mean_grad;
    if kappa != 0.0 && sd > 0.0 {
        for (gk, vk) in g.iter_mut().zip(var_grad) {
            *gk += kappa * vk / (2.0 * sd);
        }
    }
    (mean + kappa * sd, g)
}

/// θ as an array.
pub fn to_array(l: &Launch) -> [f64; 3] {
    [l.elevation_rad, l.azimuth_rad, l.speed_mps]
}

/// An array as θ.
pub fn to_launch(t: &[f64; 3]) -> Launch {
    Launch {
        elevation_rad: t[0],
        azimuth_rad: t[1],
        speed_mps: t[2],
    }
}

/// `m` uniform points in the box (row-major m × 3), or in a box of `frac` of each width around
/// `centre` (clipped; the azimuth wraps).
pub fn uniform_points(
    bounds: &LaunchBounds,
    centre: Option<&[f64; 3]>,
    frac: f64,
    m: usize,
    rng: &mut dyn Rng,
) -> Vec<f64> {
    let ivs = [bounds.elevation_rad, bounds.azimuth_rad, bounds.speed_mps];
    let mut out = Vec::with_capacity(3 * m);
    for _ in 0..m {
        for (k, iv) in ivs.iter().enumerate() {
            let (lo, hi) = match centre {
                None => (iv.min, iv.max),
                Some(c) => {
                    let half = 0.5 * frac * iv.width();
                    if k == 1 {
                        (c[k] - half, c[k] + half)
                    } else {
                        ((c[k] - half).max(iv.min), (c[k] + half).min(iv.max))
                    }
                }
            };
            let v = if hi > lo {
                rng.random_range(lo..hi)
            } else {
                lo
            };
            out.push(if k == 1 {
                wrap(v, iv.min, iv.width())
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

/// The `k` best (point, value) pairs.
pub fn best_of(values: &[f64], points: &[f64], k: usize) -> Vec<([f64; 3], f64)> {
    let mut idx: Vec<usize> = (0..values.len()).collect();
    idx.sort_by(|a, b| values[*b].total_cmp(&values[*a]));
    idx.into_iter()
        .take(k)
        .map(|i| {
            (
                [points[3 * i], points[3 * i + 1], points[3 * i + 2]],
                values[i],
            )
        })
        .collect()
}

/// Maximises `obj` over the box; returns the best θ and its value. `seeds` are extra points scored
/// with the candidates (e.g. the last optimum).
pub fn maximise(
    obj: &dyn Objective,
    bounds: &LaunchBounds,
    search: &Search,
    seeds: &[[f64; 3]],
    rng: &mut dyn Rng,
) -> ([f64; 3], f64) {
    match *search {
        Search::Budget { first, refine } => {
            let mut pts = uniform_points(bounds, None, 1.0, first.max(1), rng);
            pts.extend(seeds.iter().flatten());
            let v = obj.values(&pts);
            let (c, cv) = best_of(&v, &pts, 1)[0];
            let local = uniform_points(bounds, Some(&c), 0.2, refine, rng);
            let lv = obj.values(&local);
            match best_of(&lv, &local, 1).first() {
                Some(&(p, pv)) if pv > cv => (p, pv),
                _ => (c, cv),
            }
        }
        Search::Polished {
            candidates,
            polish,
            iters,
        } => {
            let mut pts = uniform_points(bounds, None, 1.0, candidates.max(1), rng);
            pts.extend(seeds.iter().flatten());
            let v = obj.values(&pts);
            let mut best = best_of(&v, &pts, 1)[0];
            for (start, _) in best_of(&v, &pts, polish) {
                let (p, pv) = polish_one(obj, bounds, start, iters);
                if pv > best.1 {
                    best = (p, pv);
                }
            }
            best
        }
    }
}

/// The unbounded coordinates of the polish: u = logit for elevation and speed, the angle itself for
/// the azimuth.
struct Polish<'a> {
    obj: &'a dyn Objective,
    bounds: &'a LaunchBounds,
}

fn sigmoid(u: f64) -> f64 {
    1.0 / (1.0 + (-u).exp())
}

impl Polish<'_> {
    fn theta(&self, u: &[f64]) -> [f64; 3] {
        let e = self.bounds.elevation_rad;
        let s = self.bounds.speed_mps;
        [
            e.min + e.width() * sigmoid(u[0]),
            wrap(
                u[1],
                self.bounds.azimuth_rad.min,
                self.bounds.azimuth_rad.width(),
            ),
            s.min + s.width() * sigmoid(u[2]),
        ]
    }

    fn u(&self, t: &[f64; 3]) -> Vec<f64> {
        let logit = |x: f64, lo: f64, w: f64| {
            let p = if w > 0.0 {
                ((x - lo) / w).clamp(1e-6, 1.0 - 1e-6)
            } else {
                0.5
            };
            (p / (1.0 - p)).ln()
        };
        vec![
            logit(
                t[0],
                self.bounds.elevation_rad.min,
                self.bounds.elevation_rad.width(),
            ),
            t[1],
            logit(
                t[2],
                self.bounds.speed_mps.min,
                self.bounds.speed_mps.width(),
            ),
        ]
    }
}

impl CostFunction for Polish<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, u: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        Ok(-self.obj.values(&self.theta(u))[0])
    }
}

impl Gradient for Polish<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, u: &Vec<f64>) -> Result<Vec<f64>, argmin::core::Error> {
        let t = self.theta(u);
        let (_, g) = self.obj.value_grad(&t);
        let (se, ss) = (sigmoid(u[0]), sigmoid(u[2]));
        Ok(vec![
            -g[0] * self.bounds.elevation_rad.width() * se * (1.0 - se),
            -g[1],
            -g[2] * self.bounds.speed_mps.width() * ss * (1.0 - ss),
        ])
    }
}

/// L-BFGS from `start`; returns the better of the start and the end point.
pub fn polish_one(
    obj: &dyn Objective,
    bounds: &LaunchBounds,
    start: [f64; 3],
    iters: u64,
) -> ([f64; 3], f64) {
    let problem = Polish { obj, bounds };
    let u0 = problem.u(&start);
    let v0 = obj.values(&start)[0];
    let run = Executor::new(
        Polish { obj, bounds },
        LBFGS::new(MoreThuenteLineSearch::new(), 5),
    )
    .configure(|s| s.param(u0).max_iters(iters))
    .timer(false)
    .run();
    match run {
        Ok(res) => match res.state().get_best_param() {
            Some(u) if -res.state().get_best_cost() > v0 => {
                (problem.theta(u), -res.state().get_best_cost())
            }
            _ => (start, v0),
        },
        Err(_) => (start, v0),
    }
}
