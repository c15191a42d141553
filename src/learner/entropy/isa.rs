//! The entropy search's kernels whose fastest form differs by instruction set, each written for
//! the baseline (SSE2) and with AVX2's mask moves ([`Isa`]): the rival test of a sample's lines
//! (`scan.rs`), and the representers' proposal's bounds and the points whose bound reaches a
//! sample's floor ([`super::sampling`]). A pass generic over [`Isa`] is compiled once per
//! instruction set; both forms give the same answer, which the tests hold them to.

/// The instructions a pass runs in.
pub(super) trait Isa {
    /// The lines f_k + g_k x that may be on top somewhere in x ∈ [`lo`, `hi`] as computed, into
    /// `out` (at least one more than the lines): line `w0`, on top at x = 0, first, then in row
    /// order every line not clearly below it at both ends. A line that is (by a margin far above
    /// the rounding of the test and of the two values, `g_abs` bounding every |g_k|) stays below
    /// it for every x in between, the lines being linear. Returns how many were written.
    fn rivals(
        f: &[f64],
        g: &[f64],
        w0: usize,
        lo: f64,
        hi: f64,
        g_abs: f64,
        out: &mut [u16],
    ) -> usize;

    /// The indices of the values at least `floor`, in order, into `out` (cleared first).
    fn at_least(values: &[f64], floor: f64, out: &mut Vec<usize>);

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
        g_abs: f64,
        out: &mut [u16],
    ) -> usize {
        rivals_body(f, g, w0, lo, hi, g_abs, out)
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
        g_abs: f64,
        out: &mut [u16],
    ) -> usize {
        rivals_avx2(f, g, w0, lo, hi, g_abs, out)
    }

    #[inline(always)]
    fn at_least(values: &[f64], floor: f64, out: &mut Vec<usize>) {
        at_least_avx2(values, floor, out);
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
    g_abs: f64,
    out: &mut [u16],
) -> usize {
    use std::arch::x86_64::{
        _CMP_LT_OQ, _mm256_add_pd, _mm256_cmp_pd, _mm256_loadu_pd, _mm256_movemask_pd,
        _mm256_mul_pd, _mm256_or_pd, _mm256_set1_pd, _mm256_sub_pd,
    };
    let (f0, g0) = (f[w0], g[w0]);
    let base = 1e-12 * (f0.abs() + g_abs * lo.abs().max(hi.abs()));
    out[0] = w0 as u16;
    let len = f.len().min(g.len());
    let whole = len / 4 * 4;
    let mut n = 1;
    // SAFETY: this is inlined only into functions compiled for AVX2 ([`Avx2`]), which run only
    // where the CPU has it; the loads read f[k..k + 4] and g[k..k + 4], k + 4 ≤ whole ≤ both
    // lengths.
    unsafe {
        let (vf0, vg0) = (_mm256_set1_pd(f0), _mm256_set1_pd(g0));
        let (vlo, vhi) = (_mm256_set1_pd(lo), _mm256_set1_pd(hi));
        let (vbase, veps) = (_mm256_set1_pd(base), _mm256_set1_pd(1e-12));
        let mut k0 = 0;
        while k0 < whole {
            let end = (k0 + 64).min(whole);
            let mut bits = 0_u64;
            let mut k = k0;
            while k < end {
                let gap = _mm256_sub_pd(vf0, _mm256_loadu_pd(f.as_ptr().add(k)));
                let e = _mm256_sub_pd(vg0, _mm256_loadu_pd(g.as_ptr().add(k)));
                let margin = _mm256_add_pd(vbase, _mm256_mul_pd(veps, gap));
                let at_lo = _mm256_add_pd(gap, _mm256_mul_pd(e, vlo));
                let at_hi = _mm256_add_pd(gap, _mm256_mul_pd(e, vhi));
                let rival = _mm256_or_pd(
                    _mm256_cmp_pd::<_CMP_LT_OQ>(at_lo, margin),
                    _mm256_cmp_pd::<_CMP_LT_OQ>(at_hi, margin),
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
        n += usize::from(is_rival(f0, g0, fk, gk, lo, hi, base) && k != w0);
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
    g_abs: f64,
    out: &mut [u16],
) -> usize {
    let (f0, g0) = (f[w0], g[w0]);
    let base = 1e-12 * (f0.abs() + g_abs * lo.abs().max(hi.abs()));
    out[0] = w0 as u16;
    // Most samples have no rival: counted first in one pass the compiler vectorises, the leader
    // (whose own test is that of a tie) taken out; the rivals are listed only where there are.
    let count: usize = f
        .iter()
        .zip(g)
        .map(|(&fk, &gk)| usize::from(is_rival(f0, g0, fk, gk, lo, hi, base)))
        .sum();
    if count == usize::from(is_rival(f0, g0, f0, g0, lo, hi, base)) {
        return 1;
    }
    let mut n = 1;
    for (k, (&fk, &gk)) in f.iter().zip(g).enumerate() {
        out[n] = k as u16;
        n += usize::from(is_rival(f0, g0, fk, gk, lo, hi, base) && k != w0);
    }
    n
}

/// Whether line (fk, gk) is not clearly below line (f0, g0) at x = `lo` or at x = `hi`
/// ([`Isa::rivals`]; `base` the margin's part common to the lines).
#[inline(always)]
fn is_rival(f0: f64, g0: f64, fk: f64, gk: f64, lo: f64, hi: f64, base: f64) -> bool {
    // gap ≥ 0: the leader is on top at x = 0.
    let gap = f0 - fk;
    let e = g0 - gk;
    let margin = base + 1e-12 * gap;
    (gap + e * lo < margin) | (gap + e * hi < margin)
}
