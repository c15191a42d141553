//! The kept one-point paths of the polish: a value at one point that keeps what the gradient at
//! the same point needs (the kernel's factors s²·f′(r²), K(X, x), v = W k), and the gradient from
//! it — each equal bit for bit to the fresh path it stands in for ([`Gp::mean_for`] and
//! [`Gp::mean_with_grad_for`], [`Gp::predict_for`] and [`Gp::predict_with_grad_for`]), so a
//! search that uses them finds the same points.

use nalgebra::DMatrix;

use super::predict::means_from_cross;
use super::{Gp, Outputs, PointPrediction, Prediction};
use crate::gp::GpError;

impl Gp {
    /// The prediction at one point — [`Gp::predict_for`]'s there, bit for bit — and what
    /// [`Gp::predict_grad_with`] needs to give [`Gp::predict_with_grad_for`]'s values at the same
    /// point without the kernel's exponentials or the first triangular product: per training point
    /// the kernel factor s²·f′(r²), then K(X, x) and v = W k (3n values).
    pub fn predict_kept_for(
        &self,
        outputs: &Outputs,
        x_raw: &[f64],
    ) -> Result<(Prediction, Vec<f64>), GpError> {
        self.check_alpha(&outputs.alpha_t)?;
        let (kt, mut kept) = self.cross_kept(&self.one_point(x_raw)?);
        let v = self.factor.w_mul(&kt);
        let var_latent = self.vars_of_w_k(&v);
        kept.reserve(2 * self.len());
        kept.extend(kt.iter());
        kept.extend(v.iter());
        let prediction = Prediction {
            mean: means_from_cross(&kt, &outputs.means, &outputs.alpha_t),
            var_latent,
            noise_var: self.spec.noise_sd * self.spec.noise_sd,
        };
        Ok((prediction, kept))
    }

    /// [`Gp::predict_with_grad_for`] at `x_raw`, bit for bit, from what [`Gp::predict_kept_for`]
    /// kept at the same point: the kernel's input gradients from the kept factors (no
    /// exponential) and the kept v = W k (one triangular product fewer).
    pub fn predict_grad_with(
        &self,
        outputs: &Outputs,
        x_raw: &[f64],
        kept: &[f64],
    ) -> Result<PointPrediction, GpError> {
        self.check_alpha(&outputs.alpha_t)?;
        let n = self.len();
        if kept.len() != 3 * n {
            return Err(GpError::Shape {
                what: "kept prediction (3 n values)",
                expected: 3 * n,
                got: kept.len(),
            });
        }
        let xs = self.one_point(x_raw)?;
        let d = self.dim;
        let (factors, rest) = kept.split_at(n);
        let (k, v) = rest.split_at(n);
        let dk = DMatrix::from_vec(n, d, self.kernel_grads_with(&xs, factors));
        let k = DMatrix::from_column_slice(n, 1, k);
        let v = DMatrix::from_column_slice(n, 1, v);
        Ok(self.point_prediction(&k, &dk, &v, &outputs.means, &outputs.alpha_t))
    }

    /// Mean of output column `column` at one point — [`Gp::mean_for`]'s value there, bit for bit
    /// — and, per training point, the kernel's factor that [`Gp::mean_grad_with`] needs to give
    /// the gradient at the same point without evaluating the kernel again (a line search asks
    /// for the value and then the gradient at each of its points).
    pub fn mean_kept_for(
        &self,
        outputs: &Outputs,
        column: usize,
        x_raw: &[f64],
    ) -> Result<(f64, Vec<f64>), GpError> {
        self.check_alpha(&outputs.alpha_t)?;
        Self::check_column(outputs, column)?;
        let (kt, factors) = self.cross_kept(&self.one_point(x_raw)?);
        let mean = means_from_cross(&kt, &outputs.means, &outputs.alpha_t);
        Ok((mean[(column, 0)], factors))
    }

