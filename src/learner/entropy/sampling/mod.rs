//! The Monte Carlo side of entropy search: joint samples (pivoted Cholesky), argmax counts and the
//! entropy of p_opt, and the weighted draw of representers.

use nalgebra::DMatrix;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

use super::LOG_ZERO;
use super::dots::dot;
#[cfg(target_arch = "x86_64")]
use super::isa::Avx2;
use super::isa::{Baseline, Isa};
use crate::gp::fused::{self, Operands};
use crate::gp::{Gp, GpError, Outputs, Whitened};

/// The entropy −Σ p (log p + log u), log 0 taken as [`LOG_ZERO`](super::LOG_ZERO).
pub fn entropy(p: &[f64], log_u: &[f64]) -> f64 {
    -p.iter()
        .zip(log_u)
        .filter(|(p, _)| **p > 0.0)
        .map(|(p, lu)| p * (p.ln().max(LOG_ZERO) + lu))
        .sum::<f64>()
}

/// The frequency with which each row of `f` holds its column's largest value (one joint sample
/// per column; ties go to the lower row).
pub fn argmax_frequencies(f: &DMatrix<f64>) -> Vec<f64> {
    let (r, s) = f.shape();
    let mut counts = vec![0usize; r];
    for col in f.column_iter() {
        counts[first_argmax(r, |i| col[i])] += 1;
    }
    counts.iter().map(|&c| c as f64 / s.max(1) as f64).collect()
}

/// Where the largest of v(0), …, v(m − 1) is, the lowest index among ties (0 when m = 0).
pub(super) fn first_argmax(m: usize, v: impl Fn(usize) -> f64) -> usize {
    let mut best = (0, if m > 0 { v(0) } else { f64::NAN });
    for i in 1..m {
        let x = v(i);
        if x > best.1 {
            best = (i, x);
        }
    }
    best.0
}

crate::gp::simd::avx2_or_baseline! {
    /// Pivoted (incomplete) Cholesky factor of a positive semi-definite matrix: L (m × r) with
    /// L Lᵀ = A up to a residual whose largest diagonal entry is below `tol` (Harbrecht, Peters
    /// & Schneider 2012). A posterior covariance over points close together is numerically of
    /// low rank: samples μ + L z then cost m·r per sample instead of m².
    pub fn pivoted_cholesky(a: &DMatrix<f64>, tol: f64) -> DMatrix<f64> = pivoted_cholesky_body;
}

#[inline(always)]
fn pivoted_cholesky_body(a: &DMatrix<f64>, tol: f64) -> DMatrix<f64> {
    let m = a.nrows();
    // The rows are kept in pivot order (row `pos` is point `perm[pos]`), so that the points not
    // yet pivoted are the rows past the step's: each step's sums Σ_j L_qj L_pj run down a
    // column at a time over those rows together, every row's sum in the order of j, from −0
    // (as `Iterator::sum` starts).
    let mut d: Vec<f64> = a.diagonal().iter().copied().collect();
    let mut perm: Vec<usize> = (0..m).collect();
    let mut cols: Vec<Vec<f64>> = Vec::new();
    let mut sums = vec![0.0; m];
    let mut r = 0;
    while r < m {
        let (k, dmax) = (r..m)
            .map(|k| (k, d[k]))
            .fold(
                (r, f64::NEG_INFINITY),
                |acc, x| if x.1 > acc.1 { x } else { acc },
            );
        if dmax <= tol {
            break;
        }
        perm.swap(r, k);
        d.swap(r, k);
        for c in &mut cols {
            c.swap(r, k);
        }
        let p = perm[r];
        let lpp = dmax.sqrt();
        let sums = &mut sums[r + 1..m];
        sums.fill(-0.0);
        for c in &cols {
            let lpj = c[r];
            for (t, x) in sums.iter_mut().zip(&c[r + 1..m]) {
                *t += x * lpj;
            }
        }
        let mut col = vec![0.0; m];
        col[r] = lpp;
        d[r] = 0.0;
        for (pos, t) in (r + 1..m).zip(sums.iter()) {
            let v = (a[(perm[pos], p)] - t) / lpp;
            col[pos] = v;
            d[pos] -= v * v;
        }
        cols.push(col);
        r += 1;
    }
    let mut l = DMatrix::zeros(m, r);
    for (j, c) in cols.iter().enumerate() {
        for (pos, v) in c.iter().enumerate() {
            l[(perm[pos], j)] = *v;
        }
    }
    l
}

/// Standard normals, `rows` × `cols`.
pub(super) fn normals(rows: usize, cols: usize, rng: &mut dyn Rng) -> DMatrix<f64> {
    DMatrix::from_fn(rows, cols, |_, _| StandardNormal.sample(rng))
}

