//! The entropy search's kernels whose fastest form differs by instruction set, each written for
//! the baseline (SSE2) and with AVX2's intrinsics ([`Isa`]): the rival test of a sample's lines
//! and the winners among the rivals at a block of fantasies (`scan.rs`), and the representers'
//! proposal's bounds, the points whose bound reaches a sample's floor and the dots of their rests
//! ([`super::sampling`], the dots' kernels in `dots.rs`).
//! A pass generic over [`Isa`] is compiled once per instruction set; both forms give the same
//! answer, which the tests hold them to.

use super::dots::{dot, run_sums};
#[cfg(target_arch = "x86_64")]
use super::dots::{dot_avx2, run_sums_avx2};

/// The margin the scan's tests (the runner-up's and [`Isa::rivals`]) need for the lines
/// f_k + g_k x with |f_k| ≤ `f_abs` and |g_k| ≤ `g_abs` over shifts |x| ≤ `reach`: a value
/// f + g x as computed (a product, then a sum) is within two roundings of `f_abs` + `g_abs`
/// `reach` of its exact value, and the test's threshold within one more, so a line below by this
/// at both ends (by 10⁻¹² of that size, some thousand roundings) stays below at every shift in
/// between as computed, and ties none.
pub(super) fn margin(f_abs: f64, g_abs: f64, reach: f64) -> f64 {
    1e-12 * (f_abs + g_abs * reach)
}

/// Shifts [`Isa::winners`] takes at once: three registers of four, whose comparisons at a line
/// are independent (the authors' 10 fantasies in one pass).
pub(super) const BLOCK: usize = 12;

/// Shifts a register holds.
const LANES: usize = 4;

/// Registers of [`LANES`] shifts in a block.
const REGISTERS: usize = BLOCK / LANES;

/// The instructions a pass runs in.
pub(super) trait Isa {
    /// The lines f_k + g_k x that may be on top somewhere in x ∈ [`lo`, `hi`] as computed, into
    /// `out` (at least one more than the lines): line `w0`, on top at x = 0, first, then in row
    /// order every line whose value at `lo` or at `hi` is above line `w0`'s there less `margin`.
    /// The others are below it by `margin` at both ends, so (the lines being linear) at every x
    /// in between, and with a `margin` far above the rounding of the values and of the test they
    /// stay below it as computed ([`margin`]). Returns how many were written.
    fn rivals(
        f: &[f64],
        g: &[f64],
        w0: usize,
        lo: f64,
        hi: f64,
        margin: f64,
        out: &mut [u16],
    ) -> usize;

    /// Per shift x of a block, the line on top of the lines f_k + g_k x, k in `lines` (not
    /// empty): the largest of `f[k] + g[k] * x` as computed (a product, then a sum: the sample's
    /// value after the pathwise update), ties to the line earlier in `lines`.
    fn winners(f: &[f64], g: &[f64], lines: &[u16], x: &[f64; BLOCK]) -> [u64; BLOCK];

    /// The indices of the values at least `floor`, in order, into `out` (cleared first).
    fn at_least(values: &[f64], floor: f64, out: &mut Vec<usize>);

    /// [`dot`], the same operations in the same order.
    fn dot(x: &[f64], y: &[f64]) -> f64;

    /// [`run_sums`], the same operations in the same order.
    fn run_sums(acc: &mut [[f64; 8]; 4], xs: [&[f64]; 4], y: &[f64], from: usize, to: usize);

    /// Per point a = `lead` + `offsets` and s = `rho` · `zeta`: a + s into `bound`, and the
    /// largest a − s and the largest |a| + s (from −∞ and 0; a NaN is passed over, as `f64::max`
    /// does; the largest of exact values is exact, in any order).
    fn bounds(
        lead: &[f64],
        offsets: &[f64],
        rho: &[f64],
        zeta: f64,
        bound: &mut [f64],
    ) -> (f64, f64);
}

/// [`Isa::bounds`] one point at a time, from `lower` and `scale`.
#[inline(always)]
fn bounds_body(
    points: impl Iterator<Item = (f64, f64)>,
    bound: &mut [f64],
    (mut lower, mut scale): (f64, f64),
) -> (f64, f64) {
    for ((a, spread), b) in points.zip(bound.iter_mut()) {
        *b = a + spread;
        lower = lower.max(a - spread);
        scale = scale.max(a.abs() + spread);
    }
    (lower, scale)
}

/// The baseline (SSE2): the rivals counted first in a vectorised pass, listed only where there
/// are any.
pub(super) struct Baseline;

