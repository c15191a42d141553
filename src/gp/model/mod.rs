//! The GP model: inputs (scaled), outputs (one column per right-hand side), the shared factor, and
//! prediction.
//!
//! Shapes: n training points of dimension d, t output columns (t = 1 for an ordinary GP; FCPS puts
//! one column per query target: the inputs and the factor are shared, only the outputs differ),
//! m candidates. Rasmussen & Williams Alg. 2.1 throughout, with the inverse factor W = L⁻¹:
//! α = K⁻¹(y − m) = Wᵀ W (y − m); μ* = m + K*α; v = W k*; σ²* = k** − vᵀv.

mod cross_cache;
mod kept;
mod mean_grad;
mod predict;
mod self_cross;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

pub use cross_cache::CrossCache;
pub use mean_grad::MeanGrad;

use super::GpError;
use super::factor::Factor;
use super::kernel::{Columns, Kernel, Stationary};

/// The prior mean of every output column.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PriorMean {
    /// m(x) = 0 (the authors'). Every reward here is ≤ 0, so a zero prior is optimistic: away from
    /// the data the model expects a perfect shot.
    Zero,
    /// m(x) = c for every column.
    Constant(f64),
    /// m(x) = the column's mean of the training outputs (0 with no data).
    OutputMean,
}

/// An affine map applied to raw inputs before the kernel: x_scaled = (x − offset) ⊙ scale.
/// The kernel's length scales and periods are in scaled units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputScaling {
    /// Subtracted first, raw units.
    pub offset: Vec<f64>,
    /// Multiplied next.
    pub scale: Vec<f64>,
}

impl InputScaling {
    /// The identity on d dimensions.
    pub fn identity(d: usize) -> Self {
        Self {
            offset: vec![0.0; d],
            scale: vec![1.0; d],
        }
    }

    fn apply_into(&self, x: &[f64], out: &mut Vec<f64>) {
        out.extend(
            x.iter()
                .zip(&self.offset)
                .zip(&self.scale)
                .map(|((x, o), s)| (x - o) * s),
        );
    }
}

/// Everything but the data: kernel, noise, prior mean, input scaling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GpSpec {
    /// The covariance function (on scaled inputs).
    pub kernel: Stationary,
    /// Observation noise standard deviation (> 0 recommended; 0 relies on jitter).
    pub noise_sd: f64,
    /// Prior mean.
    pub mean: PriorMean,
    /// Input scaling.
    pub scaling: InputScaling,
}

/// Predictions at m candidates.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Posterior means, t × m (row = output column, column = candidate).
    pub mean: DMatrix<f64>,
    /// Latent posterior variances, m (the same for every output column: it does not depend on y).
    pub var_latent: Vec<f64>,
    /// Noise variance, to add for the variance of a new observation.
    pub noise_var: f64,
}

/// Prediction with input gradients at one point.
#[derive(Debug, Clone, PartialEq)]
pub struct PointPrediction {
    /// Posterior means, one per output column (t).
    pub mean: Vec<f64>,
    /// ∂mean/∂x, t × d, raw input units.
    pub mean_grad: DMatrix<f64>,
    /// Latent variance.
    pub var_latent: f64,
    /// ∂var/∂x, d, raw input units.
    pub var_grad: Vec<f64>,
}

/// The output-dependent part of a posterior: prior mean and αᵀ per column. Many of these can be
/// computed against one factor ([`Gp::alpha_for`]) and predicted with ([`Gp::predict_for`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Outputs {
    /// Prior mean per column (t).
    pub means: Vec<f64>,
    /// αᵀ = ((K + σ²I)⁻¹(Y − m))ᵀ, t × n.
    pub alpha_t: DMatrix<f64>,
}

/// Points whitened against a GP's training data ([`Gp::whiten`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Whitened {
    /// Scaled coordinates, row-major m × d.
    pub xs: Vec<f64>,
    /// K(X, X*), n × m.
    pub kt: DMatrix<f64>,
    /// W K(X, X*), n × m.
    pub v: DMatrix<f64>,
}

