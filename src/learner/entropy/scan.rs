//! One context's samples after a query's fantasies: per sample the representers that may take
//! its argmax from the leader somewhere between the smallest shift and the largest (the rivals),
//! the winner among them at each fantasy, and the counts of the winners ([`scan`]), one pass over
//! the samples compiled for the CPU's instructions; and the query's draw in each sample,
//! (W c)ᵀ z_s, for every sample at once ([`project`]).

#[cfg(target_arch = "x86_64")]
use super::isa::Avx2;
use super::isa::{BLOCK, Baseline, Isa, margin};
use super::sampling::first_argmax;
use crate::gp::simd;

/// `x` (1 to [`BLOCK`] shifts) filling a block, its last repeated in the lanes it lacks.
#[inline(always)]
fn padded(x: &[f64]) -> [f64; BLOCK] {
    let mut block = [x[x.len() - 1]; BLOCK];
    block[..x.len()].copy_from_slice(x);
    block
}

/// A sample's best representer, as [`scan`] needs it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Leader {
    /// Its row (the lowest among ties).
    pub row: u16,
    /// How far below it the runner-up is (+∞ with one representer).
    pub gap: f64,
    /// The largest |value| of the sample.
    pub size: f64,
}

impl Leader {
    /// The leader of a sample's values (at least one).
    pub(super) fn of(values: &[f64]) -> Self {
        let r = values.len();
        let w = first_argmax(r, |i| values[i]);
        let runner_up = (0..r)
            .filter(|&i| i != w)
            .map(|i| values[i])
            .fold(f64::NEG_INFINITY, f64::max);
        Self {
            row: w as u16,
            gap: values[w] - runner_up,
            size: values.iter().fold(0.0, |m, v| m.max(v.abs())),
        }
    }
}

/// One context's samples as a query's fantasies move them: per sample s (a column of `f`,
/// R × S column-major) with its best representer `leaders[s]`, its values move by g·δ with
/// δ = `ys[j]` − `base[s]` at fantasy j (`ys` ascending). Adds to `counts` (fantasy-major, R per
/// fantasy) the winner of each fantasy of each sample that has rivals, and to `stay` (R) the
/// leader of each sample that has none, which wins every fantasy.
pub(super) fn scan(
    f: &[f64],
    leaders: &[Leader],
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
    leaders: &[Leader],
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
    leaders: &[Leader],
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
    // Per line, how much faster the others may rise and fall than it.
    let slack: Vec<(f64, f64)> = g.iter().map(|gk| (gmax - gk, gk - gmin)).collect();
    // The fantasies in blocks, a short last block repeating the last fantasy.
    let blocks: Vec<[f64; BLOCK]> = ys.chunks(BLOCK).map(padded).collect();
    let mut lines = vec![0u16; r + 1];
    for ((col, lead), &b) in f.chunks_exact(r).zip(leaders).zip(base) {
        let w0 = usize::from(lead.row);
        let (lo, hi) = (ys[0] - b, ys[jn - 1] - b);
        let reach = lo.abs().max(hi.abs());
        let m = margin(lead.size, g_abs, reach);
        // No representer passes the leader when even the runner-up is below it by more than
        // the most any line gains on it over the shifts (at an end, the gain being convex in
        // the shift) and the margin.
        let (up, down) = slack[w0];
        let gain = |x: f64| if x >= 0.0 { x * up } else { -x * down };
        if lead.gap > gain(lo).max(gain(hi)) + m {
            stay[w0] += 1;
            continue;
        }
        // Else the leader and the representers that may pass it somewhere between the smallest
        // shift and the largest; the others stay below it for every fantasy.
        let n = I::rivals(col, g, w0, lo, hi, m, &mut lines);
        if n == 1 {
            stay[w0] += 1;
            continue;
        }
        for (block, ys) in blocks.iter().enumerate() {
            // The shifts y − b, as the pathwise update makes them.
            let mut x = [0.0; BLOCK];
            for (x, y) in x.iter_mut().zip(ys) {
                *x = y - b;
            }
            let who = I::winners(col, g, &lines[..n], &x);
            let j0 = block * BLOCK;
            for (j, &w) in who.iter().enumerate().take(jn - j0) {
                counts[(j0 + j) * r + w as usize] += 1;
            }
        }
    }
}

simd::avx2_or_baseline! {
    /// Per sample s of `from`..`from` + `out.len()`, a · z_s with z_s column s of Z (R × S, given
    /// row-major as `zt`: each representer's `stride` normals over the samples), into `out`: the
    /// sum nalgebra's dot makes, bit for bit (eight running sums over the whole eights, added in
    /// pairs into a sum from zero, then the rest one at a time), four samples side by side.
    pub(super) fn project(
        a: &[f64],
        zt: &[f64],
        stride: usize,
        from: usize,
        out: &mut [f64],
    ) = project_body;
}

#[inline(always)]
fn project_body(a: &[f64], zt: &[f64], stride: usize, from: usize, out: &mut [f64]) {
    let r = a.len();
    assert!(
        zt.len() == r * stride && from + out.len() <= stride,
        "Z is R × stride and the samples within it"
    );
    let (zt, s) = (&zt[from.min(zt.len())..], stride);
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
    let fours = out.len() / 4 * 4;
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
