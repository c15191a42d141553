//! One context's samples after a query's fantasies: per sample the representers that may take
//! its argmax from the leader somewhere between the smallest shift and the largest (the rivals),
//! the winner among them at each fantasy, and the counts of the winners ([`scan`]), one pass over
//! the samples compiled for the CPU's instructions; and the query's draw in each sample,
//! (W c)ᵀ z_s, for every sample at once ([`project`]).

#[cfg(target_arch = "x86_64")]
use super::isa::Avx2;
use super::isa::{Baseline, Isa};
use crate::gp::simd;

/// The lines f_k + g_k x that may be on top somewhere in x ∈ [`lo`, `hi`] as computed, into
/// `out` (at least one more than the lines): line `w0`, on top at x = 0, first, then in row
/// order every line not clearly below it at both ends. A line that is (by a margin far above
/// the rounding of the test and of the two values, `g_abs` bounding every |g_k|) stays below
/// it for every x in between, the lines being linear. Returns how many were written.
#[cfg(test)]
pub(super) fn rivals(
    f: &[f64],
    g: &[f64],
    w0: usize,
    lo: f64,
    hi: f64,
    g_abs: f64,
    out: &mut [u16],
) -> usize {
    #[cfg(target_arch = "x86_64")]
    if simd::avx2() {
        // SAFETY: AVX2 is all `rivals_in_avx2` needs of the CPU, and `simd::avx2` found it.
        return unsafe { rivals_in_avx2(f, g, w0, lo, hi, g_abs, out) };
    }
    Baseline::rivals(f, g, w0, lo, hi, g_abs, out)
}

/// [`rivals`] compiled for AVX2.
#[cfg(all(test, target_arch = "x86_64"))]
#[target_feature(enable = "avx2")]
fn rivals_in_avx2(
    f: &[f64],
    g: &[f64],
    w0: usize,
    lo: f64,
    hi: f64,
    g_abs: f64,
    out: &mut [u16],
) -> usize {
    Avx2::rivals(f, g, w0, lo, hi, g_abs, out)
}

/// Fantasies a register holds.
const LANES: usize = 4;

/// Registers of [`LANES`] fantasies a pass of [`shifted_winners_body`] tracks at once: three
/// independent comparisons overlap at each line (the authors' 10 fantasies in one pass).
const REGISTERS: usize = 3;

type Lanes = [f64; LANES];

#[cfg(test)]
crate::gp::simd::avx2_or_baseline! {
    /// Per shift x of `xs`, the line on top of the lines f_k + g_k x, k in `lines`: the largest
    /// of `f[k] + g[k] * x` as computed (a product, then a sum: the sample's value after the
    /// pathwise update), ties to the line earlier in `lines`. Written to `out` (as many as `xs`).
    pub(super) fn shifted_winners(
        f: &[f64],
        g: &[f64],
        lines: &[u16],
        xs: &[f64],
        out: &mut [usize],
    ) = shifted_winners_body;
}

#[inline(always)]
fn shifted_winners_body(f: &[f64], g: &[f64], lines: &[u16], xs: &[f64], out: &mut [usize]) {
    let Some((&first, rest)) = lines.split_first() else {
        return;
    };
    let (f0, g0) = (f[first as usize], g[first as usize]);
    for (x, out) in xs
        .chunks(LANES * REGISTERS)
        .zip(out.chunks_mut(LANES * REGISTERS))
    {
        // A short last pass repeats its last shift in the lanes it lacks (not written out).
        let mut xr = [[0.0; LANES]; REGISTERS];
        let mut best = [[0.0; LANES]; REGISTERS];
        for r in 0..REGISTERS {
            for l in 0..LANES {
                xr[r][l] = x[(LANES * r + l).min(x.len() - 1)];
                best[r][l] = f0 + g0 * xr[r][l];
            }
        }
        // The line's index as a float, so that the choice is one vector blend per register.
        let mut who = [[f64::from(first); LANES]; REGISTERS];
        for &k in rest {
            let (fk, gk, kf) = (f[k as usize], g[k as usize], f64::from(k));
            let [(b0, w0), (b1, w1), (b2, w2)] = best_and_who(&mut best, &mut who);
            raise(b0, w0, &xr[0], fk, gk, kf);
            raise(b1, w1, &xr[1], fk, gk, kf);
            raise(b2, w2, &xr[2], fk, gk, kf);
        }
        for (o, w) in out.iter_mut().zip(who.as_flattened()) {
            *o = *w as usize;
        }
    }
}

/// Each register's best values and lines, paired.
#[inline(always)]
fn best_and_who<'a>(
    best: &'a mut [Lanes; REGISTERS],
    who: &'a mut [Lanes; REGISTERS],
) -> [(&'a mut Lanes, &'a mut Lanes); REGISTERS] {
    let [b0, b1, b2] = best;
    let [w0, w1, w2] = who;
    [(b0, w0), (b1, w1), (b2, w2)]
}

/// One register of [`shifted_winners_body`]: line k (value `fk`, slope `gk`, index `kf`)
/// replaces the best where it is above it.
#[inline(always)]
fn raise(best: &mut Lanes, who: &mut Lanes, x: &Lanes, fk: f64, gk: f64, kf: f64) {
    for l in 0..LANES {
        let v = fk + gk * x[l];
        let above = v > best[l];
        best[l] = if above { v } else { best[l] };
        who[l] = if above { kf } else { who[l] };
    }
}

