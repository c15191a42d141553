//! Hyperparameters: fixed values, or fitted by maximising the log marginal likelihood (optionally
//! with log-normal priors: MAP), averaged over output columns so that one set serves every column
//! (FCPS: a fixed set of targets, then one factor for all of them) and the priors weigh the same
//! whatever the number of columns.
//!
//! The optimiser is argmin's L-BFGS with a Moré–Thuente line search (a maintained crate rather than a
//! hand-written quasi-Newton method; analytic gradients; no bounds of its own, so each log-parameter
//! is mapped to its box by θ = lo + (hi − lo)·sigmoid(u)). Multi-start: the warm start (if given) and
//! seeded uniform draws in the log box; the best end point wins.
//!
//! Gradient (Rasmussen & Williams eq. 5.9, summed over T columns):
//! ∂L/∂θ = ½ tr((Σ_t α_t α_tᵀ − T K⁻¹) ∂K/∂θ).

use std::cell::{Cell, RefCell};

use argmin::core::{CostFunction, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::GpError;
use super::dense::sub_scaled_wtw;
use super::factor::Factor;
use super::kernel::Kernel;
use super::model::{Gp, GpSpec, PriorMean, gram};

/// A log-normal prior on one hyperparameter: log θ ~ N(mu, sd²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LogNormalPrior {
    /// Mean of log θ.
    pub mu: f64,
    /// Standard deviation of log θ (> 0).
    pub sd: f64,
}

/// How to fit. Parameters are, in order: log ℓ_1 … log ℓ_d, log σ_signal, log σ_noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSpec {
    /// Box of each log-parameter, [lo, hi] with lo < hi.
    pub log_bounds: Vec<[f64; 2]>,
    /// Optional prior per parameter (same order; empty for none).
    #[serde(default)]
    pub priors: Vec<Option<LogNormalPrior>>,
    /// Random starts besides the warm start (≥ 1 when there is no warm start).
    pub starts: usize,
    /// L-BFGS iterations per start.
    pub max_iters: u64,
    /// Seed of the start draws.
    pub seed: u64,
}

impl FitSpec {
    /// Moves the whole fit by `delta` in log-parameters (same order): its box and its priors'
    /// centres, so a changed starting point (a sweep's) carries its priors with it.
    pub fn shift(&mut self, delta: &[f64]) {
        for (b, d) in self.log_bounds.iter_mut().zip(delta) {
            b[0] += d;
            b[1] += d;
        }
        for (p, d) in self.priors.iter_mut().zip(delta) {
            if let Some(p) = p {
                p.mu += d;
            }
        }
    }
}

/// Fixed or fitted hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Hyperparameters {
    /// Keep the spec's kernel and noise as they are (e.g. the authors' constants in raw units).
    Fixed,
    /// Fit on the data, on a schedule, each fit warm-started from the last.
    Fit {
        /// How to fit.
        fit: FitSpec,
        /// When.
        schedule: RefitSchedule,
    },
}

impl Hyperparameters {
    /// The fit due with `n` data points, if one is.
    pub fn due(&self, n: usize) -> Option<&FitSpec> {
        match self {
            Hyperparameters::Fit { fit, schedule } if schedule.due(n) => Some(fit),
            _ => None,
        }
    }
}

/// When hyperparameters are refitted: after the n-th data point for n = first, 2·first, 4·first, …
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RefitSchedule {
    /// Data points before the first refit (> 0).
    pub first: usize,
}

impl RefitSchedule {
    /// True when a refit is due with `n` data points.
    pub fn due(&self, n: usize) -> bool {
        self.first > 0
            && n >= self.first
            && n.is_multiple_of(self.first)
            && (n / self.first).is_power_of_two()
    }
}

/// The result of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOutcome {
    /// The spec with the fitted kernel and noise.
    pub spec: GpSpec,
    /// Best log-parameters, in the [`FitSpec`] order.
    pub log_params: Vec<f64>,
    /// Mean log marginal likelihood per column (+ log prior) there.
    pub objective: f64,
    /// Objective evaluations over all starts.
    pub evaluations: usize,
}

/// The log-parameters of a spec: kernel's, then log noise sd.
pub fn spec_log_params(spec: &GpSpec) -> Vec<f64> {
    let mut p = spec.kernel.log_params();
    p.push(spec.noise_sd.ln());
    p
}

/// A copy of `spec` with the given log-parameters.
pub fn with_log_params(spec: &GpSpec, p: &[f64]) -> GpSpec {
    let mut s = spec.clone();
    let k = s.kernel.n_params();
    s.kernel.set_log_params(&p[..k]);
    s.noise_sd = p[k].exp();
    s
}