/// What joint samples at whitened points are made from: the pivoted Cholesky factor L of the
/// posterior covariance (relative tolerance 1e-10 of the prior variance) and, per point, the
/// posterior mean of output column `column`.
fn sample_factor(
    gp: &Gp,
    outputs: &Outputs,
    column: usize,
    w: &Whitened,
) -> Result<(DMatrix<f64>, Vec<f64>), GpError> {
    let mean = gp.mean_whitened(outputs, w)?;
    let cov = gp.cov(w);
    let tol = 1e-10 * gp.spec().kernel.signal_sd.powi(2);
    Ok((
        pivoted_cholesky(&cov, tol),
        mean.row(column).iter().copied().collect(),
    ))
}

/// Joint posterior samples of output column `column` at whitened points, every point's value in
/// full as [`joint_argmax_frequencies`] defines it: (leading sum + rest) + μ ([`sample_factor`]),
/// with Z the first rows of `z` (at least as many columns as samples wanted). The reference
/// [`joint_argmax_frequencies`] is held to.
#[cfg(test)]
fn joint_samples(
    gp: &Gp,
    outputs: &Outputs,
    column: usize,
    w: &Whitened,
    z: &DMatrix<f64>,
) -> Result<DMatrix<f64>, GpError> {
    let (l, offsets) = sample_factor(gp, outputs, column, w)?;
    let r = l.ncols().min(z.nrows());
    let lead = LEADING.min(r);
    let p = l.columns(0, lead) * z.rows(0, lead);
    Ok(DMatrix::from_fn(p.nrows(), p.ncols(), |i, c| {
        let row: Vec<f64> = (lead..r).map(|j| l[(i, j)]).collect();
        (p[(i, c)] + dot(&row, &z.column(c).as_slice()[lead..r])) + offsets[i]
    }))
}

/// p_opt at whitened points from joint samples μ + L z ([`sample_factor`], z the columns of the
/// first rows of `z`), without making every sample in full. A point's value in a sample is
/// (its leading sum + its rest) + μ: the leading sum over L's first [`LEADING`] pivots' columns,
/// made for every point a block of [`SAMPLE_BLOCK`] samples at a time (while the block is in
/// cache); the rest, over the other columns, is at most |L_i,rest| |z_rest| (Cauchy–Schwarz), and
/// is summed only for the points whose bound may reach the sample's best ([`sample_best`]): a
/// few of the hundreds, since the pivots' columns take the most variance first.
pub(super) fn joint_argmax_frequencies(
    gp: &Gp,
    outputs: &Outputs,
    column: usize,
    w: &Whitened,
    z: &DMatrix<f64>,
) -> Result<Vec<f64>, GpError> {
    let (l, offsets) = sample_factor(gp, outputs, column, w)?;
    let r = l.ncols().min(z.nrows());
    let (m, s) = (l.nrows(), z.ncols());
    let lead = LEADING.min(r);
    // Each point's rest of its row of L, row-major, and its norm; each sample's rest of z.
    let width = r - lead;
    let mut rest = vec![0.0; m * width];
    for (j, col) in l.column_iter().enumerate().take(r).skip(lead) {
        for (i, v) in col.iter().enumerate() {
            rest[i * width + j - lead] = *v;
        }
    }
    let rho: Vec<f64> = (0..m)
        .map(|i| norm(&rest[i * width..(i + 1) * width]))
        .collect();
    let head = head_of(width);
    let tail_rho: Vec<f64> = (0..m)
        .map(|i| norm(&rest[i * width + head..(i + 1) * width]))
        .collect();
    let rests = Rests {
        rows: &rest,
        rho: &rho,
        head,
        tail_rho: &tail_rho,
    };
    let mut counts = vec![0usize; m];
    let mut done = 0;
    let stride = z.nrows();
    by_sample_blocks(&l, z, lead, |p| {
        let zs = &z.as_slice()[done * stride..(done + p.ncols()) * stride];
        let z_rest = RestOfZ {
            columns: zs,
            stride,
            from: lead,
        };
        count_bests(p.as_slice(), &offsets, rests, z_rest, &mut counts);
        done += p.ncols();
    });
    Ok(counts.iter().map(|&c| c as f64 / s.max(1) as f64).collect())
}

/// Pivots whose columns make every point's leading sum in [`joint_argmax_frequencies`].
const LEADING: usize = 32;

/// The points' rests: their rows of L past the leading pivots (row-major, a row per point), each
/// row's norm, and each row's norm past its first `head` entries.
#[derive(Clone, Copy)]
struct Rests<'a> {
    rows: &'a [f64],
    rho: &'a [f64],
    head: usize,
    tail_rho: &'a [f64],
}