    /// The gradient of output column `column`'s mean in the raw inputs at `x_raw`, from the
    /// factors [`Gp::mean_kept_for`] returned at the same point: [`Gp::mean_with_grad_for`]'s
    /// gradient bit for bit, O(n d) with no kernel evaluation.
    pub fn mean_grad_with(
        &self,
        outputs: &Outputs,
        column: usize,
        x_raw: &[f64],
        factors: &[f64],
    ) -> Result<Vec<f64>, GpError> {
        self.check_alpha(&outputs.alpha_t)?;
        if factors.len() != self.len() {
            return Err(GpError::Shape {
                what: "kept kernel factors",
                expected: self.len(),
                got: factors.len(),
            });
        }
        Self::check_column(outputs, column)?;
        let xs = self.one_point(x_raw)?;
        let n = self.len();
        let dk = self.kernel_grads_with(&xs, factors);
        // αᵀ's row `column`: every `rows`-th value from `column` (column-major).
        let rows = outputs.alpha_t.nrows();
        let alpha: Vec<f64> = (outputs.alpha_t.as_slice().get(column..).unwrap_or(&[]))
            .iter()
            .step_by(rows.max(1))
            .copied()
            .collect();
        let mut grad = match self.dim {
            3 => weighted_sums::<3>(&alpha, &dk, n).to_vec(),
            4 => weighted_sums::<4>(&alpha, &dk, n).to_vec(),
            // BO-CPS: the target's two coordinates and θ's three.
            5 => weighted_sums::<5>(&alpha, &dk, n).to_vec(),
            _ => (dk.chunks_exact(n.max(1)).take(self.dim))
                .map(|col| weighted_sums::<1>(&alpha, col, n)[0])
                .collect(),
        };
        grad.resize(self.dim, 0.0);
        for (gr, s) in grad.iter_mut().zip(&self.spec.scaling.scale) {
            *gr *= s;
        }
        Ok(grad)
    }

    /// `column` must be one of the output columns of `outputs`.
    fn check_column(outputs: &Outputs, column: usize) -> Result<(), GpError> {
        if column < outputs.alpha_t.nrows() {
            Ok(())
        } else {
            Err(GpError::Shape {
                what: "output column",
                expected: outputs.alpha_t.nrows(),
                got: column,
            })
        }
    }

    /// K(X, x) at one scaled point — [`Gp::cross`]'s column, bit for bit (the same kernel
    /// evaluations in the same order) — with each training point's factor s²·f′(r²) for the
    /// gradient ([`crate::gp::kernel::Prepared::value_and_factor`]), a dimension at a time
    /// ([`crate::gp::kernel::Prepared::r2_many`]).
    fn cross_kept(&self, xs: &[f64]) -> (DMatrix<f64>, Vec<f64>) {
        let px = self.phases_of(xs);
        let kp = self.spec.kernel.prepared();
        let n = self.len();
        let mut k = vec![0.0; n];
        kp.r2_many(xs, &px, self.columns(), &mut k, None);
        let mut factors = vec![0.0; n];
        kp.values_and_factors_in_place(&mut k, &mut factors);
        (DMatrix::from_vec(n, 1, k), factors)
    }

    /// ∂k(x, x_i)/∂x (dimension-major, d × n) at one scaled point from the factors
    /// [`Gp::cross_kept`] returned there: [`crate::gp::kernel::Prepared::eval_grad_a`]'s gradient
    /// for every training point bit for bit (each slope times its factor), a dimension at a time.
    fn kernel_grads_with(&self, xs: &[f64], factors: &[f64]) -> Vec<f64> {
        let px = self.phases_of(xs);
        let kp = self.spec.kernel.prepared();
        let n = self.len();
        let mut r2 = vec![0.0; n];
        let mut dk = vec![0.0; n * self.dim];
        kp.r2_many(xs, &px, self.columns(), &mut r2, Some(&mut dk));
        for col in dk.chunks_exact_mut(n.max(1)) {
            for (g, f) in col.iter_mut().zip(factors) {
                *g *= f;
            }
        }
        dk
    }
}

/// Σ_i alpha_i · dk[c n + i] for each of the `D` dimensions c (`dk` dimension-major, n a
/// dimension), each summed over i in order from zero; the `D` sums side by side, so their chains
/// of additions overlap.
fn weighted_sums<const D: usize>(alpha: &[f64], dk: &[f64], n: usize) -> [f64; D] {
    let cols: [&[f64]; D] = std::array::from_fn(|c| &dk[c * n..(c + 1) * n]);
    let mut sums = [0.0; D];
    for (i, a) in alpha.iter().take(n).enumerate() {
        for c in 0..D {
            sums[c] += a * cols[c][i];
        }
    }
    sums
}
