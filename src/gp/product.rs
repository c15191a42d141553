//! Matrix products with few rows, bit for bit nalgebra's and faster.
//!
//! nalgebra multiplies dynamic matrices through a blocked kernel only when the rows, the columns
//! and the inner dimension all exceed five; otherwise it works column by column, adding one term
//! at a time into each output (a chain of dependent additions, one multiply-add in flight per
//! output row). The posterior means of a GP with one or two outputs (αᵀ K*, t × n times n × m)
//! take that path. [`product`] computes each output with the same operations in the same order —
//! the first term, then every next one added to the running sum — but several columns at once,
//! so the chains of different columns overlap.

use nalgebra::DMatrix;

use super::simd;

/// Output columns computed together.
const LANES: usize = 8;

/// Above this in every dimension nalgebra takes its blocked kernel ([`product`] then defers to it).
const SMALL_DIM: usize = 5;

/// a · b, equal in every bit to nalgebra's `a * b`.
///
/// Panics when the inner dimensions differ, as `a * b` does.
pub fn product(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    let (t, n) = a.shape();
    let m = b.ncols();
    assert_eq!(n, b.nrows(), "product: inner dimensions differ");
    if t > SMALL_DIM && m > SMALL_DIM && n > SMALL_DIM {
        return a * b;
    }
    let mut out = DMatrix::zeros(t, m);
    if n == 0 || t == 0 {
        return out;
    }
    let (a, bs) = (a.as_slice(), b.as_slice());
    let o = out.as_mut_slice();
    few_rows(a, bs, t, n, o);
    out
}

simd::avx2_or_baseline! {
    /// The products of [`product`] with few rows (t ≤ 5 or few columns), in AVX2's vectors
    /// where the CPU has them ([`simd`]).
    fn few_rows(a: &[f64], bs: &[f64], t: usize, n: usize, o: &mut [f64]) = by_rows;
}

/// [`few_rows`] by the number of rows.
#[inline(always)]
fn by_rows(a: &[f64], bs: &[f64], t: usize, n: usize, o: &mut [f64]) {
    match t {
        1 => columns::<1>(a, bs, n, o),
        2 => columns::<2>(a, bs, n, o),
        _ => interleaved(a, bs, t, n, o),
    }
}

/// One or two output rows (t = `T`): [`LANES`] columns of b read in place side by side, the
/// running sums in registers — no copy of b.
#[inline(always)]
fn columns<const T: usize>(a: &[f64], bs: &[f64], n: usize, out: &mut [f64]) {
    let m = bs.len() / n;
    let mut j0 = 0;
    while j0 + LANES <= m {
        let cols: [&[f64]; LANES] = std::array::from_fn(|q| &bs[(j0 + q) * n..(j0 + q + 1) * n]);
        let mut acc = [[0.0; LANES]; T];
        for (r, sums) in acc.iter_mut().enumerate() {
            for (s, col) in sums.iter_mut().zip(&cols) {
                *s = a[r] * col[0];
            }
        }
        for i in 1..n {
            let bv: [f64; LANES] = std::array::from_fn(|q| cols[q][i]);
            let ai = &a[i * T..(i + 1) * T];
            for (sums, ar) in acc.iter_mut().zip(ai) {
                for (s, bv) in sums.iter_mut().zip(&bv) {
                    *s += ar * bv;
                }
            }
        }
        for (q, outs) in out[j0 * T..(j0 + LANES) * T]
            .chunks_exact_mut(T)
            .enumerate()
        {
            for (o, sums) in outs.iter_mut().zip(&acc) {
                *o = sums[q];
            }
        }
        j0 += LANES;
    }
    // The last columns, one at a time.
    for j in j0..m {
        let col = &bs[j * n..(j + 1) * n];
        let mut acc = [0.0; T];
        for (s, ar) in acc.iter_mut().zip(a) {
            *s = ar * col[0];
        }
        for (i, bv) in col.iter().enumerate().skip(1) {
            for (s, ar) in acc.iter_mut().zip(&a[i * T..(i + 1) * T]) {
                *s += ar * bv;
            }
        }
        out[j * T..(j + 1) * T].copy_from_slice(&acc);
    }
}

/// Any number of output rows: per block of [`LANES`] columns, b's rows interleaved (row i of the
/// block at i·LANES) and the running sums of each output row, LANES at a time.
#[inline(always)]
fn interleaved(a: &[f64], bs: &[f64], t: usize, n: usize, out: &mut [f64]) {
    let m = bs.len() / n;
    let mut block = vec![0.0; n * LANES];
    let mut acc = vec![0.0; t * LANES];
    let mut j0 = 0;
    while j0 < m {
        let w = LANES.min(m - j0);
        for q in 0..w {
            let col = &bs[(j0 + q) * n..(j0 + q + 1) * n];
            for (i, v) in col.iter().enumerate() {
                block[i * LANES + q] = *v;
            }
        }
        for (r, sums) in acc.chunks_exact_mut(LANES).enumerate() {
            let ar = a[r];
            for (s, bv) in sums.iter_mut().zip(&block[..LANES]) {
                *s = ar * bv;
            }
        }
        for (i, row) in block.chunks_exact(LANES).enumerate().skip(1) {
            let ai = &a[i * t..(i + 1) * t];
            for (sums, ar) in acc.chunks_exact_mut(LANES).zip(ai) {
                for (s, bv) in sums.iter_mut().zip(row) {
                    *s += ar * bv;
                }
            }
        }
        for (r, sums) in acc.chunks_exact(LANES).enumerate() {
            for (q, s) in sums.iter().take(w).enumerate() {
                out[(j0 + q) * t + r] = *s;
            }
        }
        j0 += w;
    }
}
