//! Prediction from a conditioned [`Gp`]: batched means and variances, their input gradients, the
//! mean-only fast paths of greedy search, the posterior covariance over a set and joint samples.

use nalgebra::DMatrix;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use super::{Gp, Outputs, PointPrediction, Prediction, Whitened, gram};
use crate::gp::factor::Factor;
use crate::gp::kernel::{Kernel, Prepared};
use crate::gp::product::product;
use crate::gp::{GpError, dense};

impl Gp {
    /// αᵀ must have one column per training point.
    pub(super) fn check_alpha(&self, alpha_t: &DMatrix<f64>) -> Result<(), GpError> {
        self.check_n("αᵀ columns", alpha_t.ncols())
    }

    /// `got`, the training points an argument has an entry for (`what`), is n.
    pub(super) fn check_n(&self, what: &'static str, got: usize) -> Result<(), GpError> {
        if got == self.len() {
            Ok(())
        } else {
            Err(GpError::Shape {
                what,
                expected: self.len(),
                got,
            })
        }
    }

    /// Means (t × m) and latent variances (m) at m raw candidates (row-major m × d): one kernel
    /// matrix, one product with αᵀ, one triangular product with W.
    pub fn predict(&self, xs_raw: &[f64]) -> Result<Prediction, GpError> {
        self.predict_parts(xs_raw, &self.current.means, &self.current.alpha_t)
    }

    /// [`Gp::predict`] for other outputs computed against this factor.
    pub fn predict_for(&self, outputs: &Outputs, xs_raw: &[f64]) -> Result<Prediction, GpError> {
        self.predict_parts(xs_raw, &outputs.means, &outputs.alpha_t)
    }

    fn predict_parts(
        &self,
        xs_raw: &[f64],
        means: &[f64],
        alpha_t: &DMatrix<f64>,
    ) -> Result<Prediction, GpError> {
        self.check_alpha(alpha_t)?;
        let xs = self.scale_points(xs_raw)?;
        let kt = self.cross(&xs);
        Ok(Prediction {
            mean: means_from_cross(&kt, means, alpha_t),
            var_latent: self.vars_from_cross(&kt),
            noise_var: self.spec.noise_sd * self.spec.noise_sd,
        })
    }

    /// Latent variances from K(X, X*): k** − |W k*|² per column, floored at 0.
    fn vars_from_cross(&self, kt: &DMatrix<f64>) -> Vec<f64> {
        self.vars_of_w_k(&self.factor.w_mul(kt))
    }

    /// Latent variances from W K(X, X*): k** − |v|² per column, floored at 0.
    pub(super) fn vars_of_w_k(&self, v: &DMatrix<f64>) -> Vec<f64> {
        let kss = self.spec.kernel.diag();
        v.column_iter()
            .map(|c| (kss - c.norm_squared()).max(0.0))
            .collect()
    }

    /// K(X, X*) given by a caller has one row per training point.
    fn check_cross(&self, kt: &DMatrix<f64>) -> Result<(), GpError> {
        self.check_n("K(X, X*) rows", kt.nrows())
    }

    /// Means, latent variance and their gradients in the raw inputs at one point.
    pub fn predict_with_grad(&self, x_raw: &[f64]) -> Result<PointPrediction, GpError> {
        self.predict_with_grad_parts(x_raw, &self.current.means, &self.current.alpha_t)
    }

    /// [`Gp::predict_with_grad`] for other outputs computed against this factor.
    pub fn predict_with_grad_for(
        &self,
        outputs: &Outputs,
        x_raw: &[f64],
    ) -> Result<PointPrediction, GpError> {
        self.predict_with_grad_parts(x_raw, &outputs.means, &outputs.alpha_t)
    }

    fn predict_with_grad_parts(
        &self,
        x_raw: &[f64],
        means: &[f64],
        alpha_t: &DMatrix<f64>,
    ) -> Result<PointPrediction, GpError> {
        self.check_alpha(alpha_t)?;
        let xs = self.one_point(x_raw)?;
        let (n, d) = (self.len(), self.dim);
        let mut k = DMatrix::zeros(n, 1);
        let mut dk = DMatrix::zeros(n, d);
        let px = self.phases_of(&xs);
        let kp = self.spec.kernel.prepared();
        self.cross_with_grad_into(&kp, &xs, &px, k.as_mut_slice(), dk.as_mut_slice());
        let v = self.factor.w_mul(&k);
        Ok(self.point_prediction(&k, &dk, &v, means, alpha_t))
    }

