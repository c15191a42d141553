//! The Cholesky factor L of K + σ²_n I and its inverse W = L⁻¹, kept together and grown in place.
//!
//! Keeping W makes every product the GP needs a matrix–matrix one (BLAS-3 through nalgebra's
//! matrixmultiply path): K⁻¹B = Wᵀ(W B) for many right-hand sides, and W K*ᵀ for the predictive
//! variance of many candidates. Appending one point updates both in O(n²) (the bordered Cholesky
//! step): with l = W k and d = √(k** − lᵀl), L gains the row [lᵀ, d] and W the row [−(Wᵀl)ᵀ/d, 1/d].
//! W is lower triangular, so products with it are computed block by block over its non-zero part.

use nalgebra::{DMatrix, DVector};
use wide::f64x4;

use super::simd::four;
use super::{GpError, dense, simd};

/// Rows per block in the triangular products.
const BLOCK: usize = 64;
/// Up to this many right-hand sides (W·B) or left-hand rows (C·W) the triangular products run
/// vector by vector with no packing of W's blocks: for so few vectors the packing costs more than
/// the product (measured at n = 400: W·b 21 µs, c·W 29 µs; blocked, 2 to 5 rows of C took
/// 200–260 µs, 6 to 8 about 55 µs).
pub const FEW: usize = 5;

/// A dot product from its four partial sums and the tail past the whole chunks:
/// (s₀ + s₁) + (s₂ + s₃) + Σ tail.
fn finish(acc: f64x4, a: &[f64], b: &[f64]) -> f64 {
    let tail: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let s = acc.to_array();
    (s[0] + s[1]) + (s[2] + s[3]) + tail
}

/// Columns of W the few-vector product W·B takes in one pass.
const TRI: usize = 4;

/// For each of `Q` columns of W, `wc[q]` = W[j0 + 4q.., j0 + 4q], the dot product of each row's
/// tail `row[j0 + 4q..]` with it, into `out[q]`: per row and column four partial sums over the
/// whole chunks of four (one SIMD vector; one sum is a chain of dependent additions), then the
/// rest — each dot's in the same order whatever the number of rows and columns, so their chains
/// run side by side (columns four apart: their chunks fall on the same elements of the rows).
/// Kept out of line, as the two kernels it replaces were (inlined into [`Factor::mul_w`]'s loop,
/// C·W with two rows at n = 100 took 5.7 µs against 4.2, medians of six alternated runs).
#[inline(never)]
fn dot_rows<const Q: usize>(
    rows: &[&[f64]],
    j0: usize,
    wc: &[&[f64]; Q],
    out: &mut [[f64; FEW]; Q],
) {
    match rows.len() {
        0 => {}
        1 => dots::<Q, 1>(rows, j0, wc, out),
        2 => dots::<Q, 2>(rows, j0, wc, out),
        3 => dots::<Q, 3>(rows, j0, wc, out),
        4 => dots::<Q, 4>(rows, j0, wc, out),
        _ => dots::<Q, FEW>(rows, j0, wc, out),
    }
}

fn dots<const Q: usize, const R: usize>(
    rows: &[&[f64]],
    j0: usize,
    wc: &[&[f64]; Q],
    out: &mut [[f64; FEW]; Q],
) {
    let mut acc = [[f64x4::ZERO; R]; Q];
    // Whole chunks of four every column has (the last column is the shortest).
    let common = wc[Q - 1].len() / 4;
    let a: [[&[f64]; R]; Q] =
        std::array::from_fn(|q| std::array::from_fn(|r| &rows[r][j0 + 4 * q..]));
    for i in 0..common {
        for q in 0..Q {
            let y = four(&wc[q][4 * i..4 * i + 4]);
            for r in 0..R {
                acc[q][r] += four(&a[q][r][4 * i..4 * i + 4]) * y;
            }
        }
    }
    for q in 0..Q {
        let b = wc[q];
        let whole = b.len() / 4 * 4;
        for i in common..whole / 4 {
            let y = four(&b[4 * i..4 * i + 4]);
            for r in 0..R {
                acc[q][r] += four(&a[q][r][4 * i..4 * i + 4]) * y;
            }
        }
        for r in 0..R {
            out[q][r] = finish(acc[q][r], &a[q][r][whole..], &b[whole..]);
        }
    }
}

simd::avx2_or_baseline! {
    /// W·B for at most [`FEW`] columns of B ([`Factor::w_mul`]) into `o` (n × m, zeros), in the
    /// vectors of AVX2 where the CPU has them ([`simd`]: the same values bit for bit).
    fn few_w_mul(w: &DMatrix<f64>, n: usize, b: &DMatrix<f64>, o: &mut [f64]) = few_w_mul_body;
}