impl Whitened {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.kt.ncols()
    }

    /// True with no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A GP conditioned on data. Built from a [`GpSpec`] and data, so an unconditioned model cannot be
/// asked to predict.
#[derive(Debug, Clone)]
pub struct Gp {
    spec: GpSpec,
    dim: usize,
    /// Scaled inputs, row-major n × d.
    x: Vec<f64>,
    /// Their phases for the kernel's periodic dimensions ([`Stationary::phases_into`]), row-major
    /// n × 2·(periodic dimensions): the cross-covariances need no trigonometry per pair.
    phases: Vec<f64>,
    /// The inputs and phases laid out by dimension for the batched kernel evaluations, made
    /// when first asked for after the inputs change.
    columns: std::sync::OnceLock<Columns>,
    /// Outputs, n × t.
    y: DMatrix<f64>,
    factor: Factor,
    /// (K⁻¹Y)ᵀ, t × n, kept up to date in O(n t) per append.
    alpha_y_t: DMatrix<f64>,
    /// K⁻¹·1 (n): with it a change of prior mean costs O(n t).
    k_inv_ones: Vec<f64>,
    /// Prior means and αᵀ = (K⁻¹(Y − m))ᵀ = (K⁻¹Y)ᵀ − m (K⁻¹1)ᵀ (t × n) of the model's outputs.
    current: Outputs,
}

fn check_finite(what: &'static str, v: &[f64]) -> Result<(), GpError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(GpError::NonFinite { what })
    }
}

impl Gp {
    /// Conditions `spec` on inputs `x` (row-major n × d, raw units) and outputs `y` (n × t).
    pub fn new(spec: GpSpec, x: &[f64], y: DMatrix<f64>) -> Result<Self, GpError> {
        let dim = spec.kernel.dim();
        if spec.scaling.offset.len() != dim || spec.scaling.scale.len() != dim {
            return Err(GpError::Shape {
                what: "input scaling",
                expected: dim,
                got: spec.scaling.scale.len(),
            });
        }
        if !x.len().is_multiple_of(dim.max(1)) || x.len() / dim.max(1) != y.nrows() {
            return Err(GpError::Shape {
                what: "inputs (n × d values)",
                expected: y.nrows() * dim,
                got: x.len(),
            });
        }
        check_finite("inputs", x)?;
        let mut xs = Vec::with_capacity(x.len());
        for row in x.chunks_exact(dim.max(1)) {
            spec.scaling.apply_into(row, &mut xs);
        }
        Self::new_scaled(spec, &xs, y)
    }

    /// [`Gp::new`] from inputs already scaled by the spec's scaling (e.g. another model's
    /// [`Gp::inputs_scaled`], when refitting).
    pub fn new_scaled(spec: GpSpec, xs: &[f64], y: DMatrix<f64>) -> Result<Self, GpError> {
        let dim = spec.kernel.dim();
        if xs.len() != y.nrows() * dim {
            return Err(GpError::Shape {
                what: "inputs (n × d values)",
                expected: y.nrows() * dim,
                got: xs.len(),
            });
        }
        check_finite("inputs", xs)?;
        check_finite("outputs", y.as_slice())?;
        if !(spec.noise_sd.is_finite() && spec.noise_sd >= 0.0) {
            return Err(GpError::NonFinite { what: "noise sd" });
        }
        let xs = xs.to_vec();
        let factor = Factor::new(&gram(&spec.kernel, &xs, dim, spec.noise_sd * spec.noise_sd))?;
        let n = y.nrows();
        let mut phases = Vec::with_capacity(n * 2 * spec.kernel.n_periodic());
        for row in xs.chunks_exact(dim.max(1)) {
            spec.kernel.phases_into(row, &mut phases);
        }
        let mut gp = Self {
            dim,
            x: xs,
            phases,
            columns: std::sync::OnceLock::new(),
            alpha_y_t: DMatrix::zeros(y.ncols(), 0),
            k_inv_ones: Vec::new(),
            current: Outputs {
                means: Vec::new(),
                alpha_t: DMatrix::zeros(y.ncols(), 0),
            },
            y,
            factor,
            spec,
        };
        gp.refactor_outputs(n);
        Ok(gp)
    }

