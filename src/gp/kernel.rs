//! Covariance functions: squared-exponential ARD and Matérn-5/2 ARD, each with any input dimension
//! made periodic by warping it onto a circle.
//!
//! k(a, b) = σ² f(r²), r² = Σ_i r_i², with r_i = (a_i − b_i)/ℓ_i, or for a periodic dimension of
//! period p the chord of the circle the dimension is wrapped onto:
//! r_i = (p / (π ℓ_i)) · sin(π (a_i − b_i) / p) (MacKay's warping u = (cos, sin)·p/2π; equal to
//! (a_i − b_i)/ℓ_i for small differences, and positive definite because it is a Euclidean distance
//! between warped points). The azimuth is periodic with p = 2π: 0 and 2π are the same direction.
//!
//! f(r²) = exp(−r²/2) (SE) or (1 + √5 r + 5r²/3)·exp(−√5 r) (Matérn-5/2, Rasmussen & Williams
//! eq. 4.17). Parameters are kept in log space: [log ℓ_1 … log ℓ_d, log σ].

use serde::{Deserialize, Serialize};

use super::{exp, simd};

/// A covariance function with gradients, over inputs of a fixed dimension.
pub trait Kernel: Send + Sync {
    /// Input dimension d.
    fn dim(&self) -> usize;

    /// Number of hyperparameters (log space).
    fn n_params(&self) -> usize;

    /// The hyperparameters in log space.
    fn log_params(&self) -> Vec<f64>;

    /// Sets the hyperparameters from log space (length `n_params`).
    fn set_log_params(&mut self, p: &[f64]);

    /// k(a, b).
    fn eval(&self, a: &[f64], b: &[f64]) -> f64;

    /// k(a, a) for any a (the kernels here are stationary: σ²).
    fn diag(&self) -> f64;

    /// k(a, b) and ∂k/∂a written into `grad` (length d).
    fn eval_grad_a(&self, a: &[f64], b: &[f64], grad: &mut [f64]) -> f64;

    /// k(a, b) and ∂k/∂(log params) written into `grad` (length `n_params`).
    fn eval_grad_params(&self, a: &[f64], b: &[f64], grad: &mut [f64]) -> f64;
}

/// The radial profile f of a stationary kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// Squared exponential: exp(−r²/2).
    SquaredExp,
    /// Matérn ν = 5/2.
    Matern52,
}

impl Profile {
    /// f(r²) and df/d(r²).
    #[inline]
    fn value_and_slope(self, r2: f64) -> (f64, f64) {
        match self {
            Profile::SquaredExp => se_from_exp((-0.5 * r2).exp()),
            Profile::Matern52 => {
                let s = (5.0 * r2).sqrt();
                let e = (-s).exp();
                // d/d(r²) of (1 + s + s²/3) e^{−s} with s = √5 r is −(5/6)(1 + s) e^{−s}.
                ((1.0 + s + s * s / 3.0) * e, -(5.0 / 6.0) * (1.0 + s) * e)
            }
        }
    }
}

/// A stationary ARD kernel: a profile, one length scale per dimension, a signal sd, and optional
/// periods.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stationary {
    /// Radial profile.
    pub profile: Profile,
    /// Length scales ℓ_i, in the input's units (> 0).
    pub length_scales: Vec<f64>,
    /// Signal standard deviation σ (> 0).
    pub signal_sd: f64,
    /// Period p_i of each dimension, or None for an ordinary one.
    pub periods: Vec<Option<f64>>,
}

impl Stationary {
    /// A kernel with no periodic dimension.
    pub fn new(profile: Profile, length_scales: Vec<f64>, signal_sd: f64) -> Self {
        let d = length_scales.len();
        Self {
            profile,
            length_scales,
            signal_sd,
            periods: vec![None; d],
        }
    }

    /// Makes dimension `i` periodic with period `period`.
    pub fn with_period(mut self, i: usize, period: f64) -> Self {
        if let Some(p) = self.periods.get_mut(i) {
            *p = Some(period);
        }
        self
    }

    /// Dimension i's constants for r_i² ([`DimScale`]).
    #[inline]
    fn dim_scale(&self, i: usize) -> DimScale {
        let l = self.length_scales[i];
        match self.periods[i] {
            None => DimScale::Plain { inv: 1.0 / (l * l) },
            Some(p) => {
                let w = std::f64::consts::PI / p;
                DimScale::Periodic {
                    w,
                    scale: 1.0 / (w * l),
                }
            }
        }
    }