/// Entries of a rest of `width` summed before its bound is tightened ([`sample_best`]): about
/// half of them, at most 48, in whole eights (where the running sums of [`dot`] stand between
/// two of its steps); 0 below 16.
fn head_of(width: usize) -> usize {
    (width / 2).min(48) / 8 * 8
}

/// The Euclidean norm.
#[inline(always)]
fn norm(x: &[f64]) -> f64 {
    dot(x, x).sqrt()
}

/// The samples' normals past the leading pivots, read in place: sample c's are
/// `columns[c * stride + from..]`, as many as a point's rest.
#[derive(Clone, Copy)]
struct RestOfZ<'a> {
    columns: &'a [f64],
    stride: usize,
    from: usize,
}

/// Adds to `counts` the point holding each sample's largest value ([`sample_best`]): the samples'
/// leading sums are the columns of `lead` (points × samples, column-major), their rests of z in
/// `z_rest`.
fn count_bests(
    lead: &[f64],
    offsets: &[f64],
    rests: Rests<'_>,
    z_rest: RestOfZ<'_>,
    counts: &mut [usize],
) {
    #[cfg(target_arch = "x86_64")]
    if crate::gp::simd::avx2() {
        // SAFETY: AVX2 is all `count_bests_in_avx2` needs of the CPU, and `simd::avx2` found it.
        unsafe { count_bests_in_avx2(lead, offsets, rests, z_rest, counts) };
        return;
    }
    count_bests_body::<Baseline>(lead, offsets, rests, z_rest, counts);
}

/// [`count_bests`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn count_bests_in_avx2(
    lead: &[f64],
    offsets: &[f64],
    rests: Rests<'_>,
    z_rest: RestOfZ<'_>,
    counts: &mut [usize],
) {
    count_bests_body::<Avx2>(lead, offsets, rests, z_rest, counts);
}

#[inline(always)]
fn count_bests_body<I: Isa>(
    lead: &[f64],
    offsets: &[f64],
    rests: Rests<'_>,
    z_rest: RestOfZ<'_>,
    counts: &mut [usize],
) {
    let m = offsets.len();
    if m == 0 {
        return;
    }
    let width = rests.rows.len() / m;
    let (mut bound, mut near) = (vec![0.0; m], Vec::with_capacity(m));
    for (c, col) in lead.chunks_exact(m).enumerate() {
        let at = c * z_rest.stride + z_rest.from;
        let zs = &z_rest.columns[at..at + width];
        counts[sample_best::<I>(col, offsets, rests, zs, (&mut bound, &mut near))] += 1;
    }
}

/// The point holding one sample's largest value (the lowest among ties): point i's value is
/// (`lead[i]` + rest_i · `z_rest`) + `offsets[i]`, the rests in `rests`. A point whose bound
/// `lead[i] + offsets[i] + rho[i] |z_rest|` is below the best lower bound by a margin far above
/// the rounding of the values and bounds is not the largest, and its rest is not summed. Of the
/// others, the one with the largest bound is summed first; the rest four side by side, their
/// sums over the rests' heads first and finished only if one of the four may still pass the
/// best so far (by its head's sum and |tail| |z_tail|, Cauchy–Schwarz, with the same margin).
/// A finished sum is the one [`dot`] makes, the running sums continued where they stood.
/// `scratch`: room for the bounds and the indices of the points that reach the floor.
#[inline(always)]
fn sample_best<I: Isa>(
    lead: &[f64],
    offsets: &[f64],
    rests: Rests<'_>,
    z_rest: &[f64],
    (bound, near): (&mut [f64], &mut Vec<usize>),
) -> usize {
    let head = rests.head;
    let (z_head, z_tail) = (
        I::dot(&z_rest[..head], &z_rest[..head]),
        I::dot(&z_rest[head..], &z_rest[head..]),
    );
    // Rounded as computed, far inside the margin below.
    let (zeta, zeta_tail) = ((z_head + z_tail).sqrt(), z_tail.sqrt());
    let (lower, scale) = I::bounds(lead, offsets, rests.rho, zeta, bound);
    let slack = 1e-10 * scale;
    I::at_least(bound, lower - slack, near);
    let width = z_rest.len();
    let row = |i: usize| &rests.rows[i * width..(i + 1) * width];
    let value = |i: usize, sum: f64| (lead[i] + sum) + offsets[i];
    // The point of the largest bound (the first of ties) first, as a mark to beat.
    let Some(first) = near
        .iter()
        .copied()
        .reduce(|a, b| if bound[b] > bound[a] { b } else { a })
    else {
        return 0;
    };
    let mut best = match value(first, I::dot(row(first), z_rest)) {
        v if v.is_nan() => (0, f64::NEG_INFINITY),
        v => (first, v),
    };
    near.retain(|&i| i != first);
    for four in near.chunks(4) {
        // A short last four repeats its last point (its sums not read).
        let at = |t: usize| four[t.min(four.len() - 1)];
        let rows = [row(at(0)), row(at(1)), row(at(2)), row(at(3))];
        let mut acc = [[0.0; 8]; 4];
        I::run_sums(&mut acc, rows, z_rest, 0, head);
        let may_pass = four.iter().zip(&acc).any(|(&i, a)| {
            let head_sum: f64 = a.iter().sum();
            value(i, head_sum) + rests.tail_rho[i] * zeta_tail >= best.1 - slack
        });
        if !may_pass {
            continue;
        }
        I::run_sums(&mut acc, rows, z_rest, head, width / 8 * 8);
        for (&i, sum) in four.iter().zip(finish_sums(&acc, rows, z_rest)) {
            let v = value(i, sum);
            // Above, or level with it and earlier (a NaN never wins).
            if v >= best.1 && (v > best.1 || i < best.0) {
                best = (i, v);
            }
        }
    }
    best.0
}