    /// The spec.
    pub fn spec(&self) -> &GpSpec {
        &self.spec
    }

    /// Number of training points.
    pub fn len(&self) -> usize {
        self.factor.len()
    }

    /// True with no data.
    pub fn is_empty(&self) -> bool {
        self.factor.is_empty()
    }

    /// Number of output columns.
    pub fn n_outputs(&self) -> usize {
        self.y.ncols()
    }

    /// Absolute jitter the factor needed on its diagonal (0 when none).
    pub fn jitter(&self) -> f64 {
        self.factor.jitter()
    }

    /// The shared factor.
    pub fn factor(&self) -> &Factor {
        &self.factor
    }

    /// The scaled training inputs, row-major n × d.
    pub fn inputs_scaled(&self) -> &[f64] {
        &self.x
    }

    /// The outputs, n × t.
    pub fn outputs(&self) -> &DMatrix<f64> {
        &self.y
    }

    /// Prior mean of each column.
    pub fn prior_means(&self) -> &[f64] {
        &self.current.means
    }

    /// The model's own outputs' posterior parts.
    pub fn outputs_ref(&self) -> &Outputs {
        &self.current
    }

    /// αᵀ = ((K + σ²I)⁻¹ (Y − m))ᵀ, t × n.
    pub fn alpha_t(&self) -> &DMatrix<f64> {
        &self.current.alpha_t
    }

    fn column_means(&self, y: &DMatrix<f64>) -> Vec<f64> {
        (0..y.ncols())
            .map(|c| match self.spec.mean {
                PriorMean::Zero => 0.0,
                PriorMean::Constant(m) => m,
                PriorMean::OutputMean if y.nrows() > 0 => y.column(c).mean(),
                PriorMean::OutputMean => 0.0,
            })
            .collect()
    }

    /// αᵀ (t × n) for outputs `y` (n × t) against the current factor, without changing the model:
    /// two triangular matrix–matrix products.
    pub fn alpha_for(&self, y: &DMatrix<f64>) -> Outputs {
        let means = self.column_means(y);
        let mut r = y.clone();
        for (c, m) in means.iter().enumerate() {
            r.column_mut(c).add_scalar_mut(-m);
        }
        let alpha_t = self.factor.solve_transposed(&r);
        Outputs { means, alpha_t }
    }

    /// Recomputes K⁻¹Y and K⁻¹1 against the factor (O(n² t)), then α.
    fn refactor_outputs(&mut self, n: usize) {
        let ones = DMatrix::from_element(n, 1, 1.0);
        self.k_inv_ones = self
            .factor
            .solve_transposed(&ones)
            .iter()
            .copied()
            .collect();
        self.alpha_y_t = self.factor.solve_transposed(&self.y);
        self.combine_alpha();
    }

    /// α = K⁻¹Y − m K⁻¹1 with the current prior means: O(n t).
    fn combine_alpha(&mut self) {
        self.current.means = self.column_means(&self.y);
        let mut a = self.alpha_y_t.clone();
        for (c, m) in self.current.means.iter().enumerate() {
            for (v, k1) in a.row_mut(c).iter_mut().zip(&self.k_inv_ones) {
                *v -= m * k1;
            }
        }
        self.current.alpha_t = a;
    }