    /// r_i for one dimension and its derivative with respect to the difference d_i, both over ℓ_i
    /// already: returns (r_i², ∂r_i²/∂d_i).
    #[inline]
    fn component(&self, i: usize, diff: f64) -> (f64, f64) {
        self.dim_scale(i).r2_and_slope(diff)
    }

    /// Whether k factorises over any split of the dimensions (k(a, b) = σ² Π_i f_i): true for
    /// the squared exponential, whose f(r²) = exp(−r²/2) turns the sum r² = Σ r_i² into a product.
    pub fn separable(&self) -> bool {
        self.profile == Profile::SquaredExp
    }

    /// The factor exp(−½ Σ_{i ∈ dims} r_i²) of a separable kernel over the dimensions `dims`, for
    /// points `a`, `b` given over those dimensions only (scaled units); with the factors of the
    /// other dimensions and σ² it multiplies to k. `None` for a kernel that does not factorise.
    pub fn partial(&self, dims: std::ops::Range<usize>, a: &[f64], b: &[f64]) -> Option<f64> {
        if !self.separable() {
            return None;
        }
        let r2: f64 = dims
            .zip(a.iter().zip(b))
            .map(|(i, (x, y))| self.component(i, x - y).0)
            .sum();
        Some((-0.5 * r2).exp())
    }

    /// [`Stationary::partial`] of each point of `a` (row-major, `b.len()` values a point, as many
    /// points as `out` has values) with `b` over the dimensions `dims`, into `out`, bit for bit,
    /// the exponentials four at a time ([`exp::exp_in_place`]); `false`, with nothing written,
    /// for a kernel that does not factorise.
    pub fn partial_many(
        &self,
        dims: std::ops::Range<usize>,
        a: &[f64],
        b: &[f64],
        out: &mut [f64],
    ) -> bool {
        if !self.separable() {
            return false;
        }
        let scales: Vec<DimScale> = dims.map(|i| self.dim_scale(i)).collect();
        let w = b.len();
        for (i, o) in out.iter_mut().enumerate() {
            let ai = &a[w * i..w * (i + 1)];
            // Σ r_i² from −0, as the iterator sum of `partial` adds them.
            let mut r2 = -0.0;
            for ((x, y), s) in ai.iter().zip(b).zip(&scales) {
                r2 += s.r2(x - y);
            }
            *o = -0.5 * r2;
        }
        exp::exp_in_place(out);
        true
    }

    #[inline]
    fn r2(&self, a: &[f64], b: &[f64]) -> f64 {
        (0..a.len()).map(|i| self.component(i, a[i] - b[i]).0).sum()
    }

    /// k(a_i, b) for each point a_i of `a` (row-major, `b.len()` values a point) into `out` (one
    /// value a point): [`Kernel::eval`] of each pair bit for bit, the squared exponential's
    /// exponentials four at a time ([`exp::exp_in_place`]) instead of one libm call a pair.
    pub fn eval_many(&self, a: &[f64], b: &[f64], out: &mut [f64]) {
        let d = b.len().max(1);
        let points = a.chunks_exact(d).zip(out.iter_mut());
        match self.profile {
            Profile::SquaredExp => {
                // [`Stationary::component`]'s constants once, not a division per pair.
                let dims: Vec<DimScale> = (0..d).map(|i| self.dim_scale(i)).collect();
                for (ai, o) in points {
                    // Σ r_i² from −0, as the iterator sum of `r2` adds them.
                    let mut r2 = -0.0;
                    for ((x, y), dim) in ai.iter().zip(b).zip(&dims) {
                        r2 += dim.r2(x - y);
                    }
                    *o = -0.5 * r2;
                }
                exp::exp_in_place(out);
                let s2 = self.signal_sd * self.signal_sd;
                for o in out.iter_mut() {
                    *o *= s2;
                }
            }
            Profile::Matern52 => {
                for (ai, o) in points {
                    *o = self.eval(ai, b);
                }
            }
        }
    }

    /// Number of periodic dimensions.
    pub fn n_periodic(&self) -> usize {
        self.periods.iter().filter(|p| p.is_some()).count()
    }

    /// The phases of a point: (sin, cos) of π a_i / p_i for each periodic dimension in order,
    /// appended to `out`. With them [`Prepared::eval`] and [`Prepared::eval_grad_a`] need no
    /// trigonometry per pair of points:
    /// sin(π (a − b)/p) and cos(π (a − b)/p) follow from the phases by the difference formulas.
    pub fn phases_into(&self, a: &[f64], out: &mut Vec<f64>) {
        for (x, p) in a.iter().zip(&self.periods) {
            if let Some(p) = p {
                let (s, c) = (std::f64::consts::PI / p * x).sin_cos();
                out.push(s);
                out.push(c);
            }
        }
    }

