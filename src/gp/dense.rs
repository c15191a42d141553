//! The O(n³) steps of a factorisation and of the fit's gradient — the Cholesky factor L of K, its
//! inverse W = L⁻¹, and A − t·WᵀW — each giving what nalgebra's own routine gives, bit for bit,
//! in fewer and wider operations: every entry takes the same IEEE operations in the same order,
//! only the loops around them change (several columns a pass sharing their loads, four rows to a
//! vector, the zero part of a triangle skipped where it adds only zeros). The fits and the
//! factor of a refit are the same as nalgebra's to the last bit, so every result is.

use nalgebra::DMatrix;
use wide::f64x4;

use super::simd::{avx2_or_baseline, four};

/// `a` ← `a` − t·WᵀW for W and `a` n × n: what `a.gemm_tr(−t, w, w, 1.0)` computes, bit for bit,
/// in a sixth of its work where W is lower triangular (zero above its diagonal, finite) and `a`
/// symmetric — as the fit's are — and by `gemm_tr` itself otherwise. Each
/// entry is (−t)·(w_i · w_j) + a_ij with the dot of columns i and j in `gemm_tr`'s order — eight
/// partial sums over the whole chunks of eight rows, added pairwise ((0 + 4), (1 + 5), (2 + 6),
/// (3 + 7)) onto a running total from zero, then the rows past the last chunk one at a time —
/// except that it starts at the chunk holding row max(i, j): above that row one column is zero,
/// so every product there is ±0 and leaves the partial sums at +0. The dot is symmetric in its
/// rounding, so each pair is computed once and written to both entries.
pub fn sub_scaled_wtw(a: &mut DMatrix<f64>, w: &DMatrix<f64>, t: f64) {
    let n = w.nrows();
    assert!(
        w.ncols() == n && a.nrows() == n && a.ncols() == n,
        "sub_scaled_wtw: W {}×{}, A {}×{}",
        w.nrows(),
        w.ncols(),
        a.nrows(),
        a.ncols()
    );
    // Zeros are skipped only where W has them and their products are zeros (finite entries),
    // and each pair written twice only where A is symmetric: anything else is nalgebra's.
    if !(w.iter().all(|v| v.is_finite()) && zero_above_diagonal(w) && symmetric(a)) {
        a.gemm_tr(-t, w, w, 1.0);
        return;
    }
    sub_scaled_gram(a, w, t, true);
}

/// Whether `a` equals its transpose bit for bit.
fn symmetric(a: &DMatrix<f64>) -> bool {
    (0..a.nrows()).all(|i| (0..i).all(|j| a[(i, j)].to_bits() == a[(j, i)].to_bits()))
}

/// Whether every entry above the diagonal of square `w` is zero.
fn zero_above_diagonal(w: &DMatrix<f64>) -> bool {
    (1..w.ncols()).all(|j| w.column(j).rows(0, j).iter().all(|v| *v == 0.0))
}

/// `c` ← `c` − VᵀV for `c` m × m and V n × m: `c.gemm_tr(−1.0, v, v, 1.0)` bit for bit (the
/// posterior covariance K** − VᵀV), each pair of columns once, two a pass, where `c` is
/// symmetric, and by `gemm_tr` itself otherwise.
pub fn sub_gram(c: &mut DMatrix<f64>, v: &DMatrix<f64>) {
    let m = v.ncols();
    assert!(
        c.nrows() == m && c.ncols() == m,
        "sub_gram: V {}×{}, C {}×{}",
        v.nrows(),
        m,
        c.nrows(),
        c.ncols()
    );
    // Each pair is written twice only where C is symmetric: anything else is nalgebra's.
    if !symmetric(c) {
        c.gemm_tr(-1.0, v, v, 1.0);
        return;
    }
    sub_scaled_gram(c, v, 1.0, false);
}

/// `a` ← (−t)·(v_i · v_j) + a_ij for every pair of columns of `v`, the dots in `gemm_tr`'s order;
/// `triangular`: V is lower triangular and square, and each dot starts at the chunk of row
/// max(i, j).
fn sub_scaled_gram(a: &mut DMatrix<f64>, v: &DMatrix<f64>, t: f64, triangular: bool) {
    let (rows, m) = v.shape();
    let mut dots = vec![0.0; m];
    for i in 0..m {
        let from = if triangular { i / 8 * 8 } else { 0 };
        column_dots(v.as_slice(), rows, i, from, &mut dots);
        for (j, d) in dots.iter().enumerate().take(i + 1) {
            let x = -t * d + a[(i, j)];
            a[(i, j)] = x;
            a[(j, i)] = x;
        }
    }
}