    /// Extends K⁻¹Y and K⁻¹1 by the row the factor just gained: with W's new row w (its
    /// diagonal w_nn last) and b = W·v for any v, b_n = w·v and K⁻¹v = WᵀW v gains
    /// (K⁻¹v)_j += w_j b_n for j < n and (K⁻¹v)_n = w_nn b_n — O(n) per column.
    fn extend_outputs(&mut self, w_row: &[f64]) {
        let n = w_row.len() - 1;
        let w_nn = w_row[n];
        let t = self.y.ncols();
        let old = std::mem::replace(&mut self.alpha_y_t, DMatrix::zeros(0, 0));
        let mut a = old.insert_column(n, 0.0);
        for c in 0..t {
            let b_n: f64 = (0..=n).map(|j| w_row[j] * self.y[(j, c)]).sum();
            for j in 0..n {
                a[(c, j)] += w_row[j] * b_n;
            }
            a[(c, n)] = w_nn * b_n;
        }
        self.alpha_y_t = a;
        let b1: f64 = w_row.iter().sum();
        for (v, w) in self.k_inv_ones.iter_mut().zip(w_row) {
            *v += w * b1;
        }
        self.k_inv_ones.push(w_nn * b1);
        self.combine_alpha();
    }

    /// Replaces the outputs (n × t, any t) keeping the inputs and the factor: O(n² t).
    pub fn set_outputs(&mut self, y: DMatrix<f64>) -> Result<(), GpError> {
        self.check_n("outputs (rows)", y.nrows())?;
        check_finite("outputs", y.as_slice())?;
        self.y = y;
        self.alpha_y_t = self.factor.solve_transposed(&self.y);
        self.combine_alpha();
        Ok(())
    }

    /// Adds one observation: raw input `x` (d) and one output per column (t). O(n² + n t); when the
    /// new pivot is not positive (a duplicate beyond the jitter), refactors with more jitter.
    pub fn append(&mut self, x: &[f64], y: &[f64]) -> Result<(), GpError> {
        if x.len() != self.dim {
            return Err(GpError::Shape {
                what: "input",
                expected: self.dim,
                got: x.len(),
            });
        }
        if y.len() != self.y.ncols() {
            return Err(GpError::Shape {
                what: "output row",
                expected: self.y.ncols(),
                got: y.len(),
            });
        }
        check_finite("input", x)?;
        check_finite("output row", y)?;
        let mut xs = Vec::with_capacity(self.dim);
        self.spec.scaling.apply_into(x, &mut xs);
        let k_col = self.cross_column(&xs);
        self.spec.kernel.phases_into(&xs, &mut self.phases);
        let noise_var = self.spec.noise_sd * self.spec.noise_sd;
        let k_self = self.spec.kernel.diag() + noise_var;
        let w_row = self.factor.append(k_col.as_slice(), k_self);
        self.x.extend_from_slice(&xs);
        self.columns = std::sync::OnceLock::new();
        let n = self.y.nrows();
        let y_old = std::mem::replace(&mut self.y, DMatrix::zeros(0, 0));
        let mut y_new = y_old.insert_row(n, 0.0);
        for (c, v) in y.iter().enumerate() {
            y_new[(n, c)] = *v;
        }
        self.y = y_new;
        match w_row {
            Some(w_row) => self.extend_outputs(&w_row),
            None => {
                self.factor = Factor::new(&gram(&self.spec.kernel, &self.x, self.dim, noise_var))?;
                self.refactor_outputs(n + 1);
            }
        }
        Ok(())
    }

    /// k(X, x) for a scaled point, as a column (n).
    fn cross_column(&self, xs: &[f64]) -> nalgebra::DVector<f64> {
        let px = self.phases_of(xs);
        let kp = self.spec.kernel.prepared();
        nalgebra::DVector::from_iterator(
            self.len(),
            self.training().map(|(xi, pi)| kp.eval(xi, pi, xs, &px)),
        )
    }

    /// The training points with their phases.
    fn training(&self) -> impl Iterator<Item = (&[f64], &[f64])> {
        let (d, np) = (self.dim, 2 * self.spec.kernel.n_periodic());
        (0..self.len()).map(move |i| {
            (
                &self.x[i * d..(i + 1) * d],
                &self.phases[i * np..(i + 1) * np],
            )
        })
    }