    /// The kernel's constants laid out for evaluation from phases ([`Prepared`]).
    pub fn prepared(&self) -> Prepared {
        let dims = self
            .length_scales
            .iter()
            .zip(&self.periods)
            .map(|(l, p)| match p {
                None => Dim::Plain {
                    inv_l2: 1.0 / (l * l),
                },
                Some(p) => {
                    let w = std::f64::consts::PI / p;
                    let scale = 1.0 / (w * l);
                    Dim::Periodic {
                        w,
                        coef: scale * scale,
                    }
                }
            })
            .collect();
        Prepared {
            profile: self.profile,
            s2: self.signal_sd * self.signal_sd,
            dims,
        }
    }
}

/// The squared exponential's f and df/d(r²) from e = exp(−r²/2).
#[inline]
fn se_from_exp(e: f64) -> (f64, f64) {
    (e, -0.5 * e)
}

/// One dimension's constants for r_i² ([`Stationary::component`]): 1/ℓ², or w = π/p and
/// 1/(wℓ) for a periodic one.
#[derive(Debug, Clone, Copy)]
enum DimScale {
    /// r_i² = d² / ℓ².
    Plain { inv: f64 },
    /// r_i² = (sin(w d) / (w ℓ))².
    Periodic { w: f64, scale: f64 },
}

impl DimScale {
    /// r_i² for the difference `diff`.
    #[inline]
    fn r2(self, diff: f64) -> f64 {
        match self {
            Self::Plain { inv } => diff * diff * inv,
            Self::Periodic { w, scale } => {
                let s = (w * diff).sin();
                s * s * scale * scale
            }
        }
    }

    /// r_i² and ∂r_i²/∂d for the difference `diff` (the first as [`DimScale::r2`] gives it).
    #[inline]
    fn r2_and_slope(self, diff: f64) -> (f64, f64) {
        match self {
            Self::Plain { inv } => (diff * diff * inv, 2.0 * diff * inv),
            Self::Periodic { w, scale } => {
                let (s, c) = (w * diff).sin_cos();
                // r_i² = (s·scale)²; ∂/∂d = 2 s c w scale².
                (s * s * scale * scale, 2.0 * s * c * w * scale * scale)
            }
        }
    }
}

/// exp(−r²/2) for each r² of `r2`, in place: the squared exponential's f, as
/// [`Profile::value_and_slope`] computes it, bit for bit.
fn exp_of_half_negated(r2: &mut [f64]) {
    for v in r2.iter_mut() {
        *v *= -0.5;
    }
    exp::exp_in_place(r2);
}

/// One dimension of a [`Prepared`] kernel.
#[derive(Debug, Clone, Copy)]
enum Dim {
    /// r² = d² / ℓ².
    Plain { inv_l2: f64 },
    /// r² = coef · sin²(w d), w = π / p, coef = 1 / (w ℓ)².
    Periodic { w: f64, coef: f64 },
}

/// Points laid out by dimension (each dimension's values for all points together, then each
/// periodic dimension's sines and cosines): the layout [`Prepared::r2_many`] reads.
#[derive(Debug, Clone)]
pub struct Columns {
    n: usize,
    x: Vec<f64>,
    phases: Vec<f64>,
}