/// Column by column of W (contiguous below the diagonal): out[.., c] += W[j.., j] · b[j, c],
/// each output adding its terms in the order of j, as one right-hand side at a time did. Four
/// columns of W a pass: below their triangle each output takes its four terms in one read and
/// write.
#[inline(always)]
fn few_w_mul_body(w: &DMatrix<f64>, n: usize, b: &DMatrix<f64>, o: &mut [f64]) {
    let (cap, m) = (w.nrows(), b.ncols());
    let w = w.as_slice();
    let col = |j: usize| &w[j * cap..j * cap + n];
    let mut j0 = 0;
    while j0 + TRI <= n {
        let wc: [&[f64]; TRI] = std::array::from_fn(|q| col(j0 + q));
        for c in 0..m {
            let bj: [f64; TRI] = std::array::from_fn(|q| b[(j0 + q, c)]);
            let oc = &mut o[c * n..(c + 1) * n];
            // The triangle: row j0 + i takes the columns up to its own.
            for i in 0..TRI {
                for q in 0..=i {
                    oc[j0 + i] += bj[q] * wc[q][j0 + i];
                }
            }
            let from = j0 + TRI;
            let (y, w0, w1, w2, w3) = (
                &mut oc[from..],
                &wc[0][from..],
                &wc[1][from..],
                &wc[2][from..],
                &wc[3][from..],
            );
            for i in 0..y.len() {
                y[i] = (((y[i] + bj[0] * w0[i]) + bj[1] * w1[i]) + bj[2] * w2[i]) + bj[3] * w3[i];
            }
        }
        j0 += TRI;
    }
    for j in j0..n {
        let wj = &col(j)[j..];
        for c in 0..m {
            let bj = b[(j, c)];
            for (y, x) in o[c * n + j..(c + 1) * n].iter_mut().zip(wj) {
                *y += bj * x;
            }
        }
    }
}

/// Jitter ladder, relative to the mean diagonal: 0, then 1e-10 … 1e-4.
const JITTER_STEPS: [f64; 8] = [0.0, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4];

/// L and W = L⁻¹ for the first `n` rows of two square buffers with spare capacity.
#[derive(Debug, Clone)]
pub struct Factor {
    l: DMatrix<f64>,
    w: DMatrix<f64>,
    n: usize,
    jitter: f64,
}