    /// Means, latent variance and their gradients at one point from K(X, x) (n × 1), its input
    /// gradients (n × d) and v = W k.
    pub(super) fn point_prediction(
        &self,
        k: &DMatrix<f64>,
        dk: &DMatrix<f64>,
        v: &DMatrix<f64>,
        means: &[f64],
        alpha_t: &DMatrix<f64>,
    ) -> PointPrediction {
        let mean: Vec<f64> = product(alpha_t, k)
            .iter()
            .zip(means)
            .map(|(a, m)| a + m)
            .collect();
        let mut mean_grad = product(alpha_t, dk);
        // v = W k*, u = K⁻¹ k* = Wᵀ v (n); ∂σ²/∂x = −2 dkᵀ u, since k** does not depend on x.
        let u = self.factor.mul_w(&v.transpose());
        let var_latent = (self.spec.kernel.diag() - v.norm_squared()).max(0.0);
        let mut var_grad: Vec<f64> = product(&u, dk).iter().map(|x| -2.0 * x).collect();
        for (c, s) in self.spec.scaling.scale.iter().enumerate() {
            mean_grad.column_mut(c).scale_mut(*s);
            var_grad[c] *= s;
        }
        PointPrediction {
            mean,
            mean_grad,
            var_latent,
            var_grad,
        }
    }

    /// [`Gp::predict_with_grad`] at m points at once (raw, row-major m × d): one kernel matrix
    /// with its input gradients, then matrix products for all points together — two blocked
    /// triangular products give v = W k and u = K⁻¹ k = Wᵀ v for every point, where the one-point
    /// path does two matrix–vector products per point. The values agree with the one-point path to
    /// rounding (the products sum in another order).
    pub fn predict_with_grad_many(&self, xs_raw: &[f64]) -> Result<Vec<PointPrediction>, GpError> {
        let outputs = &self.current;
        let xs = self.scale_points(xs_raw)?;
        let (n, d, t) = (self.len(), self.dim, outputs.alpha_t.nrows());
        if d == 0 {
            return Err(GpError::Shape {
                what: "input dimension",
                expected: 1,
                got: 0,
            });
        }
        let m = xs.len() / d;
        // K(X, x_j) (n × m) and its input gradients (n × m·d: column j·d + c is ∂/∂x_c at point
        // j, scaled units).
        let mut k = DMatrix::zeros(n, m);
        let mut dk = DMatrix::zeros(n, m * d);
        let px = self.phases_of(&xs);
        let kp = self.spec.kernel.prepared();
        // Column j of k and columns j·d.. of dk are contiguous (column-major).
        let dks = dk.as_mut_slice().chunks_exact_mut((n * d).max(1));
        for (((j, xj), kj), dkj) in xs
            .chunks_exact(d)
            .enumerate()
            .zip(k.column_iter_mut())
            .zip(dks)
        {
            let kj = kj.data.into_slice_mut();
            self.cross_with_grad_into(&kp, xj, &px[self.phase(j)], kj, dkj);
        }
        let mean = product(&outputs.alpha_t, &k);
        let mean_grad = product(&outputs.alpha_t, &dk);
        let v = self.factor.w_mul(&k);
        let u = self.factor.mul_w(&v.transpose());
        let (scale, kss) = (&self.spec.scaling.scale, self.spec.kernel.diag());
        Ok((0..m)
            .map(|j| PointPrediction {
                mean: (0..t).map(|r| mean[(r, j)] + outputs.means[r]).collect(),
                mean_grad: DMatrix::from_fn(t, d, |r, c| mean_grad[(r, j * d + c)] * scale[c]),
                var_latent: (kss - v.column(j).norm_squared()).max(0.0),
                var_grad: (0..d)
                    .map(|c| -2.0 * u.row(j).transpose().dot(&dk.column(j * d + c)) * scale[c])
                    .collect(),
            })
            .collect())
    }

    /// K(X, X*) (n × m) at m raw points (row-major m × d), for [`Gp::means_of`] and
    /// [`Gp::latent_vars_of`]: a search that screens many points by their means and scores a few
    /// of them in full computes the kernel once.
    pub fn cross_raw(&self, xs_raw: &[f64]) -> Result<DMatrix<f64>, GpError> {
        let xs = self.scale_points(xs_raw)?;
        Ok(self.cross(&xs))
    }