impl Isa for Baseline {
    #[inline(always)]
    fn rivals(
        f: &[f64],
        g: &[f64],
        w0: usize,
        lo: f64,
        hi: f64,
        margin: f64,
        out: &mut [u16],
    ) -> usize {
        rivals_body(f, g, w0, lo, hi, margin, out)
    }

    #[inline(always)]
    fn winners(f: &[f64], g: &[f64], lines: &[u16], x: &[f64; BLOCK]) -> [u64; BLOCK] {
        winners_body(f, g, lines, x)
    }

    #[inline(always)]
    fn bounds(
        lead: &[f64],
        offsets: &[f64],
        rho: &[f64],
        zeta: f64,
        bound: &mut [f64],
    ) -> (f64, f64) {
        let points = lead.iter().zip(offsets).zip(rho);
        bounds_body(
            points.map(|((p, o), r)| (p + o, r * zeta)),
            bound,
            (f64::NEG_INFINITY, 0.0),
        )
    }

    #[inline(always)]
    fn dot(x: &[f64], y: &[f64]) -> f64 {
        dot(x, y)
    }

    #[inline(always)]
    fn run_sums(acc: &mut [[f64; 8]; 4], xs: [&[f64]; 4], y: &[f64], from: usize, to: usize) {
        run_sums(acc, xs, y, from, to);
    }

    #[inline(always)]
    fn at_least(values: &[f64], floor: f64, out: &mut Vec<usize>) {
        out.clear();
        for (i, v) in values.iter().enumerate() {
            if *v >= floor {
                out.push(i);
            }
        }
    }
}

/// AVX2: four lines' tests to four bits (a compare and a mask move), the rivals read back from
/// the set bits of a word of 64 lines. Only ever used inside a function compiled for AVX2 and
/// called where the CPU has it.
#[cfg(target_arch = "x86_64")]
pub(super) struct Avx2;

#[cfg(target_arch = "x86_64")]
impl Isa for Avx2 {
    #[inline(always)]
    fn rivals(
        f: &[f64],
        g: &[f64],
        w0: usize,
        lo: f64,
        hi: f64,
        margin: f64,
        out: &mut [u16],
    ) -> usize {
        rivals_avx2(f, g, w0, lo, hi, margin, out)
    }

    #[inline(always)]
    fn winners(f: &[f64], g: &[f64], lines: &[u16], x: &[f64; BLOCK]) -> [u64; BLOCK] {
        winners_avx2(f, g, lines, x)
    }

    #[inline(always)]
    fn at_least(values: &[f64], floor: f64, out: &mut Vec<usize>) {
        at_least_avx2(values, floor, out);
    }

    #[inline(always)]
    fn dot(x: &[f64], y: &[f64]) -> f64 {
        dot_avx2(x, y)
    }

    #[inline(always)]
    fn run_sums(acc: &mut [[f64; 8]; 4], xs: [&[f64]; 4], y: &[f64], from: usize, to: usize) {
        run_sums_avx2(acc, xs, y, from, to);
    }

    #[inline(always)]
    fn bounds(
        lead: &[f64],
        offsets: &[f64],
        rho: &[f64],
        zeta: f64,
        bound: &mut [f64],
    ) -> (f64, f64) {
        bounds_avx2(lead, offsets, rho, zeta, bound)
    }
}

/// [`Isa::bounds`] four points at a time, the largest kept per lane by AVX2's max (which keeps
/// its second operand where the first is a NaN: the running largest), the lanes' largest then
/// taken, and the points past the last four one at a time.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn bounds_avx2(
    lead: &[f64],
    offsets: &[f64],
    rho: &[f64],
    zeta: f64,
    bound: &mut [f64],
) -> (f64, f64) {
    use std::arch::x86_64::{
        _mm256_add_pd, _mm256_andnot_pd, _mm256_loadu_pd, _mm256_max_pd, _mm256_mul_pd,
        _mm256_set1_pd, _mm256_storeu_pd, _mm256_sub_pd,
    };
    let m = lead
        .len()
        .min(offsets.len())
        .min(rho.len())
        .min(bound.len());
    let whole = m / 4 * 4;
    let (mut lower, mut scale) = ([f64::NEG_INFINITY; 4], [0.0; 4]);
    // SAFETY: this is inlined only into functions compiled for AVX2 ([`Avx2`]), which run only
    // where the CPU has it; the loads and stores touch [k, k + 4), k + 4 ≤ whole ≤ each length.
    unsafe {
        let (vz, sign) = (_mm256_set1_pd(zeta), _mm256_set1_pd(-0.0));
        let mut lo = _mm256_loadu_pd(lower.as_ptr());
        let mut sc = _mm256_loadu_pd(scale.as_ptr());
        let mut k = 0;
        while k < whole {
            let a = _mm256_add_pd(
                _mm256_loadu_pd(lead.as_ptr().add(k)),
                _mm256_loadu_pd(offsets.as_ptr().add(k)),
            );
            let spread = _mm256_mul_pd(_mm256_loadu_pd(rho.as_ptr().add(k)), vz);
            _mm256_storeu_pd(bound.as_mut_ptr().add(k), _mm256_add_pd(a, spread));
            lo = _mm256_max_pd(_mm256_sub_pd(a, spread), lo);
            sc = _mm256_max_pd(_mm256_add_pd(_mm256_andnot_pd(sign, a), spread), sc);
            k += 4;
        }
        _mm256_storeu_pd(lower.as_mut_ptr(), lo);
        _mm256_storeu_pd(scale.as_mut_ptr(), sc);
    }
    let fold = |x: [f64; 4], from: f64| x.iter().fold(from, |m, v| m.max(*v));
    let points = lead[whole..m]
        .iter()
        .zip(&offsets[whole..m])
        .zip(&rho[whole..m]);
    bounds_body(
        points.map(|((p, o), r)| (p + o, r * zeta)),
        &mut bound[whole..m],
        (fold(lower, f64::NEG_INFINITY), fold(scale, 0.0)),
    )
}