/// The objective of a fit and its gradient in log-parameters, for scaled inputs `x` (row-major
/// n × d) and outputs `y` (n × t) with the spec's prior mean.
pub fn log_marginal_likelihood_with_grad(
    spec: &GpSpec,
    x_scaled: &[f64],
    y: &DMatrix<f64>,
) -> Result<(f64, Vec<f64>), GpError> {
    let dim = spec.kernel.dim();
    let d = dim.max(1);
    let n = y.nrows();
    let t = y.ncols() as f64;
    let noise_var = spec.noise_sd * spec.noise_sd;
    let factor = Factor::new(&gram(&spec.kernel, x_scaled, dim, noise_var))?;
    let mut r = y.clone();
    for c in 0..y.ncols() {
        let m = match spec.mean {
            PriorMean::Zero => 0.0,
            PriorMean::Constant(m) => m,
            PriorMean::OutputMean if n > 0 => y.column(c).mean(),
            PriorMean::OutputMean => 0.0,
        };
        r.column_mut(c).add_scalar_mut(-m);
    }
    let alpha_t = factor.solve_transposed(&r); // t × n
    let fit: f64 = r
        .iter()
        .zip(alpha_t.transpose().iter())
        .map(|(a, b)| a * b)
        .sum();
    let value = -0.5 * fit
        - 0.5 * t * factor.log_det()
        - 0.5 * t * n as f64 * (2.0 * std::f64::consts::PI).ln();
    // A = Σ_t α_t α_tᵀ − T K⁻¹, K⁻¹ = WᵀW.
    let w = factor.w();
    let mut a = alpha_t.tr_mul(&alpha_t);
    sub_scaled_wtw(&mut a, &w, t);
    let np = spec.kernel.n_params();
    let mut grad = vec![0.0; np + 1];
    let mut g = vec![0.0; np];
    for (i, xi) in x_scaled.chunks_exact(d).enumerate() {
        for (j, xj) in x_scaled.chunks_exact(d).enumerate().take(i + 1) {
            spec.kernel.eval_grad_params(xi, xj, &mut g);
            // Off-diagonal entries appear twice in the trace.
            let weight = if i == j { 0.5 * a[(i, i)] } else { a[(i, j)] };
            for (gp, gk) in grad.iter_mut().zip(&g) {
                *gp += weight * gk;
            }
        }
    }
    // ∂K/∂log σ_n = 2σ_n² I (the jitter is not a parameter).
    grad[np] = noise_var * a.trace();
    Ok((value, grad))
}

fn sigmoid(u: f64) -> f64 {
    1.0 / (1.0 + (-u).exp())
}

/// The last evaluation: (u, cost, gradient in u) — argmin asks for cost and gradient separately.
type Evaluation = (Vec<f64>, f64, Vec<f64>);

struct Problem<'a> {
    spec: &'a GpSpec,
    x: &'a [f64],
    y: &'a DMatrix<f64>,
    fit: &'a FitSpec,
    cache: RefCell<Option<Evaluation>>,
    evaluations: &'a Cell<usize>,
}

impl Problem<'_> {
    fn log_params(&self, u: &[f64]) -> Vec<f64> {
        u.iter()
            .zip(&self.fit.log_bounds)
            .map(|(u, [lo, hi])| lo + (hi - lo) * sigmoid(*u))
            .collect()
    }

    /// Negative objective and its gradient in u.
    fn evaluate(&self, u: &[f64]) -> (f64, Vec<f64>) {
        if let Some((cu, c, g)) = self.cache.borrow().as_ref()
            && cu.as_slice() == u
        {
            return (*c, g.clone());
        }
        self.evaluations.set(self.evaluations.get() + 1);
        let p = self.log_params(u);
        let spec = with_log_params(self.spec, &p);
        let (cost, grad_u) = match log_marginal_likelihood_with_grad(&spec, self.x, self.y) {
            Ok((v, g)) => {
                // The mean over columns, so that the priors keep their weight however many
                // columns (FCPS targets) share the fit.
                let t = self.y.ncols().max(1) as f64;
                let mut v = v / t;
                let mut g: Vec<f64> = g.iter().map(|x| x / t).collect();
                for (k, prior) in self.fit.priors.iter().enumerate() {
                    if let Some(pr) = prior {
                        let z = (p[k] - pr.mu) / pr.sd;
                        v -= 0.5 * z * z;
                        g[k] -= z / pr.sd;
                    }
                }
                let gu: Vec<f64> = g
                    .iter()
                    .zip(u)
                    .zip(&self.fit.log_bounds)
                    .map(|((g, u), [lo, hi])| {
                        let s = sigmoid(*u);
                        -g * (hi - lo) * s * (1.0 - s)
                    })
                    .collect();
                (-v, gu)
            }
            // An infeasible point: a large cost and no direction, so the line search backs off.
            Err(_) => (1e300, vec![0.0; u.len()]),
        };
        *self.cache.borrow_mut() = Some((u.to_vec(), cost, grad_u.clone()));
        (cost, grad_u)
    }
}