    /// Posterior means (t × m) from K(X, X*) of [`Gp::cross_raw`]: the values of [`Gp::predict`]
    /// at those points, bit for bit (the same function computes both; each column alone).
    pub fn means_of(&self, kt: &DMatrix<f64>) -> Result<DMatrix<f64>, GpError> {
        self.check_cross(kt)?;
        Ok(means_from_cross(
            kt,
            &self.current.means,
            &self.current.alpha_t,
        ))
    }

    /// Latent variances from K(X, X*) of [`Gp::cross_raw`] (or columns of it the caller chose):
    /// for more than five columns the values of [`Gp::predict`] at those points, bit for bit
    /// (the same function computes both; the blocked product with W treats each column alike).
    pub fn latent_vars_of(&self, kt: &DMatrix<f64>) -> Result<Vec<f64>, GpError> {
        self.check_cross(kt)?;
        Ok(self.vars_from_cross(kt))
    }

    /// Posterior means only (t × m) for `outputs`: O(m n (d + t)), no variance work.
    pub fn mean_for(&self, outputs: &Outputs, xs_raw: &[f64]) -> Result<DMatrix<f64>, GpError> {
        self.check_alpha(&outputs.alpha_t)?;
        let xs = self.scale_points(xs_raw)?;
        Ok(means_from_cross(
            &self.cross(&xs),
            &outputs.means,
            &outputs.alpha_t,
        ))
    }

    /// Mean of output column `column` and its gradient in the raw inputs at one point: O(n d).
    pub fn mean_with_grad_for(
        &self,
        outputs: &Outputs,
        column: usize,
        x_raw: &[f64],
    ) -> Result<(f64, Vec<f64>), GpError> {
        if outputs.alpha_t.ncols() != self.len() || column >= outputs.alpha_t.nrows() {
            return Err(GpError::Shape {
                what: "αᵀ",
                expected: self.len(),
                got: outputs.alpha_t.ncols(),
            });
        }
        let xs = self.scale_points(x_raw)?;
        let d = self.dim;
        let mut g = vec![0.0; d];
        let mut grad = vec![0.0; d];
        let mut mean = outputs.means[column];
        let px = self.phases_of(&xs);
        let kp = self.spec.kernel.prepared();
        for (i, (xi, pi)) in self.training().enumerate() {
            let a = outputs.alpha_t[(column, i)];
            mean += a * kp.eval_grad_a(&xs, &px, xi, pi, &mut g);
            for (gr, gk) in grad.iter_mut().zip(&g) {
                *gr += a * gk;
            }
        }
        for (gr, s) in grad.iter_mut().zip(&self.spec.scaling.scale) {
            *gr *= s;
        }
        Ok((mean, grad))
    }

    /// k(x, X) into `k` (n) and its gradient in x (scaled units) into `dk` (dimension-major,
    /// d × n: an n × d column-major matrix) at one scaled point and its phases: the values of
    /// [`Prepared::eval_grad_a`] for each training point bit for bit, a dimension at a time over
    /// all of them.
    pub(super) fn cross_with_grad_into(
        &self,
        kp: &Prepared,
        x: &[f64],
        px: &[f64],
        k: &mut [f64],
        dk: &mut [f64],
    ) {
        let cols = self.columns();
        let n = cols.len();
        kp.r2_many(x, px, cols, k, Some(dk));
        let mut factor = vec![0.0; n];
        kp.values_and_factors_in_place(k, &mut factor);
        for dkc in dk.chunks_exact_mut(n.max(1)) {
            for (g, f) in dkc.iter_mut().zip(&factor) {
                *g *= f;
            }
        }
    }

    /// One raw point, scaled; anything but d values is an error.
    pub(super) fn one_point(&self, x_raw: &[f64]) -> Result<Vec<f64>, GpError> {
        let xs = self.scale_points(x_raw)?;
        if xs.len() != self.dim {
            return Err(GpError::Shape {
                what: "point",
                expected: self.dim,
                got: xs.len(),
            });
        }
        Ok(xs)
    }

