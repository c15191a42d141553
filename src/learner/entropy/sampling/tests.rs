//! The proposal's tests: the pivoted factor against a row-at-a-time reference, the dots of four
//! rows against one row's, and the bounded counts against the counts of every value in full.

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{argmax_frequencies, joint_argmax_frequencies, joint_samples, normals};
use crate::gp::{Gp, GpSpec, InputScaling, PriorMean, Profile, Stationary};

/// The pivoted Cholesky factor as first written, a row of L at a time (the reference the
/// factor is held to): L (m × r) with L Lᵀ = A up to a residual whose largest diagonal entry
/// is below `tol`.
fn reference_pivoted_cholesky(a: &DMatrix<f64>, tol: f64) -> DMatrix<f64> {
    let m = a.nrows();
    let mut d: Vec<f64> = a.diagonal().iter().copied().collect();
    let mut perm: Vec<usize> = (0..m).collect();
    // Row-major rows of L, grown one column per step.
    let mut rows: Vec<Vec<f64>> = vec![Vec::new(); m];
    let mut r = 0;
    while r < m {
        let (k, dmax) = (r..m)
            .map(|k| (k, d[perm[k]]))
            .fold(
                (r, f64::NEG_INFINITY),
                |acc, x| if x.1 > acc.1 { x } else { acc },
            );
        if dmax <= tol {
            break;
        }
        perm.swap(r, k);
        let p = perm[r];
        let lpp = dmax.sqrt();
        let lp = rows[p].clone();
        rows[p].push(lpp);
        d[p] = 0.0;
        for &q in &perm[r + 1..] {
            let s: f64 = a[(q, p)] - rows[q].iter().zip(&lp).map(|(x, y)| x * y).sum::<f64>();
            let v = s / lpp;
            rows[q].push(v);
            d[q] -= v * v;
        }
        for &q in &perm[..r] {
            rows[q].push(0.0);
        }
        r += 1;
    }
    DMatrix::from_fn(m, r, |i, j| rows[i][j])
}

/// The factor is the reference's bit for bit, in either instruction set, for covariances of
/// full rank and of low rank (points on a line, repeated points), at tolerances that stop it
/// early and that take every pivot (summing the columns in another order fails it).
#[test]
fn pivoted_factors_equal_the_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let kernel = |x: &[f64], y: &[f64]| -> f64 {
        (-x.iter().zip(y).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / 0.3).exp()
    };
    for case in 0..24 {
        let m = 1 + case * 7 % 60;
        let mut pts: Vec<Vec<f64>> = (0..m)
            .map(|_| (0..2).map(|_| rng.random::<f64>()).collect())
            .collect();
        if case % 3 == 1 {
            for p in &mut pts {
                p[1] = p[0];
            }
        }
        if case % 3 == 2 && m > 2 {
            pts[m - 1] = pts[0].clone();
        }
        let a = DMatrix::from_fn(m, m, |i, j| kernel(&pts[i], &pts[j]));
        for tol in [1e-10, 1e-3, 0.0] {
            let want = reference_pivoted_cholesky(&a, tol);
            let got = super::pivoted_cholesky(&a, tol);
            let base = crate::gp::simd::baseline(|| super::pivoted_cholesky(&a, tol));
            let bits = |l: &DMatrix<f64>| l.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(got.shape(), want.shape(), "case {case}, tol {tol}");
            assert_eq!(bits(&got), bits(&want), "case {case}, tol {tol}");
            assert_eq!(bits(&base), bits(&want), "case {case}, tol {tol}, baseline");
        }
    }
}

/// Four rows' dots side by side are each row's [`super::dot`] bit for bit, at lengths around
/// the eights (adding the running sums in another order fails it).
#[test]
fn four_dots_are_each_rows_dot() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for n in 0..70 {
        let mut row = || {
            (0..n)
                .map(|_| rng.random::<f64>() - 0.5)
                .collect::<Vec<f64>>()
        };
        let (x, y) = ([row(), row(), row(), row()], row());
        let got = super::dots4([&x[0], &x[1], &x[2], &x[3]], &y);
        for (g, x) in got.iter().zip(&x) {
            assert_eq!(g.to_bits(), super::dot(x, &y).to_bits(), "length {n}");
        }
    }
}

/// The count with the rests bounded equals the count of every value made in full, to the bit,
/// for sample counts around the block's width and the small-matrix cut (a last block of ≤ 5
/// columns would be multiplied another way, and its rounding with it); and the count of the
/// plain product μ + L Z, which rounds otherwise but has no near-tie here. A bound without
/// the rest's Cauchy–Schwarz term, or a margin that cuts into the values, fails it.
#[test]
fn bounded_counts_equal_the_counts_of_every_value() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let spec = GpSpec {
        kernel: Stationary::new(Profile::SquaredExp, vec![0.3, 0.5], 1.0),
        noise_sd: 0.1,
        mean: PriorMean::Zero,
        scaling: InputScaling::identity(2),
    };
    let x: Vec<f64> = (0..40).map(|_| rng.random::<f64>()).collect();
    let y = DMatrix::from_fn(20, 1, |i, _| (3.0 * x[2 * i]).sin() + x[2 * i + 1]);
    let gp = Gp::new(spec, &x, y).unwrap_or_else(|e| panic!("{e}"));
    let points: Vec<f64> = (0..2 * 200).map(|_| rng.random::<f64>()).collect();
    let w = gp.whiten(&points).unwrap_or_else(|e| panic!("{e}"));
    let outputs = gp.outputs_ref();
    let (l, offsets) = super::sample_factor(&gp, outputs, 0, &w).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        l.ncols() > super::LEADING + 20,
        "rank {}: the rests are bounded",
        l.ncols()
    );
    for samples in [1, 5, 6, 255, 256, 257, 261, 262, 517, 1_000] {
        let z = normals(200, samples, &mut rng);
        let every = joint_samples(&gp, outputs, 0, &w, &z).unwrap_or_else(|e| panic!("{e}"));
        let want = argmax_frequencies(&every);
        let got =
            joint_argmax_frequencies(&gp, outputs, 0, &w, &z).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            got.iter().map(|p| p.to_bits()).collect::<Vec<_>>(),
            want.iter().map(|p| p.to_bits()).collect::<Vec<_>>(),
            "{samples} samples"
        );
        let baseline = crate::gp::simd::baseline(|| {
            joint_argmax_frequencies(&gp, outputs, 0, &w, &z).unwrap_or_else(|e| panic!("{e}"))
        });
        assert_eq!(baseline, got, "{samples} samples, baseline");
        let mut plain = &l * z.rows(0, l.ncols());
        super::add_to_rows(&mut plain, &offsets);
        assert_eq!(
            argmax_frequencies(&plain),
            want,
            "{samples} samples, plain product"
        );
        // The blocks' entries, on a factor of rank 150 of random entries.
        let l = normals(200, 150, &mut rng);
        let whole_lz = &l * z.rows(0, 150);
        let mut blocks = Vec::new();
        super::by_sample_blocks(&l, &z, 150, |b| {
            blocks.extend(b.iter().map(|v| v.to_bits()))
        });
        assert_eq!(
            blocks,
            whole_lz.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            "{samples} samples: the blocks' entries"
        );
        // Not a degenerate case where one point wins every sample.
        assert!(samples < 6 || want.iter().filter(|&&p| p > 0.0).count() > 1);
    }
}