impl Columns {
    /// Points `x` (row-major, d values a point) and their phases (row-major, `np` a point:
    /// [`Stationary::phases_into`]) laid out by dimension.
    pub fn new(x: &[f64], d: usize, phases: &[f64], np: usize) -> Self {
        let by_dim = |v: &[f64], w: usize| -> Vec<f64> {
            if w == 0 {
                return Vec::new();
            }
            (0..w)
                .flat_map(|c| v.chunks_exact(w).map(move |row| row[c]))
                .collect()
        };
        Self {
            n: x.len() / d.max(1),
            x: by_dim(x, d),
            phases: by_dim(phases, np),
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
}

/// A [`Stationary`] kernel's constants computed once (reciprocal squared length scales, the
/// periodic dimensions' frequencies), for the many evaluations of one cross-covariance: no
/// division or trigonometry per pair of points — a periodic dimension's sin and cos of π(a − b)/p
/// come from the points' phases by the difference formulas.
#[derive(Debug, Clone)]
pub struct Prepared {
    profile: Profile,
    s2: f64,
    dims: Vec<Dim>,
}

impl Prepared {
    /// r² and (into `slopes`, when given) ∂r_i²/∂a_i.
    #[inline]
    fn r2(
        &self,
        a: &[f64],
        pa: &[f64],
        b: &[f64],
        pb: &[f64],
        mut slopes: Option<&mut [f64]>,
    ) -> f64 {
        let mut r2 = 0.0;
        let mut k = 0;
        for (i, dim) in self.dims.iter().enumerate() {
            let (ri2, dri2) = match *dim {
                Dim::Plain { inv_l2 } => {
                    let d = a[i] - b[i];
                    (d * d * inv_l2, 2.0 * d * inv_l2)
                }
                Dim::Periodic { w, coef } => {
                    let (sa, ca, sb, cb) = (pa[k], pa[k + 1], pb[k], pb[k + 1]);
                    k += 2;
                    let (s, c) = (sa * cb - ca * sb, ca * cb + sa * sb);
                    (s * s * coef, 2.0 * s * c * w * coef)
                }
            };
            r2 += ri2;
            if let Some(sl) = slopes.as_deref_mut() {
                sl[i] = dri2;
            }
        }
        r2
    }

    /// r²(a, b_i) against every point of `cols` into `r2` (length n) and, when given, ∂r_c²/∂a_c
    /// into `slopes` (dimension-major, d × n): [`Prepared::eval_grad_a`]'s r² and slopes for each
    /// pair bit for bit (the same operations in the same order, a dimension at a time over all
    /// points, which the compiler can vectorise; r² is symmetric in its rounding, so the
    /// arguments' order does not matter for it).
    pub fn r2_many(
        &self,
        a: &[f64],
        pa: &[f64],
        cols: &Columns,
        r2: &mut [f64],
        slopes: Option<&mut [f64]>,
    ) {
        r2_many_any(self, a, pa, cols, r2, slopes)
    }

    /// k from r² ([`Prepared::r2_many`]): [`Prepared::eval`]'s value bit for bit.
    #[inline]
    pub fn value_of(&self, r2: f64) -> f64 {
        self.s2 * self.profile.value_and_slope(r2).0
    }

    /// k from each r² of `r2`, in place: [`Prepared::value_of`] of each bit for bit, the
    /// squared exponential's exponentials four at a time ([`exp::exp_in_place`]).
    pub fn values_in_place(&self, r2: &mut [f64]) {
        match self.profile {
            Profile::SquaredExp => {
                exp_of_half_negated(r2);
                for v in r2.iter_mut() {
                    *v *= self.s2;
                }
            }
            Profile::Matern52 => {
                for v in r2.iter_mut() {
                    *v = self.value_of(*v);
                }
            }
        }
    }

    /// k and s²·f′(r²) from each r² of `k`: k in place and the factors into `factors` (the
    /// same length), [`Prepared::value_and_factor`] of each bit for bit.
    pub fn values_and_factors_in_place(&self, k: &mut [f64], factors: &mut [f64]) {
        match self.profile {
            Profile::SquaredExp => {
                exp_of_half_negated(k);
                for (v, f) in k.iter_mut().zip(factors.iter_mut()) {
                    let (value, slope) = se_from_exp(*v);
                    (*v, *f) = (self.s2 * value, self.s2 * slope);
                }
            }
            Profile::Matern52 => {
                for (v, f) in k.iter_mut().zip(factors.iter_mut()) {
                    (*v, *f) = self.value_and_factor(*v);
                }
            }
        }
    }

    /// k and the factor s²·f′(r²) by which the slopes of [`Prepared::r2_many`] scale to ∂k/∂a:
    /// [`Prepared::eval_grad_a`]'s value and gradient bit for bit.
    #[inline]
    pub fn value_and_factor(&self, r2: f64) -> (f64, f64) {
        let (f, slope) = self.profile.value_and_slope(r2);
        (self.s2 * f, self.s2 * slope)
    }

    /// k(a, b) from the points and their phases; equal to [`Kernel::eval`] to rounding.
    #[inline]
    pub fn eval(&self, a: &[f64], pa: &[f64], b: &[f64], pb: &[f64]) -> f64 {
        self.s2 * self.profile.value_and_slope(self.r2(a, pa, b, pb, None)).0
    }

    /// k(a, b) and ∂k/∂a (into `grad`, length d) from the points and their phases; equal to
    /// [`Kernel::eval_grad_a`] to rounding.
    #[inline]
    pub fn eval_grad_a(
        &self,
        a: &[f64],
        pa: &[f64],
        b: &[f64],
        pb: &[f64],
        grad: &mut [f64],
    ) -> f64 {
        let r2 = self.r2(a, pa, b, pb, Some(grad));
        let (f, slope) = self.profile.value_and_slope(r2);
        for g in grad.iter_mut() {
            *g *= self.s2 * slope;
        }
        self.s2 * f
    }
}

simd::avx2_or_baseline! {
    /// [`Prepared::r2_many`], in AVX2's vectors where the CPU has them ([`super::simd`]).
    fn r2_many_any(
        kp: &Prepared,
        a: &[f64],
        pa: &[f64],
        cols: &Columns,
        r2: &mut [f64],
        slopes: Option<&mut [f64]>,
    ) = r2_many_body;
}

#[inline(always)]
fn r2_many_body(
    kp: &Prepared,
    a: &[f64],
    pa: &[f64],
    cols: &Columns,
    r2: &mut [f64],
    mut slopes: Option<&mut [f64]>,
) {
    let n = cols.n;
    let r2 = &mut r2[..n];
    r2.fill(0.0);
    let mut k = 0;
    for (i, dim) in kp.dims.iter().enumerate() {
        let sl: &mut [f64] = match slopes.as_deref_mut() {
            Some(s) => &mut s[i * n..(i + 1) * n],
            None => &mut [],
        };
        let with = !sl.is_empty();
        match *dim {
            Dim::Plain { inv_l2 } => {
                let (av, col) = (a[i], &cols.x[i * n..(i + 1) * n]);
                if with {
                    for ((r, b), s) in r2.iter_mut().zip(col).zip(sl.iter_mut()) {
                        let d = av - b;
                        *r += d * d * inv_l2;
                        *s = 2.0 * d * inv_l2;
                    }
                } else {
                    for (r, b) in r2.iter_mut().zip(col) {
                        let d = av - b;
                        *r += d * d * inv_l2;
                    }
                }
            }
            Dim::Periodic { w, coef } => {
                let (sa, ca) = (pa[k], pa[k + 1]);
                let sbs = &cols.phases[k * n..(k + 1) * n];
                let cbs = &cols.phases[(k + 1) * n..(k + 2) * n];
                k += 2;
                for (j, r) in r2.iter_mut().enumerate() {
                    let (sb, cb) = (sbs[j], cbs[j]);
                    let s = sa * cb - ca * sb;
                    *r += s * s * coef;
                    if with {
                        let c = ca * cb + sa * sb;
                        sl[j] = 2.0 * s * c * w * coef;
                    }
                }
            }
        }
    }
}

impl Kernel for Stationary {
    fn dim(&self) -> usize {
        self.length_scales.len()
    }

    fn n_params(&self) -> usize {
        self.length_scales.len() + 1
    }

    fn log_params(&self) -> Vec<f64> {
        self.length_scales
            .iter()
            .map(|l| l.ln())
            .chain(std::iter::once(self.signal_sd.ln()))
            .collect()
    }

    fn set_log_params(&mut self, p: &[f64]) {
        let d = self.length_scales.len();
        for (l, lp) in self.length_scales.iter_mut().zip(&p[..d]) {
            *l = lp.exp();
        }
        self.signal_sd = p[d].exp();
    }

    #[inline]
    fn eval(&self, a: &[f64], b: &[f64]) -> f64 {
        let (f, _) = self.profile.value_and_slope(self.r2(a, b));
        self.signal_sd * self.signal_sd * f
    }

    fn diag(&self) -> f64 {
        self.signal_sd * self.signal_sd
    }

    fn eval_grad_a(&self, a: &[f64], b: &[f64], grad: &mut [f64]) -> f64 {
        let mut r2 = 0.0;
        for i in 0..a.len() {
            let (ri2, dri2) = self.component(i, a[i] - b[i]);
            r2 += ri2;
            grad[i] = dri2;
        }
        let s2 = self.signal_sd * self.signal_sd;
        let (f, slope) = self.profile.value_and_slope(r2);
        for g in grad.iter_mut() {
            *g *= s2 * slope;
        }
        s2 * f
    }

    fn eval_grad_params(&self, a: &[f64], b: &[f64], grad: &mut [f64]) -> f64 {
        let d = a.len();
        let mut r2 = 0.0;
        for i in 0..d {
            let (ri2, _) = self.component(i, a[i] - b[i]);
            r2 += ri2;
            // r_i² ∝ ℓ_i⁻², so ∂r_i²/∂log ℓ_i = −2 r_i².
            grad[i] = -2.0 * ri2;
        }
        let s2 = self.signal_sd * self.signal_sd;
        let (f, slope) = self.profile.value_and_slope(r2);
        for g in grad[..d].iter_mut() {
            *g *= s2 * slope;
        }
        let k = s2 * f;
        grad[d] = 2.0 * k;
        k
    }
}
