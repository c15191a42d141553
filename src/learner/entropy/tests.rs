//! The loss held to the argmax counts of the fantasy-updated samples themselves, and the rival
//! filter and winners to every line's value.

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::sampling::first_argmax;
use super::scan::{Leader, Panels, project, scan};
use super::{EntropySearch, EsSpec};
use crate::gp::{Gp, GpSpec, InputScaling, PriorMean, Profile, Stationary};
use crate::learner::optimise::{Search, SearchBox};

/// The reference winner at shift x: the leader `w0` if it holds the largest `f + g * x`, else
/// the lowest row that does.
fn reference_winner(f: &[f64], g: &[f64], w0: usize, x: f64) -> usize {
    let v: Vec<f64> = f.iter().zip(g).map(|(f, g)| f + g * x).collect();
    let top = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if v[w0] >= top {
        w0
    } else {
        first_argmax(v.len(), |i| v[i])
    }
}

/// What the loss computes for one sample: its winner at each shift, from [`scan`] of that sample
/// alone (the shifts as fantasies from a base of 0, so each shift as given), read off its counts.
fn winners(f: &[f64], g: &[f64], xs: &[f64]) -> Vec<usize> {
    let r = f.len();
    let lead = Leader::of(f);
    let w0 = usize::from(lead.row);
    let (mut counts, mut stay) = (vec![0; r * xs.len()], vec![0; r]);
    scan(f, &[lead], g, &[0.0], xs, &mut counts, &mut stay);
    if stay[w0] == 1 {
        assert!(counts.iter().all(|&c| c == 0));
        return vec![w0; xs.len()];
    }
    counts
        .chunks_exact(r)
        .map(|row| {
            assert_eq!(row.iter().sum::<usize>(), 1);
            row.iter().position(|&c| c == 1).expect("a winner")
        })
        .collect()
}

/// Random lines (continuous, and small integers with exact ties and crossings exactly at a
/// shift), 1 to 70 of them (the lanes' remainders), 1 to 14 shifts (a pass of twelve and more):
/// the winners of the scan are every line's argmax, in the AVX2 and the baseline copies alike.
/// Dropping either end of the rival test, or ties going to the later line, fails it.
#[test]
fn rivals_and_winners_give_the_argmax_of_every_line() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut changed = 0;
    for case in 0..4_000 {
        let r = 1 + case % 70;
        let jn = 1 + case % 14;
        let integer = case % 2 == 0;
        let draw = |rng: &mut ChaCha8Rng, scale: f64| -> f64 {
            if integer {
                f64::from(rng.random_range(-4..=4_i32))
            } else {
                scale * (rng.random::<f64>() - 0.5)
            }
        };
        let f: Vec<f64> = (0..r).map(|_| draw(&mut rng, 2.0)).collect();
        let g: Vec<f64> = (0..r).map(|_| draw(&mut rng, 1.0)).collect();
        let mut xs: Vec<f64> = (0..jn).map(|_| draw(&mut rng, 6.0)).collect();
        xs.sort_by(f64::total_cmp);
        let w0 = first_argmax(r, |i| f[i]);
        let want: Vec<usize> = xs
            .iter()
            .map(|&x| reference_winner(&f, &g, w0, x))
            .collect();
        changed += want.iter().filter(|&&w| w != w0).count();
        assert_eq!(
            winners(&f, &g, &xs),
            want,
            "case {case}: f {f:?} g {g:?} x {xs:?}"
        );
        let baseline = crate::gp::simd::baseline(|| winners(&f, &g, &xs));
        assert_eq!(baseline, want, "case {case}, baseline");
    }
    // Not a degenerate test in which the leader always stays.
    assert!(changed > 10_000, "{changed}");
}

/// Each sample's a · z_s for a run of samples at once equals nalgebra's dot of a with Z's
/// column, bit for bit, for 1 to 70 representers and 1 to 13 samples (the eights' and fours'
/// remainders), every run of them, in both instruction sets. Summing in another order (one
/// running sum, or the pairs added in another order), reading the run from its first sample but
/// not from `from`, or stepping from panel to panel by a's length and not Z's (Z has up to two
/// representers more than a) fails it.
#[test]
fn projections_are_nalgebras_dots() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for case in 0..700 {
        let (r, s) = (1 + case % 70, 1 + case % 13);
        let a = nalgebra::DVector::from_fn(r, |_, _| rng.random::<f64>() - 0.5);
        let z = DMatrix::from_fn(r, s, |_, _| rng.random::<f64>() * 4.0 - 2.0);
        let want: Vec<u64> = z.column_iter().map(|c| a.dot(&c).to_bits()).collect();
        // Z with more representers than a: a reads the first of them.
        let extra = DMatrix::from_fn(case % 3, s, |_, _| rng.random::<f64>());
        let panels = Panels::new(&DMatrix::from_fn(r + case % 3, s, |i, c| {
            if i < r { z[(i, c)] } else { extra[(i - r, c)] }
        }));
        for baseline in [false, true] {
            for from in 0..s {
                for to in from + 1..=s {
                    let mut got = vec![0.0; to - from];
                    let mut run = || project(a.as_slice(), &panels, from, &mut got);
                    if baseline {
                        crate::gp::simd::baseline(run);
                    } else {
                        run();
                    }
                    let got: Vec<u64> = got.iter().map(|v| v.to_bits()).collect();
                    assert_eq!(got, want[from..to], "{r} × {s} [{from}, {to}), {baseline}");
                }
            }
        }
    }
}

