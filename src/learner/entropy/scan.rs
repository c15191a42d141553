//! One context's samples after a query's fantasies: per sample the representers that may take
//! its argmax from the leader somewhere between the smallest shift and the largest (the rivals),
//! the winner among them at each fantasy, and the counts of the winners ([`scan`]), one pass over
//! the samples compiled for the CPU's instructions; and the query's draw in each sample,
//! (W c)ᵀ z_s, for every sample at once ([`project`]).

use nalgebra::DMatrix;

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

/// Samples a panel of [`Panels`] holds.
const PANEL: usize = 4;

/// The normals Z (R × S) behind a context's samples, in panels of [`PANEL`] samples: panel p
/// holds, representer by representer, the normals of samples 4p..4p + 4 (zeros past S), so that
/// [`project`] reads a run of samples' normals in the order it sums them.
pub(super) struct Panels {
    r: usize,
    s: usize,
    data: Vec<f64>,
}

impl Panels {
    /// The panels of `z`, R × S.
    pub(super) fn new(z: &DMatrix<f64>) -> Self {
        let (r, s) = z.shape();
        let mut data = vec![0.0; r * s.div_ceil(PANEL) * PANEL];
        for (c, col) in z.column_iter().enumerate() {
            let (p, k) = (c / PANEL, c % PANEL);
            for (i, v) in col.iter().enumerate() {
                data[(p * r + i) * PANEL + k] = *v;
            }
        }
        Self { r, s, data }
    }
}

simd::avx2_or_baseline! {
    /// Per sample s of `from`..`from` + `out.len()`, a · z_s with z_s the first `a.len()` rows
    /// of column s of Z (in [`Panels`]), into `out`: the sum nalgebra's dot makes, bit for bit
    /// (eight running sums over the whole eights, added in pairs into a sum from zero, then the
    /// rest one at a time), a panel's four samples side by side.
    pub(super) fn project(a: &[f64], z: &Panels, from: usize, out: &mut [f64]) = project_body;
}

#[inline(always)]
fn project_body(a: &[f64], z: &Panels, from: usize, out: &mut [f64]) {
    let r = a.len();
    let to = from + out.len();
    assert!(
        r <= z.r && to <= z.s,
        "Z has a's representers and the samples"
    );
    let whole = r / 8 * 8;
    let (a_whole, a_rest) = a.split_at(whole);
    for p in from / PANEL..to.div_ceil(PANEL) {
        let panel = &z.data[p * z.r * PANEL..(p * z.r + r) * PANEL];
        let (z_whole, z_rest) = panel.split_at(whole * PANEL);
        let mut acc = [[0.0; PANEL]; 8];
        for (a8, z8) in a_whole.chunks_exact(8).zip(z_whole.chunks_exact(8 * PANEL)) {
            for (l, (acc, row)) in acc.iter_mut().zip(z8.chunks_exact(PANEL)).enumerate() {
                for k in 0..PANEL {
                    acc[k] += a8[l] * row[k];
                }
            }
        }
        let mut res = [0.0; PANEL];
        for l in 0..4 {
            for k in 0..PANEL {
                res[k] += acc[l][k] + acc[l + 4][k];
            }
        }
        for (ai, row) in a_rest.iter().zip(z_rest.chunks_exact(PANEL)) {
            for k in 0..PANEL {
                res[k] += ai * row[k];
            }
        }
        for (k, v) in res.iter().enumerate() {
            let c = p * PANEL + k;
            if (from..to).contains(&c) {
                out[c - from] = *v;
            }
        }
    }
}