    /// Posterior means of each context's column of `outputs` over a pool of trailing inputs
    /// (contexts × pool): a context is a prefix of the inputs (raw) and an output column, the pool
    /// `td` raw values a point for the remaining inputs. With a separable
    /// kernel k = σ² k_prefix·k_θ, K(X, pool) over θ is computed once and each context only weighs
    /// its rows: one matrix product for all contexts.
    pub fn pool_means(
        &self,
        outputs: &Outputs,
        contexts: &[(Vec<f64>, usize)],
        pool: &[f64],
        td: usize,
    ) -> Result<DMatrix<f64>, GpError> {
        let spec = self.spec();
        let t = outputs.alpha_t.nrows();
        let kernel = &spec.kernel;
        let d = kernel.length_scales.len();
        if td == 0 || td > d || !pool.len().is_multiple_of(td) {
            return Err(GpError::Shape {
                what: "pool (points of the trailing inputs)",
                expected: td.clamp(1, d.max(1)),
                got: pool.len(),
            });
        }
        let k = d - td;
        if let Some((prefix, _)) = contexts.iter().find(|(p, _)| p.len() != k) {
            return Err(GpError::Shape {
                what: "context prefix",
                expected: k,
                got: prefix.len(),
            });
        }
        if let Some((_, column)) = contexts.iter().find(|(_, c)| *c >= t) {
            return Err(GpError::Shape {
                what: "context output column",
                expected: t,
                got: *column,
            });
        }
        self.check_alpha(&outputs.alpha_t)?;
        let p = pool.len() / td;
        let n = self.len();
        if !kernel.separable() || n == 0 {
            let mut out = DMatrix::zeros(contexts.len(), p);
            for (c, (prefix, column)) in contexts.iter().enumerate() {
                let xs: Vec<f64> = pool
                    .chunks_exact(td)
                    .flat_map(|t| prefix.iter().chain(t).copied())
                    .collect();
                let m = self.mean_for(outputs, &xs)?;
                out.row_mut(c).copy_from(&m.row(*column));
            }
            return Ok(out);
        }
        let x = self.inputs_scaled();
        let scale = |v: &[f64], from: usize| -> Vec<f64> {
            v.iter()
                .enumerate()
                .map(|(i, x)| (x - spec.scaling.offset[from + i]) * spec.scaling.scale[from + i])
                .collect()
        };
        let pool_s: Vec<f64> = pool.chunks_exact(td).flat_map(|t| scale(t, k)).collect();
        // The training points' trailing inputs, row-major; a column of k_θ per pool point.
        let x_theta: Vec<f64> = x
            .chunks_exact(d)
            .flat_map(|xi| xi[k..].iter().copied())
            .collect();
        let mut k_theta = DMatrix::zeros(n, p);
        for (j, mut col) in k_theta.column_iter_mut().enumerate() {
            let b = &pool_s[td * j..td * (j + 1)];
            kernel.partial_many(k..d, &x_theta, b, col.as_mut_slice());
        }
        let s2 = kernel.signal_sd.powi(2);
        let prefixes: Vec<Vec<f64>> = contexts.iter().map(|(p, _)| scale(p, 0)).collect();
        let weights = DMatrix::from_fn(contexts.len(), n, |c, i| {
            let kp = kernel
                .partial(0..k, &x[d * i..d * i + k], &prefixes[c])
                .unwrap_or(0.0);
            s2 * kp * outputs.alpha_t[(contexts[c].1, i)]
        });
        let mut out = weights * k_theta;
        for (c, (_, column)) in contexts.iter().enumerate() {
            out.row_mut(c).add_scalar_mut(outputs.means[*column]);
        }
        Ok(out)
    }

    /// Raw points whitened against the training data: their scaled coordinates, K(X, X*) (n × m)
    /// and V = W K(X, X*) (n × m). Posterior means, variances and cross-covariances between any two
    /// whitened sets follow without touching the factor again ([`Gp::cross_cov`]).
    pub fn whiten(&self, xs_raw: &[f64]) -> Result<Whitened, GpError> {
        let xs = self.scale_points(xs_raw)?;
        let kt = self.cross(&xs);
        let v = self.factor.w_mul(&kt);
        Ok(Whitened { xs, kt, v })
    }

    /// Posterior means of every column of `outputs` at whitened points (t × m).
    pub fn mean_whitened(&self, outputs: &Outputs, w: &Whitened) -> Result<DMatrix<f64>, GpError> {
        self.check_alpha(&outputs.alpha_t)?;
        let mut mean = product(&outputs.alpha_t, &w.kt);
        for (c, mu) in outputs.means.iter().enumerate() {
            mean.row_mut(c).add_scalar_mut(*mu);
        }
        Ok(mean)
    }

