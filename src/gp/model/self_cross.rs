//! K(X, X) without noise in the orientation of [`Gp::cross_raw`]: a learner whose candidate set
//! holds its own training inputs keeps it, grows it by a column per observation, and takes those
//! candidates' columns from it instead of evaluating the kernel n times for each of them.

use nalgebra::DMatrix;

use super::Gp;
use crate::gp::GpError;

impl Gp {
    /// K(X, X) (n × n, no noise) grown from `known`, the same matrix for the first n₀ ≤ n training
    /// points under this spec: its column j is [`Gp::cross_raw`] at training point j, bit for bit
    /// (the point scaled and phased as when it was appended; the kernel's r² rounds alike in either
    /// order — a difference and its negation square alike, as do the periodic sines — so one
    /// evaluation fills both triangles). With `known` empty, the whole matrix (n²/2 evaluations);
    /// after one append, n.
    pub fn grow_self_cross(&self, known: &DMatrix<f64>) -> Result<DMatrix<f64>, GpError> {
        let (n, n0) = (self.len(), known.nrows());
        if known.ncols() != n0 || n0 > n {
            return Err(GpError::Shape {
                what: "known K(X, X) (square, at most n)",
                expected: n0.min(n),
                got: known.ncols(),
            });
        }
        let mut k = DMatrix::zeros(n, n);
        k.view_mut((0, 0), (n0, n0)).copy_from(known);
        let kp = self.spec.kernel.prepared();
        let training: Vec<(&[f64], &[f64])> = self.training().collect();
        for (j, &(xj, pj)) in training.iter().enumerate().skip(n0) {
            for (i, &(xi, pi)) in training.iter().enumerate().take(j + 1) {
                let v = kp.eval(xi, pi, xj, pj);
                k[(i, j)] = v;
                k[(j, i)] = v;
            }
        }
        Ok(k)
    }

    /// K(X, X*) for raw points `xs_raw` (row-major m × d) followed by the columns `cols` of
    /// `self_cross` ([`Gp::grow_self_cross`]): [`Gp::cross_raw`] at those points and then at the
    /// training points `cols`, bit for bit, with no kernel evaluation for the latter.
    pub fn cross_raw_and_training(
        &self,
        xs_raw: &[f64],
        self_cross: &DMatrix<f64>,
        cols: &[usize],
    ) -> Result<DMatrix<f64>, GpError> {
        let n = self.len();
        self.check_n("K(X, X) rows", self_cross.nrows())?;
        self.check_n("K(X, X) columns", self_cross.ncols())?;
        if let Some(&bad) = cols.iter().find(|&&c| c >= n) {
            return Err(GpError::Shape {
                what: "training point index (below n)",
                expected: n,
                got: bad,
            });
        }
        let xs = self.scale_points(xs_raw)?;
        let m = xs.len() / self.dim.max(1);
        let mut kt = Vec::with_capacity(n * (m + cols.len()));
        self.cross_into(&xs, &mut kt);
        for &c in cols {
            kt.extend(self_cross.column(c).iter());
        }
        Ok(DMatrix::from_vec(n, m + cols.len(), kt))
    }
}