    /// The training points by dimension ([`Columns`]).
    fn columns(&self) -> &Columns {
        self.columns.get_or_init(|| {
            let np = 2 * self.spec.kernel.n_periodic();
            Columns::new(&self.x, self.dim, &self.phases, np)
        })
    }

    /// The phases of scaled points (row-major), 2 per periodic dimension a point.
    fn phases_of(&self, xs: &[f64]) -> Vec<f64> {
        let mut out = Vec::with_capacity(xs.len());
        for row in xs.chunks_exact(self.dim.max(1)) {
            self.spec.kernel.phases_into(row, &mut out);
        }
        out
    }

    /// Point j's slice of phases computed by [`Gp::phases_of`].
    fn phase(&self, j: usize) -> std::ops::Range<usize> {
        let np = 2 * self.spec.kernel.n_periodic();
        j * np..(j + 1) * np
    }

    fn scale_points(&self, xs_raw: &[f64]) -> Result<Vec<f64>, GpError> {
        let d = self.dim.max(1);
        if !xs_raw.len().is_multiple_of(d) {
            return Err(GpError::Shape {
                what: "candidates (m × d values)",
                expected: (xs_raw.len() / d) * d,
                got: xs_raw.len(),
            });
        }
        check_finite("candidates", xs_raw)?;
        let mut out = Vec::with_capacity(xs_raw.len());
        for row in xs_raw.chunks_exact(d) {
            self.spec.scaling.apply_into(row, &mut out);
        }
        Ok(out)
    }

    /// k(X, X*)  (n × m) for scaled candidates.
    fn cross(&self, xs: &[f64]) -> DMatrix<f64> {
        let m = xs.len() / self.dim.max(1);
        let mut kt = Vec::with_capacity(self.len() * m);
        self.cross_into(xs, &mut kt);
        DMatrix::from_vec(self.len(), m, kt)
    }

    /// k(X, X*) for scaled candidates appended to `kt`, a column of n values a candidate
    /// (column-major; nothing is written twice, so the matrix is not zeroed first).
    fn cross_into(&self, xs: &[f64], kt: &mut Vec<f64>) {
        let d = self.dim.max(1);
        let px = self.phases_of(xs);
        let kp = self.spec.kernel.prepared();
        let cols = self.columns();
        let mut r2 = vec![0.0; cols.len()];
        for (j, xj) in xs.chunks_exact(d).enumerate() {
            kp.r2_many(xj, &px[self.phase(j)], cols, &mut r2, None);
            kp.values_in_place(&mut r2);
            kt.extend_from_slice(&r2);
        }
    }

    /// The log marginal likelihood summed over output columns (Rasmussen & Williams eq. 2.30).
    pub fn log_marginal_likelihood(&self) -> f64 {
        let n = self.len() as f64;
        let t = self.n_outputs() as f64;
        let mut fit = 0.0;
        for c in 0..self.n_outputs() {
            let r = self.y.column(c).add_scalar(-self.current.means[c]);
            fit += r.dot(&self.current.alpha_t.row(c).transpose());
        }
        -0.5 * fit
            - 0.5 * t * self.factor.log_det()
            - 0.5 * t * n * (2.0 * std::f64::consts::PI).ln()
    }
}

/// K(X, X) + noise_var·I for scaled row-major points.
pub fn gram(kernel: &Stationary, x: &[f64], dim: usize, noise_var: f64) -> DMatrix<f64> {
    let d = dim.max(1);
    let n = x.len() / d;
    let mut k = DMatrix::zeros(n, n);
    // Column j below the diagonal, k(x_i, x_j) for i > j, in one call (each value as
    // `kernel.eval(x_i, x_j)` gives it: the exponentials four at a time), then its mirror.
    for (j, (xj, mut col)) in x.chunks_exact(d).zip(k.column_iter_mut()).enumerate() {
        kernel.eval_many(&x[d * (j + 1)..d * n], xj, &mut col.as_mut_slice()[j + 1..]);
        col[j] = kernel.diag() + noise_var;
    }
    k.fill_upper_triangle_with_lower_triangle();
    k
}