/// [`Isa::at_least`] four values to four bits at a time, a word of 64 values read back by its set
/// bits; the values past the last four, one at a time.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn at_least_avx2(values: &[f64], floor: f64, out: &mut Vec<usize>) {
    use std::arch::x86_64::{
        _CMP_GE_OQ, _mm256_cmp_pd, _mm256_loadu_pd, _mm256_movemask_pd, _mm256_set1_pd,
    };
    out.clear();
    let whole = values.len() / 4 * 4;
    // SAFETY: this is inlined only into functions compiled for AVX2 ([`Avx2`]), which run only
    // where the CPU has it; the loads read values[k..k + 4], k + 4 ≤ whole ≤ the length.
    unsafe {
        let vfloor = _mm256_set1_pd(floor);
        let mut k0 = 0;
        while k0 < whole {
            let end = (k0 + 64).min(whole);
            let mut bits = 0_u64;
            let mut k = k0;
            while k < end {
                let v = _mm256_loadu_pd(values.as_ptr().add(k));
                let m = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(v, vfloor));
                bits |= (m as u64) << (k - k0);
                k += 4;
            }
            while bits != 0 {
                out.push(k0 + bits.trailing_zeros() as usize);
                bits &= bits - 1;
            }
            k0 = end;
        }
    }
    for (i, v) in values.iter().enumerate().skip(whole) {
        if *v >= floor {
            out.push(i);
        }
    }
}

/// [`rivals_body`]'s test ([`is_rival`], the same operations in the same order) four lines at a
/// time in AVX2 registers, their bits gathered into a word of up to 64 lines and the rivals
/// listed from its set bits; the lines past the last four, one at a time.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn rivals_avx2(
    f: &[f64],
    g: &[f64],
    w0: usize,
    lo: f64,
    hi: f64,
    margin: f64,
    out: &mut [u16],
) -> usize {
    use std::arch::x86_64::{
        _CMP_GT_OQ, _mm256_add_pd, _mm256_cmp_pd, _mm256_loadu_pd, _mm256_movemask_pd,
        _mm256_mul_pd, _mm256_or_pd, _mm256_set1_pd,
    };
    let floors = floors(f[w0], g[w0], lo, hi, margin);
    out[0] = w0 as u16;
    let len = f.len().min(g.len());
    let whole = len / 4 * 4;
    let mut n = 1;
    // SAFETY: this is inlined only into functions compiled for AVX2 ([`Avx2`]), which run only
    // where the CPU has it; the loads read f[k..k + 4] and g[k..k + 4], k + 4 ≤ whole ≤ both
    // lengths.
    unsafe {
        let (vlo, vhi) = (_mm256_set1_pd(lo), _mm256_set1_pd(hi));
        let (floor_lo, floor_hi) = (_mm256_set1_pd(floors.0), _mm256_set1_pd(floors.1));
        let mut k0 = 0;
        while k0 < whole {
            let end = (k0 + 64).min(whole);
            let mut bits = 0_u64;
            let mut k = k0;
            while k < end {
                let fk = _mm256_loadu_pd(f.as_ptr().add(k));
                let gk = _mm256_loadu_pd(g.as_ptr().add(k));
                let at_lo = _mm256_add_pd(fk, _mm256_mul_pd(gk, vlo));
                let at_hi = _mm256_add_pd(fk, _mm256_mul_pd(gk, vhi));
                let rival = _mm256_or_pd(
                    _mm256_cmp_pd::<_CMP_GT_OQ>(at_lo, floor_lo),
                    _mm256_cmp_pd::<_CMP_GT_OQ>(at_hi, floor_hi),
                );
                bits |= (_mm256_movemask_pd(rival) as u64) << (k - k0);
                k += 4;
            }
            if (k0..end).contains(&w0) {
                bits &= !(1 << (w0 - k0));
            }
            while bits != 0 {
                out[n] = (k0 + bits.trailing_zeros() as usize) as u16;
                n += 1;
                bits &= bits - 1;
            }
            k0 = end;
        }
    }
    for (k, (&fk, &gk)) in f.iter().zip(g).enumerate().take(len).skip(whole) {
        out[n] = k as u16;
        n += usize::from(is_rival(fk, gk, lo, hi, floors) && k != w0);
    }
    n
}

