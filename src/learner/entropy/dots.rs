//! The dot products of the representers' proposal (`sampling/`): one row's with the sample's
//! normals, and the running sums of four rows' side by side, each in the portable form and with
//! AVX2's intrinsics, the same operations in the same order ([`super::isa::Isa`] picks one).

/// x · `y` (`y` at least as long as x) over eight running sums from +0 (entry k into sum k mod
/// 8, a product then a sum), the sums added in pairs ((0 + 4) + (1 + 5)) + ((2 + 6) + (3 + 7)),
/// then the entries past the whole eights one at a time.
#[inline(always)]
pub(super) fn dot(x: &[f64], y: &[f64]) -> f64 {
    let whole = x.len() / 8 * 8;
    let mut acc = [0.0; 8];
    for (xc, yc) in x[..whole].chunks_exact(8).zip(y[..whole].chunks_exact(8)) {
        for l in 0..8 {
            acc[l] += xc[l] * yc[l];
        }
    }
    let mut sum = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (a, b) in x[whole..].iter().zip(&y[whole..]) {
        sum += a * b;
    }
    sum
}

/// The running sums of [`dot`] for four rows `xs` with `y` side by side, over the eights of
/// [`from`, `to`) (both multiples of 8, `to` at most every length), continued from where `acc`
/// stands (`acc[r]` row r's eight).
#[inline(always)]
pub(super) fn run_sums(
    acc: &mut [[f64; 8]; 4],
    xs: [&[f64]; 4],
    y: &[f64],
    from: usize,
    to: usize,
) {
    for k in (from..to).step_by(8) {
        let yc = &y[k..k + 8];
        for (acc, x) in acc.iter_mut().zip(&xs) {
            let xc = &x[k..k + 8];
            for l in 0..8 {
                acc[l] += xc[l] * yc[l];
            }
        }
    }
}

/// [`dot`] with its eight running sums in two AVX2 registers (lanes 0–3 and 4–7), which add
/// lane by lane into (0 + 4), (1 + 5), (2 + 6), (3 + 7).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) fn dot_avx2(x: &[f64], y: &[f64]) -> f64 {
    use std::arch::x86_64::{
        _mm256_add_pd, _mm256_loadu_pd, _mm256_mul_pd, _mm256_setzero_pd, _mm256_storeu_pd,
    };
    let n = x.len();
    assert!(y.len() >= n, "y is at least as long as x");
    let whole = n / 8 * 8;
    let mut pairs = [0.0; 4];
    // SAFETY: this is inlined only into functions compiled for AVX2 (`Isa for Avx2`), which run
    // only where the CPU has it; the loads read x[k..k + 8] and y[k..k + 8], k + 8 ≤ whole ≤
    // both lengths.
    unsafe {
        let (mut lo, mut hi) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let mut k = 0;
        while k < whole {
            let (xp, yp) = (x.as_ptr().add(k), y.as_ptr().add(k));
            lo = _mm256_add_pd(lo, _mm256_mul_pd(_mm256_loadu_pd(xp), _mm256_loadu_pd(yp)));
            hi = _mm256_add_pd(
                hi,
                _mm256_mul_pd(_mm256_loadu_pd(xp.add(4)), _mm256_loadu_pd(yp.add(4))),
            );
            k += 8;
        }
        _mm256_storeu_pd(pairs.as_mut_ptr(), _mm256_add_pd(lo, hi));
    }
    let mut sum = (pairs[0] + pairs[1]) + (pairs[2] + pairs[3]);
    for (a, b) in x[whole..].iter().zip(&y[whole..]) {
        sum += a * b;
    }
    sum
}

/// [`run_sums`] with each row's eight sums in two AVX2 registers, `y`'s eight loaded once for
/// the four rows.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) fn run_sums_avx2(
    acc: &mut [[f64; 8]; 4],
    xs: [&[f64]; 4],
    y: &[f64],
    from: usize,
    to: usize,
) {
    use std::arch::x86_64::{
        __m256d, _mm256_add_pd, _mm256_loadu_pd, _mm256_mul_pd, _mm256_setzero_pd, _mm256_storeu_pd,
    };
    if from >= to {
        return;
    }
    assert!(
        from.is_multiple_of(8)
            && to.is_multiple_of(8)
            && to <= y.len()
            && xs.iter().all(|x| to <= x.len()),
        "whole eights within every row"
    );
    // SAFETY: this is inlined only into functions compiled for AVX2 (`Isa for Avx2`), which run
    // only where the CPU has it; the loads read y[k..k + 8] and each row's [k..k + 8] for
    // k + 8 ≤ to, within every length (asserted), and acc's loads and stores its own 4 × 8
    // entries.
    unsafe {
        // Loaded in place, not through closures (`array::from_fn`, `map`), which are compiled
        // without AVX2 and call the loads out of line.
        let mut sums: [[__m256d; 2]; 4] = [[_mm256_setzero_pd(); 2]; 4];
        for (s, a) in sums.iter_mut().zip(acc.iter()) {
            s[0] = _mm256_loadu_pd(a.as_ptr());
            s[1] = _mm256_loadu_pd(a.as_ptr().add(4));
        }
        let mut k = from;
        while k < to {
            let yp = y.as_ptr().add(k);
            let (ylo, yhi) = (_mm256_loadu_pd(yp), _mm256_loadu_pd(yp.add(4)));
            for (s, x) in sums.iter_mut().zip(&xs) {
                let xp = x.as_ptr().add(k);
                s[0] = _mm256_add_pd(s[0], _mm256_mul_pd(_mm256_loadu_pd(xp), ylo));
                s[1] = _mm256_add_pd(s[1], _mm256_mul_pd(_mm256_loadu_pd(xp.add(4)), yhi));
            }
            k += 8;
        }
        for (a, s) in acc.iter_mut().zip(&sums) {
            _mm256_storeu_pd(a.as_mut_ptr(), s[0]);
            _mm256_storeu_pd(a.as_mut_ptr().add(4), s[1]);
        }
    }
}