/// `c` ← `c` − V_aᵀ V_b for `c` m_a × m_b, V_a n × m_a and V_b n × m_b: `c.gemm_tr(−1.0, va,
/// vb, 1.0)` bit for bit (the posterior cross-covariance K(A, B) − V_aᵀ V_b): each entry
/// (−1)·(va_i · vb_j) + c_ij with the dot in `gemm_tr`'s order, a column of V_b against two
/// columns of V_a a pass.
pub fn sub_cross(c: &mut DMatrix<f64>, va: &DMatrix<f64>, vb: &DMatrix<f64>) {
    let (n, ma) = va.shape();
    let mb = vb.ncols();
    assert!(
        vb.nrows() == n && c.nrows() == ma && c.ncols() == mb,
        "sub_cross: V_a {n}×{ma}, V_b {}×{mb}, C {}×{}",
        vb.nrows(),
        c.nrows(),
        c.ncols()
    );
    // `gemm_tr`'s alpha: each entry alpha · dot + 1 · c_ij, and 1 · c_ij is c_ij.
    const ALPHA: f64 = -1.0;
    let mut dots = vec![0.0; ma];
    for (j, mut col) in c.column_iter_mut().enumerate() {
        dots_with(
            &vb.as_slice()[j * n..(j + 1) * n],
            va.as_slice(),
            n,
            &mut dots,
        );
        for (v, d) in col.iter_mut().zip(&dots) {
            // In gemm_tr's order of operands (a NaN's payload depends on it).
            let x = ALPHA * d + *v;
            *v = x;
        }
    }
}

avx2_or_baseline! {
    /// The dots of column i of `w` (column-major, n rows) with columns 0..=i into `out`, each
    /// from row `from` (a multiple of eight) on.
    fn column_dots(w: &[f64], n: usize, i: usize, from: usize, out: &mut [f64]) = column_dots_body;
}

avx2_or_baseline! {
    /// The dots of `x` (n values) with the columns of `w` (column-major, n rows, as many columns
    /// as `out` holds) into `out`.
    fn dots_with(x: &[f64], w: &[f64], n: usize, out: &mut [f64]) = dots_with_body;
}

#[inline(always)]
fn column_dots_body(w: &[f64], n: usize, i: usize, from: usize, out: &mut [f64]) {
    dots_body(&w[i * n..(i + 1) * n], w, n, from, &mut out[..=i]);
}

#[inline(always)]
fn dots_with_body(x: &[f64], w: &[f64], n: usize, out: &mut [f64]) {
    dots_body(x, w, n, 0, out);
}

/// The dots of `x` with columns 0..`out.len()` of `w` (column-major, n rows) into `out`, each
/// from row `from` (a multiple of eight) on, in `gemm_tr`'s order.
#[inline(always)]
fn dots_body(x: &[f64], w: &[f64], n: usize, from: usize, out: &mut [f64]) {
    let whole = n / 8 * 8;
    let m = out.len();
    let mut j = 0;
    // Two columns j a pass: the loads of x are shared.
    while j + 1 < m {
        let (y0, y1) = (&w[j * n..(j + 1) * n], &w[(j + 1) * n..(j + 2) * n]);
        let mut acc = [[f64x4::ZERO; 2]; 2];
        let mut k = from;
        while k < whole {
            let (xl, xh) = (four(&x[k..k + 4]), four(&x[k + 4..k + 8]));
            acc[0][0] += xl * four(&y0[k..k + 4]);
            acc[0][1] += xh * four(&y0[k + 4..k + 8]);
            acc[1][0] += xl * four(&y1[k..k + 4]);
            acc[1][1] += xh * four(&y1[k + 4..k + 8]);
            k += 8;
        }
        out[j] = finish(acc[0], x, y0, whole);
        out[j + 1] = finish(acc[1], x, y1, whole);
        j += 2;
    }
    if j < m {
        let y = &w[j * n..(j + 1) * n];
        let mut acc = [f64x4::ZERO; 2];
        let mut k = from;
        while k < whole {
            acc[0] += four(&x[k..k + 4]) * four(&y[k..k + 4]);
            acc[1] += four(&x[k + 4..k + 8]) * four(&y[k + 4..k + 8]);
            k += 8;
        }
        out[j] = finish(acc, x, y, whole);
    }
}

/// The dot from its partial sums (lanes 0–3 and 4–7 of eight) and the rows from `whole` on.
#[inline(always)]
fn finish(acc: [f64x4; 2], x: &[f64], y: &[f64], whole: usize) -> f64 {
    let (lo, hi) = (acc[0].to_array(), acc[1].to_array());
    let mut res = 0.0;
    for q in 0..4 {
        res += lo[q] + hi[q];
    }
    for k in whole..x.len() {
        res += x[k] * y[k];
    }
    res
}

