//! K(X, X) without noise in the orientation of [`Gp::cross_raw`]: a learner whose candidate set
//! holds its own training inputs keeps it, grows it by a column per observation, and takes those
//! candidates' columns and means from it instead of evaluating the kernel n times for each of
//! them.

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

    /// Posterior means (t × |cols|) at the training points `cols` from `self_cross`
    /// ([`Gp::grow_self_cross`]): [`Gp::means_of`] of [`Gp::cross_raw`] at those points, bit for
    /// bit, with no kernel evaluation; read in place when `cols` is every training point in order.
    pub fn means_at_training(
        &self,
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
        if cols.len() == n && cols.iter().enumerate().all(|(i, &c)| i == c) {
            return self.means_of(self_cross);
        }
        self.means_of(&self_cross.select_columns(cols))
    }
}