/// One context's samples as a query's fantasies move them: per sample s (a column of `f`,
/// R × S column-major) with leader and runner-up gap `leaders[s]`, its values move by g·δ with
/// δ = `ys[j]` − `base[s]` at fantasy j (`ys` ascending). Adds to `counts` (fantasy-major, R per
/// fantasy) the winner of each fantasy of each sample that has rivals, and to `stay` (R) the
/// leader of each sample that has none, which wins every fantasy.
pub(super) fn scan(
    f: &[f64],
    leaders: &[(u16, f64)],
    g: &[f64],
    base: &[f64],
    ys: &[f64],
    counts: &mut [usize],
    stay: &mut [usize],
) {
    #[cfg(target_arch = "x86_64")]
    if simd::avx2() {
        // SAFETY: AVX2 is all `scan_in_avx2` needs of the CPU, and `simd::avx2` found it.
        unsafe { scan_in_avx2(f, leaders, g, base, ys, counts, stay) };
        return;
    }
    scan_body::<Baseline>(f, leaders, g, base, ys, counts, stay);
}

/// [`scan`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn scan_in_avx2(
    f: &[f64],
    leaders: &[(u16, f64)],
    g: &[f64],
    base: &[f64],
    ys: &[f64],
    counts: &mut [usize],
    stay: &mut [usize],
) {
    scan_body::<Avx2>(f, leaders, g, base, ys, counts, stay);
}

#[inline(always)]
fn scan_body<I: Isa>(
    f: &[f64],
    leaders: &[(u16, f64)],
    g: &[f64],
    base: &[f64],
    ys: &[f64],
    counts: &mut [usize],
    stay: &mut [usize],
) {
    let (r, jn) = (g.len(), ys.len());
    if r == 0 || jn == 0 {
        return;
    }
    let (gmax, gmin) = (
        g.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        g.iter().copied().fold(f64::INFINITY, f64::min),
    );
    let g_abs = gmax.abs().max(gmin.abs());
    let mut deltas = vec![0.0; jn];
    let mut winners = vec![0usize; jn];
    let mut lines = vec![0u16; r + 1];
    for ((col, &(w0, gap)), &b) in f.chunks_exact(r).zip(leaders).zip(base) {
        for (d, y) in deltas.iter_mut().zip(ys) {
            *d = y - b;
        }
        let w0 = usize::from(w0);
        let (lo, hi) = (deltas[0], deltas[jn - 1]);
        // No representer passes the leader when even the runner-up is more than `cutoff` below
        // it (the lines are linear in the shift), nor ties it as computed: the margin is far
        // above the rounding of the two values.
        let reach = lo.abs().max(hi.abs());
        let spread = reach * (gmax - g[w0]).max(g[w0] - gmin);
        if gap > spread + 1e-12 * (col[w0].abs() + spread + g_abs * reach) {
            stay[w0] += 1;
            continue;
        }
        // Else the leader and the representers that may pass it somewhere between the smallest
        // shift and the largest; the others stay below it for every fantasy.
        let n = I::rivals(col, g, w0, lo, hi, g_abs, &mut lines);
        if n == 1 {
            stay[w0] += 1;
            continue;
        }
        shifted_winners_body(col, g, &lines[..n], &deltas, &mut winners);
        for (j, w) in winners.iter().enumerate() {
            counts[j * r + w] += 1;
        }
    }
}

simd::avx2_or_baseline! {
    /// Per sample s, a · z_s with z_s column s of Z (R × S, given row-major as `zt`: each
    /// representer's normals over the samples), into `out` (S): the sum nalgebra's dot makes,
    /// bit for bit (eight running sums over the whole eights, added in pairs into a sum from
    /// zero, then the rest one at a time), four samples side by side.
    pub(super) fn project(a: &[f64], zt: &[f64], out: &mut [f64]) = project_body;
}

#[inline(always)]
fn project_body(a: &[f64], zt: &[f64], out: &mut [f64]) {
    let (r, s) = (a.len(), out.len());
    assert_eq!(zt.len(), r * s, "Z is R × S");
    let whole = r / 8 * 8;
    let one = |c: usize| -> f64 {
        let mut acc = [0.0; 8];
        for i in (0..whole).step_by(8) {
            for (l, acc) in acc.iter_mut().enumerate() {
                *acc += a[i + l] * zt[(i + l) * s + c];
            }
        }
        let mut res = 0.0;
        for l in 0..4 {
            res += acc[l] + acc[l + 4];
        }
        for (i, ai) in a.iter().enumerate().skip(whole) {
            res += ai * zt[i * s + c];
        }
        res
    };
    let fours = s / 4 * 4;
    for c in (0..fours).step_by(4) {
        let mut acc = [[0.0; 4]; 8];
        for i in (0..whole).step_by(8) {
            for (l, acc) in acc.iter_mut().enumerate() {
                let (ai, row) = (a[i + l], &zt[(i + l) * s + c..(i + l) * s + c + 4]);
                for k in 0..4 {
                    acc[k] += ai * row[k];
                }
            }
        }
        let mut res = [0.0; 4];
        for l in 0..4 {
            for k in 0..4 {
                res[k] += acc[l][k] + acc[l + 4][k];
            }
        }
        for (i, ai) in a.iter().enumerate().skip(whole) {
            let row = &zt[i * s + c..i * s + c + 4];
            for k in 0..4 {
                res[k] += ai * row[k];
            }
        }
        out[c..c + 4].copy_from_slice(&res);
    }
    for (c, o) in out.iter_mut().enumerate().skip(fours) {
        *o = one(c);
    }
}