impl CostFunction for Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, u: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        Ok(self.evaluate(u).0)
    }
}

impl Gradient for Problem<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, u: &Vec<f64>) -> Result<Vec<f64>, argmin::core::Error> {
        Ok(self.evaluate(u).1)
    }
}

/// Checks a fit spec against a GP spec.
fn check(spec: &GpSpec, fit: &FitSpec) -> Result<(), GpError> {
    let np = spec.kernel.n_params() + 1;
    if fit.log_bounds.len() != np {
        return Err(GpError::Shape {
            what: "log_bounds",
            expected: np,
            got: fit.log_bounds.len(),
        });
    }
    if !fit.priors.is_empty() && fit.priors.len() != np {
        return Err(GpError::Shape {
            what: "priors",
            expected: np,
            got: fit.priors.len(),
        });
    }
    for (k, [lo, hi]) in fit.log_bounds.iter().enumerate() {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(GpError::BadHyperparameter {
                what: format!("log_bounds[{k}]"),
                message: format!("[{lo}, {hi}] must be finite with lo < hi"),
            });
        }
    }
    for (k, p) in fit.priors.iter().enumerate() {
        if let Some(p) = p
            && !(p.mu.is_finite() && p.sd.is_finite() && p.sd > 0.0)
        {
            return Err(GpError::BadHyperparameter {
                what: format!("priors[{k}]"),
                message: "mu must be finite and sd finite and > 0".into(),
            });
        }
    }
    Ok(())
}

/// Fits the spec's kernel and noise to the GP's data. `warm_start` (log-parameters, e.g. the last
/// fit's) is tried first; then `fit.starts` seeded random starts.
pub fn fit(gp: &Gp, fit: &FitSpec, warm_start: Option<&[f64]>) -> Result<FitOutcome, GpError> {
    fit_data(gp.spec(), gp.inputs_scaled(), gp.outputs(), fit, warm_start)
}

/// [`fit`] on raw data: scaled inputs (row-major n × d) and outputs (n × t).
pub fn fit_data(
    spec: &GpSpec,
    x_scaled: &[f64],
    y: &DMatrix<f64>,
    fit: &FitSpec,
    warm_start: Option<&[f64]>,
) -> Result<FitOutcome, GpError> {
    check(spec, fit)?;
    let evaluations = Cell::new(0);
    let problem = || Problem {
        spec,
        x: x_scaled,
        y,
        fit,
        cache: RefCell::new(None),
        evaluations: &evaluations,
    };
    let to_u = |p: &[f64]| -> Vec<f64> {
        p.iter()
            .zip(&fit.log_bounds)
            .map(|(p, [lo, hi])| {
                let s = ((p - lo) / (hi - lo)).clamp(1e-6, 1.0 - 1e-6);
                (s / (1.0 - s)).ln()
            })
            .collect()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(fit.seed);
    let mut starts: Vec<Vec<f64>> = warm_start.map(&to_u).into_iter().collect();
    for _ in 0..fit.starts.max(usize::from(starts.is_empty())) {
        let p: Vec<f64> = fit
            .log_bounds
            .iter()
            .map(|[lo, hi]| rng.random_range(*lo..*hi))
            .collect();
        starts.push(to_u(&p));
    }
    let mut best: Option<(f64, Vec<f64>)> = None;
    for u0 in starts {
        let (c0, _) = problem().evaluate(&u0);
        let mut candidate = (c0, u0.clone());
        let solver = LBFGS::new(MoreThuenteLineSearch::new(), 7);
        let run = Executor::new(problem(), solver)
            .configure(|state| state.param(u0).max_iters(fit.max_iters))
            .timer(false)
            .run();
        if let Ok(res) = run
            && let Some(p) = res.state().get_best_param()
        {
            let c = res.state().get_best_cost();
            if c.is_finite() && c < candidate.0 {
                candidate = (c, p.clone());
            }
        }
        if best.as_ref().is_none_or(|(c, _)| candidate.0 < *c) {
            best = Some(candidate);
        }
    }
    let Some((cost, u)) = best.filter(|(c, _)| *c < 1e299) else {
        return Err(GpError::NotPositiveDefinite {
            n: y.nrows(),
            jitter: f64::NAN,
        });
    };
    let log_params = problem().log_params(&u);
    Ok(FitOutcome {
        spec: with_log_params(spec, &log_params),
        log_params,
        objective: -cost,
        evaluations: evaluations.get(),
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn refits_double() {
        let s = super::RefitSchedule { first: 10 };
        let due: Vec<usize> = (1..=400).filter(|n| s.due(*n)).collect();
        assert_eq!(due, vec![10, 20, 40, 80, 160, 320]);
    }
}