/// The lower Cholesky factor of `m` (upper triangle zeroed), or `None` where a pivot is zero or
/// not a number whose square root can be taken: `nalgebra::Cholesky::new(m).map(unpack)`, bit
/// for bit. nalgebra's column j is a_·j + Σ_k (−L_jk)·L_·k over k = 0 … j − 1 in order (one
/// axpy per k, each entry ((−L_jk)·L_ik) + y), then √ of the pivot and each entry below divided
/// by it; here each entry's sum runs in a register over k, four rows to a vector.
pub fn cholesky(mut m: DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = m.nrows();
    assert_eq!(m.ncols(), n, "cholesky: a square matrix");
    let mut neg_row = vec![0.0; n];
    for j in 0..n {
        for (k, v) in neg_row.iter_mut().enumerate().take(j) {
            *v = -m[(j, k)];
        }
        cholesky_column(m.as_mut_slice(), n, j, &neg_row[..j]);
        let pivot = m[(j, j)];
        // nalgebra refuses a zero pivot and one whose square root it cannot take (< 0, NaN).
        if pivot.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let d = pivot.sqrt();
        m[(j, j)] = d;
        for v in m.as_mut_slice()[j * n + j + 1..(j + 1) * n].iter_mut() {
            *v /= d;
        }
    }
    for j in 1..n {
        for v in m.as_mut_slice()[j * n..j * n + j].iter_mut() {
            *v = 0.0;
        }
    }
    Some(m)
}

avx2_or_baseline! {
    /// Rows j.. of column j of `a` (column-major n × n) plus Σ_k neg_row[k]·a_·k, k in order.
    fn cholesky_column(a: &mut [f64], n: usize, j: usize, neg_row: &[f64]) = cholesky_column_body;
}

#[inline(always)]
fn cholesky_column_body(a: &mut [f64], n: usize, j: usize, neg_row: &[f64]) {
    let (before, rest) = a.split_at_mut(j * n);
    let col = &mut rest[j..n];
    let len = col.len();
    let mut i = 0;
    while i + 8 <= len {
        let r = j + i;
        let mut y0 = four(&col[i..i + 4]);
        let mut y1 = four(&col[i + 4..i + 8]);
        for (k, f) in neg_row.iter().enumerate() {
            let f = f64x4::splat(*f);
            y0 = f * four(&before[k * n + r..k * n + r + 4]) + y0;
            y1 = f * four(&before[k * n + r + 4..k * n + r + 8]) + y1;
        }
        col[i..i + 4].copy_from_slice(&y0.to_array());
        col[i + 4..i + 8].copy_from_slice(&y1.to_array());
        i += 8;
    }
    while i < len {
        let r = j + i;
        let mut y = col[i];
        for (k, f) in neg_row.iter().enumerate() {
            y += f * before[k * n + r];
        }
        col[i] = y;
        i += 1;
    }
}

/// W = L⁻¹ for lower-triangular `l` with no zero on its diagonal (`None` otherwise):
/// `l.solve_lower_triangular(&I)`, bit for bit. nalgebra solves for each column of the identity by
/// forward substitution — per row i the coefficient c = b_i / L_ii, then b_k ← (−c·L_ki) + b_k
/// below it. Here eight columns go together, sharing each read of L's column; a column's rows
/// above its own diagonal hold zeros, whose coefficients are zero and add only zeros, as they did.
pub fn lower_inverse(l: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = l.nrows();
    assert_eq!(l.ncols(), n, "lower_inverse: a square matrix");
    // The rows above a column's diagonal are skipped only where they can add nothing but +0:
    // a positive diagonal and finite entries (a Cholesky factor's). Anything else takes
    // nalgebra's own path.
    if !((0..n).all(|i| l[(i, i)] > 0.0) && l.iter().all(|v| v.is_finite())) {
        return l.solve_lower_triangular(&DMatrix::identity(n, n));
    }
    let mut w = DMatrix::<f64>::identity(n, n);
    let mut j0 = 0;
    while j0 < n {
        let q = (n - j0).min(INVERSE_COLUMNS);
        let block = &mut w.as_mut_slice()[j0 * n..(j0 + q) * n];
        inverse_columns(l.as_slice(), n, j0, block);
        j0 += q;
    }
    Some(w)
}

/// Columns of W a pass in [`lower_inverse`].
const INVERSE_COLUMNS: usize = 8;

avx2_or_baseline! {
    /// Forward substitution for the identity's columns j0.. held in `block` (column-major, n a
    /// column, up to [`INVERSE_COLUMNS`] of them).
    fn inverse_columns(l: &[f64], n: usize, j0: usize, block: &mut [f64]) = inverse_columns_body;
}

#[inline(always)]
fn inverse_columns_body(l: &[f64], n: usize, j0: usize, block: &mut [f64]) {
    let q = block.len() / n.max(1);
    for i in j0..n {
        let li = &l[i * n..(i + 1) * n];
        let mut neg = [0.0; INVERSE_COLUMNS];
        for (c, v) in neg.iter_mut().enumerate().take(q) {
            let coeff = block[c * n + i] / li[i];
            block[c * n + i] = coeff;
            *v = -coeff;
        }
        let from = i + 1;
        let whole = from + (n - from) / 4 * 4;
        let mut k = from;
        while k < whole {
            let x = four(&li[k..k + 4]);
            for (c, v) in neg.iter().enumerate().take(q) {
                let y = &mut block[c * n + k..c * n + k + 4];
                let r = f64x4::splat(*v) * x + four(y);
                y.copy_from_slice(&r.to_array());
            }
            k += 4;
        }
        for k in whole..n {
            for (c, v) in neg.iter().enumerate().take(q) {
                block[c * n + k] += v * li[k];
            }
        }
    }
}