impl Factor {
    /// Factors `k` (n × n, symmetric), adding escalating jitter to the diagonal until it succeeds.
    pub fn new(k: &DMatrix<f64>) -> Result<Self, GpError> {
        let n = k.nrows();
        let mean_diag = if n == 0 {
            1.0
        } else {
            k.diagonal().mean().abs().max(1e-300)
        };
        let mut last = 0.0;
        for step in JITTER_STEPS {
            let jitter = step * mean_diag;
            last = jitter;
            let mut m = k.clone();
            for i in 0..n {
                m[(i, i)] += jitter;
            }
            if let Some(l) = dense::cholesky(m) {
                let Some(w) = dense::lower_inverse(&l) else {
                    continue;
                };
                if w.iter().all(|v| v.is_finite()) {
                    let cap = n + n / 2 + 16;
                    let mut lb = DMatrix::zeros(cap, cap);
                    let mut wb = DMatrix::zeros(cap, cap);
                    lb.view_mut((0, 0), (n, n)).copy_from(&l);
                    wb.view_mut((0, 0), (n, n)).copy_from(&w);
                    return Ok(Self {
                        l: lb,
                        w: wb,
                        n,
                        jitter,
                    });
                }
            }
        }
        Err(GpError::NotPositiveDefinite { n, jitter: last })
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Jitter added to the diagonal (absolute).
    pub fn jitter(&self) -> f64 {
        self.jitter
    }

    /// L (n × n, lower).
    pub fn l(&self) -> DMatrix<f64> {
        self.l.view((0, 0), (self.n, self.n)).into_owned()
    }

    /// W = L⁻¹ (n × n, lower).
    pub fn w(&self) -> DMatrix<f64> {
        self.w.view((0, 0), (self.n, self.n)).into_owned()
    }

    /// log det(K + jitter) = 2 Σ log L_ii.
    pub fn log_det(&self) -> f64 {
        2.0 * (0..self.n).map(|i| self.l[(i, i)].ln()).sum::<f64>()
    }

    /// Appends one point: `k_col` = k(X, x) (n), `k_self` = k(x, x) + noise (the jitter in use is
    /// added here). Returns W's new row (n + 1 values, the diagonal last), or None, changing
    /// nothing, when the new pivot is not positive (the point duplicates earlier ones beyond what
    /// the jitter absorbs): the caller refactors.
    pub fn append(&mut self, k_col: &[f64], k_self: f64) -> Option<Vec<f64>> {
        let n = self.n;
        let k = DVector::from_column_slice(k_col);
        let l_vec = self.w.view((0, 0), (n, n)) * &k;
        let d2 = k_self + self.jitter - l_vec.norm_squared();
        if !d2.is_finite() || d2 <= 1e-12 * k_self.abs().max(1e-300) {
            return None;
        }
        let d = d2.sqrt();
        let w_row = self.w.view((0, 0), (n, n)).tr_mul(&l_vec) / (-d);
        if n + 1 > self.l.nrows() {
            let cap = n + 1 + n / 2 + 16;
            for m in [&mut self.l, &mut self.w] {
                let mut bigger = DMatrix::zeros(cap, cap);
                bigger
                    .view_mut((0, 0), (n, n))
                    .copy_from(&m.view((0, 0), (n, n)));
                *m = bigger;
            }
        }
        for j in 0..n {
            self.l[(n, j)] = l_vec[j];
            self.w[(n, j)] = w_row[j];
        }
        self.l[(n, n)] = d;
        self.w[(n, n)] = 1.0 / d;
        self.n += 1;
        let mut row: Vec<f64> = w_row.iter().copied().collect();
        row.push(1.0 / d);
        Some(row)
    }

    /// W·B for B (n × m), using W's triangle.
    pub fn w_mul(&self, b: &DMatrix<f64>) -> DMatrix<f64> {
        let (n, m) = (self.n, b.ncols());
        let mut out = DMatrix::zeros(n, m);
        if m <= FEW {
            few_w_mul(&self.w, n, b, out.as_mut_slice());
            return out;
        }
        let mut r0 = 0;
        while r0 < n {
            let r1 = (r0 + BLOCK).min(n);
            // Rows r0..r1 of W are zero beyond column r1.
            out.rows_mut(r0, r1 - r0).gemm(
                1.0,
                &self.w.view((r0, 0), (r1 - r0, r1)),
                &b.rows(0, r1),
                0.0,
            );
            r0 = r1;
        }
        out
    }

    /// Bᵀ-side product C·W for C (m × n), using W's triangle.
    pub fn mul_w(&self, c: &DMatrix<f64>) -> DMatrix<f64> {
        let (n, m) = (self.n, c.nrows());
        let mut out = DMatrix::zeros(m, n);
        if m <= FEW {
            // (C W)[r, j] = C[r, j..] · W[j.., j]: dots of contiguous slices (C transposed
            // first), every row's against one column of W read once; the dots of columns j and
            // j + 4 side by side ([`dot_rows`]).
            let ct = c.transpose();
            let cap = self.w.nrows();
            let w = self.w.as_slice();
            let rows: Vec<&[f64]> = ct.as_slice().chunks_exact(n.max(1)).take(m).collect();
            let col = |j: usize| &w[j * cap + j..j * cap + n];
            let mut put = |j: usize, d: &[f64; FEW]| {
                for (r, v) in d.iter().take(m).enumerate() {
                    out[(r, j)] = *v;
                }
            };
            let mut j0 = 0;
            while j0 + 8 <= n {
                for j in j0..j0 + 4 {
                    let mut dots = [[0.0; FEW]; 2];
                    dot_rows(&rows, j, &[col(j), col(j + 4)], &mut dots);
                    put(j, &dots[0]);
                    put(j + 4, &dots[1]);
                }
                j0 += 8;
            }
            for j in j0..n {
                let mut dots = [[0.0; FEW]; 1];
                dot_rows(&rows, j, &[col(j)], &mut dots);
                put(j, &dots[0]);
            }
            return out;
        }
        let mut c0 = 0;
        while c0 < n {
            let c1 = (c0 + BLOCK).min(n);
            // Columns c0..c1 of W are zero above row c0.
            out.columns_mut(c0, c1 - c0).gemm(
                1.0,
                &c.columns(c0, n - c0),
                &self.w.view((c0, c0), (n - c0, c1 - c0)),
                0.0,
            );
            c0 = c1;
        }
        out
    }

    /// K⁻¹ B = Wᵀ (W B), returned transposed: (K⁻¹B)ᵀ (m × n), for B (n × m).
    pub fn solve_transposed(&self, b: &DMatrix<f64>) -> DMatrix<f64> {
        let wb = self.w_mul(b);
        self.mul_w(&wb.transpose())
    }
}