/// A zero-mean SE GP over θ with a few shots.
fn toy_gp() -> Gp {
    let spec = GpSpec {
        kernel: Stationary::new(Profile::SquaredExp, vec![0.3, 0.6, 0.6], 1.0),
        noise_sd: 0.05,
        mean: PriorMean::Zero,
        scaling: InputScaling::identity(3),
    };
    let x = [
        0.1, 0.1, 0.1, 0.2, 0.3, 0.1, 0.1, 0.4, 0.3, 0.3, 0.2, 0.4, 0.8, 1.5, 1.5, 0.05, 0.2, 0.6,
    ];
    let y = DMatrix::from_column_slice(6, 1, &[-1.5, -1.0, -1.2, 0.3, -0.9, -1.1]);
    Gp::new(spec, &x, y).unwrap_or_else(|e| panic!("{e}"))
}

/// The loss of a query, bit for bit, against its definition: per fantasy, the argmax counts of
/// the samples after the pathwise update F + g δ (every representer's value, the leader first
/// among ties, then the lowest row), their entropy less the context's, the mean over fantasies.
/// Under both fantasy draws; queries on the data, among the representers and far out.
#[test]
fn the_loss_is_the_entropy_of_the_updated_samples_argmax() {
    let gp = toy_gp();
    let theta = SearchBox {
        lo: vec![0.0; 3],
        hi: vec![1.0, 2.0, 2.0],
        periodic: vec![false; 3],
    };
    let mut moved = 0;
    for with_noise in [false, true] {
        let spec = EsSpec {
            pool: 2_000,
            keep: 0.2,
            preselect: 60,
            preselect_samples: 1_000,
            // A multiple of four and eight less four, and one past it (the lanes' remainders).
            representers: if with_noise { 13 } else { 12 },
            samples: 1_501,
            fantasies: 10,
            fantasy_with_noise: with_noise,
            contexts: 1,
            nearest: None,
            search: Search::RandomBudget {
                first: 10,
                refine: 10,
            },
        };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let outputs = gp.outputs_ref().clone();
        let es = EntropySearch::new(&gp, outputs, &[(vec![], 0)], &theta, spec, &mut rng)
            .unwrap_or_else(|e| panic!("{e}"));
        let b = &es.contexts[0];
        let (r, s_n) = b.f.shape();
        let mut queries: Vec<Vec<f64>> = (0..r)
            .map(|k| b.points[3 * k..3 * k + 3].to_vec())
            .collect();
        queries.extend([
            vec![0.1, 0.1, 0.1],
            vec![0.5, 1.0, 1.0],
            vec![0.5, 1.0, 60.0],
        ]);
        let z = es.z.rows(0, r);
        // The definition for the query of column j of a batch (its latent variances, its
        // cross-covariances with the representers and W c as the batch made them).
        let mut reference = |s2: &[f64], cc: &DMatrix<f64>, a: &DMatrix<f64>, j: usize| -> f64 {
            let Some(u) = es.update(s2[j], cc.column(j).as_slice(), a.column(j).norm_squared())
            else {
                return 0.0;
            };
            let mut total = 0.0;
            for zj in &es.fantasy_z {
                let mut counts = vec![0usize; r];
                for s in 0..s_n {
                    let base = u.observed(a.column(j).dot(&z.column(s)), es.xi[s], es.eta[s]);
                    let delta = zj * u.sd_f - base;
                    let col: Vec<f64> = (0..r).map(|i| b.f[(i, s)]).collect();
                    let w0 = first_argmax(r, |i| col[i]);
                    let w = reference_winner(&col, &u.g, w0, delta);
                    moved += usize::from(w != w0);
                    counts[w] += 1;
                }
                total += es.count_entropy(&counts, &b.log_u) - b.entropy;
            }
            total / es.fantasy_z.len() as f64
        };
        let terms = |q: &[f64]| {
            let wq = gp.whiten(q).unwrap_or_else(|e| panic!("{e}"));
            let cc = gp.cross_cov(&b.whitened, &wq);
            let a = &b.w * &cc;
            (gp.var_whitened(&wq), cc, a)
        };
        for q in &queries {
            let (s2, cc, a) = terms(q);
            let want = reference(&s2, &cc, &a, 0);
            let got = es.loss(q).unwrap_or_else(|e| panic!("{e}"))[0];
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "query {q:?}: {got} vs {want}"
            );
            let baseline = crate::gp::simd::baseline(|| es.loss(q));
            assert_eq!(
                baseline.unwrap_or_else(|e| panic!("{e}"))[0].to_bits(),
                want.to_bits(),
                "query {q:?}, baseline"
            );
        }
        // All the queries in one batch, each block of samples scanned for every query in turn:
        // each query's loss is still its own definition's.
        let batch = queries.concat();
        let (s2, cc, a) = terms(&batch);
        let got = es.loss(&batch).unwrap_or_else(|e| panic!("{e}"));
        for (j, q) in queries.iter().enumerate() {
            let want = reference(&s2, &cc, &a, j);
            assert_eq!(got[j].to_bits(), want.to_bits(), "query {q:?} in the batch");
        }
    }
    // The fantasies move the argmax of many samples: the rivals are exercised.
    assert!(moved > 5_000, "{moved}");
}