/// [`dots4`]'s end: each row's running sums added in pairs, then the entries past the whole
/// eights one at a time.
#[inline(always)]
fn finish_sums(acc: &[[f64; 8]; 4], xs: [&[f64]; 4], y: &[f64]) -> [f64; 4] {
    let whole = y.len() / 8 * 8;
    let mut out = [0.0; 4];
    for ((o, a), x) in out.iter_mut().zip(acc).zip(&xs) {
        let mut sum = ((a[0] + a[4]) + (a[1] + a[5])) + ((a[2] + a[6]) + (a[3] + a[7]));
        for (p, q) in x[whole..].iter().zip(&y[whole..]) {
            sum += p * q;
        }
        *o = sum;
    }
    out
}

/// [`dot`] of each of four rows with `y`, bit for bit, the four side by side (the running sums'
/// chains overlap).
#[cfg(test)]
fn dots4(xs: [&[f64]; 4], y: &[f64]) -> [f64; 4] {
    let n = y.len();
    let xs = xs.map(|x| &x[..n]);
    let mut acc = [[0.0; 8]; 4];
    super::dots::run_sums(&mut acc, xs, y, 0, n / 8 * 8);
    finish_sums(&acc, xs, y)
}

/// L Z over the first `lead` columns of L and rows of Z, a block of [`SAMPLE_BLOCK`] columns at
/// a time, in order, each handed to `each`: every entry the same sum as in nalgebra's whole
/// product (a last block of at most 5 columns, which nalgebra would multiply another way, joins
/// the one before it), by [`fused::product`] from L and Z in place.
fn by_sample_blocks(
    l: &DMatrix<f64>,
    z: &DMatrix<f64>,
    lead: usize,
    mut each: impl FnMut(&DMatrix<f64>),
) {
    let (m, stride, s) = (l.nrows(), z.nrows(), z.ncols());
    assert!(
        lead <= l.ncols() && lead <= stride,
        "L and Z have the leading pivots"
    );
    let mut start = 0;
    while start < s {
        let mut width = SAMPLE_BLOCK.min(s - start);
        if s - start - width <= 5 {
            width = s - start;
        }
        each(&fused::product(Operands {
            a: &l.as_slice()[..m * lead],
            m,
            k: lead,
            b: &z.as_slice()[start * stride..],
            ldb: stride,
            n: width,
        }));
        start += width;
    }
}

/// Samples a block of [`joint_argmax_frequencies`] makes the leading sums of at once (200
/// points × 256 samples: 400 kB).
const SAMPLE_BLOCK: usize = 256;

/// Adds `offsets[i]` to every entry of row i, column by column (the matrix is column-major: a
/// row at a time strides through memory).
pub(super) fn add_to_rows(f: &mut DMatrix<f64>, offsets: &[f64]) {
    for mut col in f.column_iter_mut() {
        for (v, o) in col.iter_mut().zip(offsets) {
            *v += o;
        }
    }
}

/// `k` distinct indices drawn without replacement with probabilities proportional to `w`
/// (Efraimidis & Spirakis 2006: the k largest keys ln(U)/w). Zero weights count as e^−50.
pub fn weighted_without_replacement(w: &[f64], k: usize, rng: &mut dyn Rng) -> Vec<usize> {
    let floor = LOG_ZERO.exp();
    let mut keys: Vec<(f64, usize)> = w
        .iter()
        .enumerate()
        .map(|(i, &wi)| {
            let u: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
            (u.ln() / wi.max(floor), i)
        })
        .collect();
    keys.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    keys.into_iter().take(k).map(|(_, i)| i).collect()
}

#[cfg(test)]
mod tests;
