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
        let mut dk = DMatrix::zeros(n, d);
        let mut g = vec![0.0; d];
        let px = self.phases_of(&xs);
        let kp = self.spec.kernel.prepared();
        for (i, ((xi, pi), &f)) in self.training().zip(factors).enumerate() {
            kp.grad_a_with(&xs, &px, xi, pi, f, &mut g);
            for (c, gc) in g.iter().enumerate() {
                dk[(i, c)] = *gc;
            }
        }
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
        let d = self.dim;
        let mut g = vec![0.0; d];
        let mut grad = vec![0.0; d];
        let px = self.phases_of(&xs);
        let kp = self.spec.kernel.prepared();
        for (i, ((xi, pi), &f)) in self.training().zip(factors).enumerate() {
            let a = outputs.alpha_t[(column, i)];
            kp.grad_a_with(&xs, &px, xi, pi, f, &mut g);
            for (gr, gk) in grad.iter_mut().zip(&g) {
                *gr += a * gk;
            }
        }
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
    /// gradient ([`crate::gp::kernel::Prepared::eval_keep`]).
    fn cross_kept(&self, xs: &[f64]) -> (DMatrix<f64>, Vec<f64>) {
        let px = self.phases_of(xs);
        let kp = self.spec.kernel.prepared();
        let mut factors = Vec::with_capacity(self.len());
        let kt = DMatrix::from_iterator(
            self.len(),
            1,
            self.training().map(|(xi, pi)| {
                let (k, f) = kp.eval_keep(xi, pi, xs, &px);
                factors.push(f);
                k
            }),
        );
        (kt, factors)
    }
}
