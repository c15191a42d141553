//! The objective FCPS-BO and BO-CPS hand to the optimiser: an acquisition of one output column of
//! a GP over θ, the inputs before θ pinned (FCPS-BO: the environment context; BO-CPS: the target
//! and the environment context). The greedy searches need the posterior mean alone and take the
//! mean-only paths of the GP; the training acquisitions take the variance too. The kept paths
//! ([`Objective::value_kept`], [`Objective::grad_after`]) give the fresh ones' values bit for bit.

use super::acquisition::Acquisition;
use super::optimise::Objective;
use super::prefixed;
use crate::gp::{CrossCache, Gp, Outputs, PointPrediction};

/// An acquisition of output column `column` of `outputs` (against `gp`'s factor) over θ at the
/// inputs `prefix` ++ θ.
pub(crate) struct ThetaAcquisition<'a> {
    pub gp: &'a Gp,
    pub outputs: &'a Outputs,
    pub column: usize,
    pub prefix: Vec<f64>,
    pub acq: Acquisition,
    /// The observation noise variance (for an acquisition on the noisy output).
    pub noise_var: f64,
    /// Kernel columns shared with other searches over `gp` (FCPS-BO's greedy DIRECT searches of
    /// one checkpoint), for the mean-only batch values: the same values, computed once a point.
    pub shared: Option<&'a CrossCache<'a>>,
}

impl ThetaAcquisition<'_> {
    fn input(&self, theta: &[f64]) -> Vec<f64> {
        prefixed(&self.prefix, theta, 3)
    }

    /// θ's coordinates among the inputs.
    fn theta_at(&self) -> std::ops::Range<usize> {
        self.prefix.len()..self.prefix.len() + 3
    }

    /// The acquisition's value and θ-gradient from a one-point prediction with gradients.
    fn scored(&self, p: &PointPrediction) -> (f64, Vec<f64>) {
        let c = self.column;
        let mean_grad: Vec<f64> = self.theta_at().map(|k| p.mean_grad[(c, k)]).collect();
        self.acq.value_grad(
            p.mean[c],
            &mean_grad,
            p.var_latent,
            &p.var_grad[self.theta_at()],
            self.noise_var,
        )
    }
}

impl Objective for ThetaAcquisition<'_> {
    fn values(&self, thetas: &[f64]) -> Vec<f64> {
        let xs = self.input(thetas);
        let failed = || vec![f64::NEG_INFINITY; thetas.len() / 3];
        if !self.acq.needs_variance() {
            let means = match self.shared {
                Some(cache) => cache
                    .cross_raw(&xs)
                    .and_then(|kt| self.gp.means_for_cross(self.outputs, &kt)),
                None => self.gp.mean_for(self.outputs, &xs),
            };
            return match means {
                Ok(m) => m.row(self.column).iter().copied().collect(),
                Err(_) => failed(),
            };
        }
        match self.gp.predict_for(self.outputs, &xs) {
            Ok(p) => (0..p.var_latent.len())
                .map(|j| {
                    self.acq
                        .value(p.mean[(self.column, j)], p.var_latent[j], self.noise_var)
                })
                .collect(),
            Err(_) => failed(),
        }
    }

    fn value_grad(&self, theta: &[f64]) -> (f64, Vec<f64>) {
        let x = self.input(theta);
        if !self.acq.needs_variance() {
            return match self.gp.mean_with_grad_for(self.outputs, self.column, &x) {
                Ok((m, g)) => (m, g[self.theta_at()].to_vec()),
                Err(_) => (f64::NEG_INFINITY, vec![0.0; 3]),
            };
        }
        match self.gp.predict_with_grad_for(self.outputs, &x) {
            Ok(p) => self.scored(&p),
            Err(_) => (f64::NEG_INFINITY, vec![0.0; 3]),
        }
    }

    fn value_kept(&self, theta: &[f64]) -> (f64, Option<Vec<f64>>) {
        let x = self.input(theta);
        if self.acq.needs_variance() {
            return match self.gp.predict_kept_for(self.outputs, &x) {
                Ok((p, kept)) => (
                    self.acq
                        .value(p.mean[(self.column, 0)], p.var_latent[0], self.noise_var),
                    Some(kept),
                ),
                Err(_) => (f64::NEG_INFINITY, None),
            };
        }
        match self.gp.mean_kept_for(self.outputs, self.column, &x) {
            Ok((m, kept)) => (m, Some(kept)),
            Err(_) => (f64::NEG_INFINITY, None),
        }
    }

    fn grad_after(&self, theta: &[f64], kept: &[f64]) -> Vec<f64> {
        let x = self.input(theta);
        if self.acq.needs_variance() {
            return match self.gp.predict_grad_with(self.outputs, &x, kept) {
                Ok(p) => self.scored(&p).1,
                Err(_) => vec![0.0; 3],
            };
        }
        match self.gp.mean_grad_with(self.outputs, self.column, &x, kept) {
            Ok(g) => g[self.theta_at()].to_vec(),
            Err(_) => vec![0.0; 3],
        }
    }
}