#[inline(always)]
fn rivals_body(
    f: &[f64],
    g: &[f64],
    w0: usize,
    lo: f64,
    hi: f64,
    margin: f64,
    out: &mut [u16],
) -> usize {
    let floors = floors(f[w0], g[w0], lo, hi, margin);
    out[0] = w0 as u16;
    // Most samples have few rivals: counted first in one pass the compiler vectorises, the
    // leader (above its own floor unless `margin` is 0) taken out; listed only where there are.
    let count: usize = f
        .iter()
        .zip(g)
        .map(|(&fk, &gk)| usize::from(is_rival(fk, gk, lo, hi, floors)))
        .sum();
    if count == usize::from(is_rival(f[w0], g[w0], lo, hi, floors)) {
        return 1;
    }
    let mut n = 1;
    for (k, (&fk, &gk)) in f.iter().zip(g).enumerate() {
        out[n] = k as u16;
        n += usize::from(is_rival(fk, gk, lo, hi, floors) && k != w0);
    }
    n
}

/// Line (f0, g0)'s values at `lo` and at `hi` less `margin`: the floors a rival reaches.
#[inline(always)]
fn floors(f0: f64, g0: f64, lo: f64, hi: f64, margin: f64) -> (f64, f64) {
    ((f0 + g0 * lo) - margin, (f0 + g0 * hi) - margin)
}

/// Whether line (fk, gk) is above a floor at x = `lo` or at x = `hi` ([`Isa::rivals`]; a NaN is
/// not).
#[inline(always)]
fn is_rival(fk: f64, gk: f64, lo: f64, hi: f64, (floor_lo, floor_hi): (f64, f64)) -> bool {
    (fk + gk * lo > floor_lo) | (fk + gk * hi > floor_hi)
}

/// [`Isa::winners`] a register of four shifts at a time: each lane's best value and its line,
/// the line replacing the best where its value is above it. The lines' indices ride in the
/// lanes as the bits of floats, so that the choice is one blend and the index reads back as it
/// went in.
#[inline(always)]
fn winners_body(f: &[f64], g: &[f64], lines: &[u16], x: &[f64; BLOCK]) -> [u64; BLOCK] {
    let (&first, rest) = lines.split_first().expect("a line");
    let (f0, g0) = (f[usize::from(first)], g[usize::from(first)]);
    let mut xr = [[0.0; LANES]; REGISTERS];
    let mut best = [[0.0; LANES]; REGISTERS];
    for r in 0..REGISTERS {
        for l in 0..LANES {
            xr[r][l] = x[LANES * r + l];
            best[r][l] = f0 + g0 * xr[r][l];
        }
    }
    let mut who = [[f64::from_bits(u64::from(first)); LANES]; REGISTERS];
    for &k in rest {
        let (fk, gk) = (f[usize::from(k)], g[usize::from(k)]);
        let kf = f64::from_bits(u64::from(k));
        for r in 0..REGISTERS {
            for l in 0..LANES {
                let v = fk + gk * xr[r][l];
                let above = v > best[r][l];
                best[r][l] = if above { v } else { best[r][l] };
                who[r][l] = if above { kf } else { who[r][l] };
            }
        }
    }
    let mut out = [0; BLOCK];
    for (o, w) in out.iter_mut().zip(who.as_flattened()) {
        *o = w.to_bits();
    }
    out
}

