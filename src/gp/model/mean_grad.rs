//! Posterior means and their input gradients alone, at one point or many: the Gauss–Newton steps
//! of the outcome learner's ridge search take thousands of them a search and need no variance.

use nalgebra::DMatrix;

use super::{Gp, Outputs};
use crate::gp::GpError;

/// The means of every output column (t) and their gradients in the raw inputs (t × d) at one point.
pub type MeanGrad = (Vec<f64>, DMatrix<f64>);

impl Gp {
    /// Means of every output column and their gradients in the raw inputs (t × d) at each of m
    /// raw points (row-major m × d), with no variance work: one kernel row and its gradient a
    /// point (O(n d)), every sum over the training points in their order — a point's values do
    /// not depend on the other points asked with it.
    pub fn means_with_grad_many(
        &self,
        outputs: &Outputs,
        xs_raw: &[f64],
    ) -> Result<Vec<MeanGrad>, GpError> {
        self.check_alpha(&outputs.alpha_t)?;
        let xs = self.scale_points(xs_raw)?;
        let (n, d, t) = (self.len(), self.dim, outputs.alpha_t.nrows());
        let (mut k, mut dk) = (vec![0.0; n], vec![0.0; n * d]);
        let px = self.phases_of(&xs);
        let kp = self.spec.kernel.prepared();
        let alpha = outputs.alpha_t.as_slice();
        let scale = &self.spec.scaling.scale;
        let mut out = Vec::with_capacity(xs.len() / d.max(1));
        for (j, x) in xs.chunks_exact(d.max(1)).enumerate() {
            self.cross_with_grad_into(&kp, x, &px[self.phase(j)], &mut k, &mut dk);
            // Per output column: the mean, then its d gradient entries.
            let acc = match (t, d) {
                (2, 3) => sums::<2, 3>(alpha, &k, &dk),
                (2, 4) => sums::<2, 4>(alpha, &k, &dk),
                (2, 5) => sums::<2, 5>(alpha, &k, &dk),
                _ => sums_any(t, d, alpha, &k, &dk),
            };
            let mean = (0..t)
                .map(|c| outputs.means[c] + acc[c * (d + 1)])
                .collect();
            let grad = DMatrix::from_fn(t, d, |c, col| acc[c * (d + 1) + 1 + col] * scale[col]);
            out.push((mean, grad));
        }
        Ok(out)
    }
}

/// Σ_i α_ci k_i and Σ_i α_ci ∂k_i/∂x_e for every output column c and input e, each summed over
/// the training points in order; laid out a column at a time (the mean's sum, then its d
/// gradient sums). `alpha` is αᵀ column-major (t values a training point), `dk` dimension-major.
fn sums_any(t: usize, d: usize, alpha: &[f64], k: &[f64], dk: &[f64]) -> Vec<f64> {
    let n = k.len();
    let mut acc = vec![0.0; t * (d + 1)];
    for (i, a) in alpha.chunks_exact(t.max(1)).enumerate() {
        for (row, ac) in acc.chunks_exact_mut(d + 1).zip(a) {
            row[0] += ac * k[i];
            for (c, r) in row[1..].iter_mut().enumerate() {
                *r += ac * dk[c * n + i];
            }
        }
    }
    acc
}

/// [`sums_any`] for t output columns and d inputs known when compiled: the same sums, each in the
/// same order, with the loops over columns and inputs unrolled.
fn sums<const T: usize, const D: usize>(alpha: &[f64], k: &[f64], dk: &[f64]) -> Vec<f64> {
    let n = k.len();
    let cols: [&[f64]; D] = std::array::from_fn(|c| &dk[c * n..(c + 1) * n]);
    let mut mean = [0.0; T];
    let mut grad = [[0.0; D]; T];
    for (i, (a, &ki)) in alpha.chunks_exact(T).zip(k).enumerate() {
        let g: [f64; D] = std::array::from_fn(|c| cols[c][i]);
        for r in 0..T {
            mean[r] += a[r] * ki;
            for c in 0..D {
                grad[r][c] += a[r] * g[c];
            }
        }
    }
    let mut acc = Vec::with_capacity(T * (D + 1));
    for r in 0..T {
        acc.push(mean[r]);
        acc.extend_from_slice(&grad[r]);
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::sums_any;

    /// The unrolled sums are the general ones bit for bit, for every shape the dispatch names.
    #[test]
    fn unrolled_sums_are_the_general_ones() {
        let n = 37;
        let value =
            |i: usize| ((i * 7919 % 1000) as f64 / 997.0 - 0.4) * 1.3e-3f64.powi((i % 5) as i32);
        for d in [3, 4, 5] {
            let alpha: Vec<f64> = (0..2 * n).map(|i| value(i + 11)).collect();
            let k: Vec<f64> = (0..n).map(|i| value(3 * i + 5)).collect();
            let dk: Vec<f64> = (0..d * n).map(|i| value(7 * i + 1)).collect();
            let fast = match d {
                3 => super::sums::<2, 3>(&alpha, &k, &dk),
                4 => super::sums::<2, 4>(&alpha, &k, &dk),
                _ => super::sums::<2, 5>(&alpha, &k, &dk),
            };
            let general = sums_any(2, d, &alpha, &k, &dk);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&fast), bits(&general), "d = {d}");
        }
    }
}
