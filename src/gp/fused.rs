//! The blocked product nalgebra hands to matrixmultiply, bit for bit, without its packing and
//! shuffles.
//!
//! Where every dimension exceeds five, nalgebra multiplies dynamic matrices by matrixmultiply.
//! On a CPU with FMA and AVX2 its kernel keeps one accumulator per output, starts it at zero and
//! adds every term a_ik b_kj with a fused multiply-add, k in order, over blocks of up to 256 of
//! the inner dimension (one block when it is shorter). Its 8 × 4 tiles are filled from packed
//! copies of a and b and rotate b's lanes through shuffles, which this CPU (Zen 1) splits into
//! many micro-operations. [`product`] makes the same chain per output, from the operands in
//! place: three registers of a's column (12 rows) against each of four entries of b broadcast,
//! twelve accumulators a tile. On a CPU with AVX-512, matrixmultiply's own kernel makes the
//! same chains too (one accumulator per output, fused, k in order).

use nalgebra::DMatrix;

/// Above this in every dimension nalgebra takes matrixmultiply's kernel.
const SMALL_DIM: usize = 5;

/// Longest inner dimension matrixmultiply sums in one block (its default kc).
const ONE_BLOCK: usize = 256;

/// A product of column-strided operands: `a` is m × k, column-major and contiguous (column kk
/// at `a[kk * m..]`); `b` is k × n, column j's entries at `b[j * ldb..j * ldb + k]`.
#[derive(Debug, Clone, Copy)]
pub struct Operands<'a> {
    /// a, column-major.
    pub a: &'a [f64],
    /// Rows of a (and of the product).
    pub m: usize,
    /// Columns of a, rows of b.
    pub k: usize,
    /// b's columns, `ldb` apart.
    pub b: &'a [f64],
    /// Stride between b's columns (at least k).
    pub ldb: usize,
    /// Columns of b (and of the product).
    pub n: usize,
}

impl Operands<'_> {
    /// The operands as nalgebra matrices (a's copy, b's columns' first k entries).
    pub fn matrices(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let a = DMatrix::from_column_slice(self.m, self.k, &self.a[..self.m * self.k]);
        let b = DMatrix::from_fn(self.k, self.n, |i, j| self.b[j * self.ldb + i]);
        (a, b)
    }
}

/// a · b, equal in every bit to nalgebra's product of the same matrices (the views a and b
/// are of, or [`Operands::matrices`]).
///
/// Panics when the operands are shorter than their shapes say, or their sizes overflow.
pub fn product(o: Operands<'_>) -> DMatrix<f64> {
    let Operands { a, m, k, b, ldb, n } = o;
    // Checked: a size that wrapped round would let the tiles read past the slices.
    let a_len = m.checked_mul(k);
    let b_len = match n {
        0 => Some(0),
        _ => (n - 1).checked_mul(ldb).and_then(|x| x.checked_add(k)),
    };
    assert!(
        a_len.is_some_and(|len| a.len() >= len)
            && ldb >= k
            && b_len.is_some_and(|len| b.len() >= len),
        "product: operands shorter than their shapes"
    );
    #[cfg(target_arch = "x86_64")]
    if m > SMALL_DIM
        && n > SMALL_DIM
        && k > SMALL_DIM
        && k <= ONE_BLOCK
        && super::simd::avx2()
        && std::is_x86_feature_detected!("fma")
    {
        // SAFETY: the CPU has AVX2 and FMA (checked just above), all `tiles` needs; the shapes
        // were checked against the slices' lengths.
        let mut c = DMatrix::zeros(m, n);
        unsafe { tiles(o, c.as_mut_slice()) };
        return c;
    }
    let (a, b) = o.matrices();
    a * b
}