/// [`winners_body`] in AVX2 registers, the same operations in the same order: the comparison
/// ordered (a NaN is never above), the best and the line chosen by blends.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn winners_avx2(f: &[f64], g: &[f64], lines: &[u16], x: &[f64; BLOCK]) -> [u64; BLOCK] {
    use std::arch::x86_64::{
        __m256d, _CMP_GT_OQ, _mm256_add_pd, _mm256_blendv_pd, _mm256_castsi256_pd, _mm256_cmp_pd,
        _mm256_loadu_pd, _mm256_mul_pd, _mm256_set1_epi64x, _mm256_set1_pd, _mm256_storeu_pd,
    };
    let (&first, rest) = lines.split_first().expect("a line");
    let (f0, g0) = (f[usize::from(first)], g[usize::from(first)]);
    let mut out = [0.0; BLOCK];
    // SAFETY: this is inlined only into functions compiled for AVX2 ([`Avx2`]), which run only
    // where the CPU has it; the loads and stores touch x[4 i..4 i + 4] and out[4 i..4 i + 4],
    // i < 3, within the blocks of twelve.
    unsafe {
        let index = |k: u16| _mm256_castsi256_pd(_mm256_set1_epi64x(i64::from(k)));
        let xr: [__m256d; REGISTERS] =
            [0, 1, 2].map(|r| _mm256_loadu_pd(x.as_ptr().add(LANES * r)));
        let (vf0, vg0) = (_mm256_set1_pd(f0), _mm256_set1_pd(g0));
        let mut best = xr.map(|x| _mm256_add_pd(vf0, _mm256_mul_pd(vg0, x)));
        let mut who = [index(first); REGISTERS];
        for &k in rest {
            let (fk, gk) = (f[usize::from(k)], g[usize::from(k)]);
            let (vf, vg, vk) = (_mm256_set1_pd(fk), _mm256_set1_pd(gk), index(k));
            for r in 0..REGISTERS {
                let v = _mm256_add_pd(vf, _mm256_mul_pd(vg, xr[r]));
                let above = _mm256_cmp_pd::<_CMP_GT_OQ>(v, best[r]);
                best[r] = _mm256_blendv_pd(best[r], v, above);
                who[r] = _mm256_blendv_pd(who[r], vk, above);
            }
        }
        for (r, w) in who.iter().enumerate() {
            _mm256_storeu_pd(out.as_mut_ptr().add(LANES * r), *w);
        }
    }
    out.map(f64::to_bits)
}

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::{Baseline, Isa};

    /// [`Isa::dot`] and [`Isa::run_sums`] of `I`, in a function compiled for AVX2 where `I` is
    /// [`super::Avx2`] (the CPU checked by the caller).
    fn dots<I: Isa>(xs: [&[f64]; 4], y: &[f64], split: usize) -> ([f64; 4], [[f64; 8]; 4]) {
        let mut acc = [[0.0; 8]; 4];
        let whole = y.len() / 8 * 8;
        I::run_sums(&mut acc, xs, y, 0, split);
        I::run_sums(&mut acc, xs, y, split, whole);
        (xs.map(|x| I::dot(x, y)), acc)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn dots_avx2(xs: [&[f64]; 4], y: &[f64], split: usize) -> ([f64; 4], [[f64; 8]; 4]) {
        dots::<super::Avx2>(xs, y, split)
    }

    /// The AVX2 dots and running sums are the portable ones bit for bit, at lengths around the
    /// eights, the running sums split at every eight (pairing the sums otherwise, fusing the
    /// product into the sum or restarting a split's sums fails it). Where the CPU has no AVX2
    /// there is nothing to compare, and it says so.
    #[test]
    fn avx2_dots_are_the_portable_dots() {
        #[cfg(target_arch = "x86_64")]
        if crate::gp::simd::avx2() {
            let mut rng = ChaCha8Rng::seed_from_u64(23);
            for n in 0..70 {
                let mut row = || {
                    (0..n)
                        .map(|_| (rng.random::<f64>() - 0.5) * 1e3_f64.powf(rng.random()))
                        .collect::<Vec<f64>>()
                };
                let (x, y) = ([row(), row(), row(), row()], row());
                let xs = [&x[0][..], &x[1], &x[2], &x[3]];
                for split in (0..=n / 8 * 8).step_by(8) {
                    let want = dots::<Baseline>(xs, &y, split);
                    // SAFETY: the CPU has AVX2 (checked above).
                    let got = unsafe { dots_avx2(xs, &y, split) };
                    let bits = |(d, a): ([f64; 4], [[f64; 8]; 4])| {
                        (d.map(f64::to_bits), a.map(|r| r.map(f64::to_bits)))
                    };
                    assert_eq!(bits(got), bits(want), "length {n}, split {split}");
                }
            }
            return;
        }
        eprintln!("no AVX2 here: nothing to compare");
    }
}