    /// The latent posterior cross-covariance between two whitened sets (m_a × m_b):
    /// K(A, B) − V_aᵀ V_b, as nalgebra's `gemm_tr` makes it, bit for bit
    /// ([`crate::gp::dense::sub_cross`]).
    pub fn cross_cov(&self, a: &Whitened, b: &Whitened) -> DMatrix<f64> {
        let mut c = self.prior_between(a, b);
        crate::gp::dense::sub_cross(&mut c, &a.v, &b.v);
        c
    }

    /// K(A, B) (m_a × m_b) between two whitened sets, a column of B at a time.
    fn prior_between(&self, a: &Whitened, b: &Whitened) -> DMatrix<f64> {
        let d = self.dim.max(1);
        let (ma, mb) = (a.len(), b.len());
        let mut c = DMatrix::zeros(ma, mb);
        for (j, mut col) in c.column_iter_mut().enumerate() {
            let out = col.as_mut_slice();
            self.spec
                .kernel
                .eval_many(&a.xs[..d * ma], &b.xs[d * j..d * (j + 1)], out);
        }
        c
    }

    /// The latent posterior covariance of a whitened set (m × m): [`Gp::cross_cov`] of the set
    /// with itself, bit for bit, each pair of points' dot made once
    /// ([`crate::gp::dense::sub_gram`]).
    pub fn cov(&self, a: &Whitened) -> DMatrix<f64> {
        let mut c = self.prior_between(a, a);
        crate::gp::dense::sub_gram(&mut c, &a.v);
        c
    }

    /// Latent posterior variances at whitened points (m).
    pub fn var_whitened(&self, w: &Whitened) -> Vec<f64> {
        let kss = self.spec.kernel.diag();
        w.v.column_iter()
            .map(|c| (kss - c.norm_squared()).max(0.0))
            .collect()
    }

    /// The latent posterior covariance over m raw points (m × m): K** − VᵀV, V = W K*.
    pub fn posterior_cov(&self, xs_raw: &[f64]) -> Result<DMatrix<f64>, GpError> {
        let xs = self.scale_points(xs_raw)?;
        let d = self.dim.max(1);
        let kt = self.cross(&xs);
        let v = self.factor.w_mul(&kt);
        let mut cov = gram(&self.spec.kernel, &xs, d, 0.0);
        dense::sub_gram(&mut cov, &v);
        Ok(cov)
    }

    /// `n_samples` joint draws of the latent function of output column `column` at m raw points
    /// (m × n_samples), from an RNG the caller owns. The posterior covariance is factored with
    /// escalating jitter (posterior covariances are often numerically singular).
    pub fn sample_joint<R: Rng + ?Sized>(
        &self,
        xs_raw: &[f64],
        column: usize,
        n_samples: usize,
        rng: &mut R,
    ) -> Result<DMatrix<f64>, GpError> {
        if column >= self.n_outputs().max(1) {
            return Err(GpError::Shape {
                what: "output column",
                expected: self.n_outputs(),
                got: column,
            });
        }
        let pred = self.predict(xs_raw)?;
        let cov = self.posterior_cov(xs_raw)?;
        let mut cov = cov;
        // Jitter relative to the prior variance: posterior variances can be ~0.
        let m = cov.nrows();
        let floor = 1e-10 * self.spec.kernel.diag();
        for i in 0..m {
            cov[(i, i)] += floor;
        }
        let l = Factor::new(&cov)?.l();
        let z = DMatrix::from_fn(m, n_samples, |_, _| StandardNormal.sample(rng));
        let mut s = l * z;
        if self.n_outputs() > 0 {
            for (i, mut row) in s.row_iter_mut().enumerate() {
                row.add_scalar_mut(pred.mean[(column, i)]);
            }
        } else {
            let prior = self.column_means(&DMatrix::zeros(0, 1))[0];
            s.add_scalar_mut(prior);
        }
        Ok(s)
    }
}

/// Posterior means (t × m) from K(X, X*): αᵀ K* plus each output's prior mean.
pub(super) fn means_from_cross(
    kt: &DMatrix<f64>,
    means: &[f64],
    alpha_t: &DMatrix<f64>,
) -> DMatrix<f64> {
    let mut mean = product(alpha_t, kt);
    for (c, mu) in means.iter().enumerate() {
        mean.row_mut(c).add_scalar_mut(*mu);
    }
    mean
}