/// [`product`]'s chains, tiles of 12 (then 8, then 4) rows × 4 columns of c, the rest one
/// output at a time.
///
/// # Safety
/// The CPU has AVX2 and FMA; `a`, `b` and `c` hold the entries the shapes say.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tiles(o: Operands<'_>, c: &mut [f64]) {
    let Operands { a, m, k, b, ldb, n } = o;
    let n4 = n / 4 * 4;
    // One output's chain: from zero, a fused multiply-add per term, k in order; then + 0 as
    // matrixmultiply's store (α = 1 fused onto a zeroed c) makes it, a −0 turning +0.
    let one = |i: usize, j: usize| {
        let mut s = 0.0_f64;
        for kk in 0..k {
            s = a[kk * m + i].mul_add(b[j * ldb + kk], s);
        }
        s + 0.0
    };
    for j0 in (0..n4).step_by(4) {
        let mut i0 = 0;
        // SAFETY: every tile's rows end at or before m, its columns before n (`tile`'s terms).
        unsafe {
            while i0 + 12 <= m {
                tile::<3>(o, i0, j0, c);
                i0 += 12;
            }
            if i0 + 8 <= m {
                tile::<2>(o, i0, j0, c);
                i0 += 8;
            }
            if i0 + 4 <= m {
                tile::<1>(o, i0, j0, c);
                i0 += 4;
            }
        }
        for j in j0..j0 + 4 {
            for i in i0..m {
                c[j * m + i] = one(i, j);
            }
        }
    }
    for j in n4..n {
        for i in 0..m {
            c[j * m + i] = one(i, j);
        }
    }
}

/// Rows i0..i0 + 4 R and columns j0..j0 + 4 of c: R registers of a's column against each of
/// four of b broadcast, 4 R accumulators.
///
/// # Safety
/// The CPU has AVX2 and FMA; i0 + 4 R ≤ m and j0 + 4 ≤ n, and the operands and `c` (m × n)
/// hold the entries their shapes say.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn tile<const R: usize>(o: Operands<'_>, i0: usize, j0: usize, c: &mut [f64]) {
    use std::arch::x86_64::{
        __m256d, _mm256_add_pd, _mm256_broadcast_sd, _mm256_fmadd_pd, _mm256_loadu_pd,
        _mm256_setzero_pd, _mm256_storeu_pd,
    };
    let Operands {
        a, m, k, b, ldb, ..
    } = o;
    // SAFETY: the loads read a[kk m + i0..kk m + i0 + 4 R] (kk < k, i0 + 4 R ≤ m) and
    // b[(j0 + q) ldb + kk] (j0 + q < n, kk < k); the stores write c[(j0 + q) m + i0..+ 4 R].
    unsafe {
        let bp = b.as_ptr();
        let cols = [0, 1, 2, 3].map(|q| bp.add((j0 + q) * ldb));
        let mut acc = [[_mm256_setzero_pd(); R]; 4];
        let ap = a.as_ptr().add(i0);
        for kk in 0..k {
            let mut av: [__m256d; R] = [_mm256_setzero_pd(); R];
            for (r, v) in av.iter_mut().enumerate() {
                *v = _mm256_loadu_pd(ap.add(kk * m + 4 * r));
            }
            for (q, col) in cols.iter().enumerate() {
                let bv = _mm256_broadcast_sd(&*col.add(kk));
                for r in 0..R {
                    acc[q][r] = _mm256_fmadd_pd(av[r], bv, acc[q][r]);
                }
            }
        }
        let zero = _mm256_setzero_pd();
        for (q, acc) in acc.iter().enumerate() {
            let out = c.as_mut_ptr().add((j0 + q) * m + i0);
            for (r, v) in acc.iter().enumerate() {
                _mm256_storeu_pd(out.add(4 * r), _mm256_add_pd(*v, zero));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Operands, product};

    /// A stride whose (n − 1)·ldb wraps round to a few entries is refused before any read,
    /// not let through to the tiles (5·ldb = 2⁶⁴ + 4 here: 4 after wrapping, within b).
    #[test]
    #[should_panic(expected = "operands shorter than their shapes")]
    fn a_stride_that_overflows_is_refused() {
        let (a, b) = (vec![1.0; 36], vec![1.0; 16]);
        let ldb = usize::MAX / 5 + 1;
        assert_eq!(ldb.wrapping_mul(5), 4);
        product(Operands {
            a: &a,
            m: 6,
            k: 6,
            b: &b,
            ldb,
            n: 6,
        });
    }
}
