//! Fast paths of the GP that stand in for plain ones and must equal them in every bit, so that a
//! search using them finds the same points:
//! - K(X, X) grown with the training set ([`Gp::grow_self_cross`]) equals [`Gp::cross_raw`] at
//!   the training inputs, and the means taken from it ([`Gp::means_at_training`]) those of
//!   [`Gp::means_of`] there;
//! - [`product`] equals nalgebra's `a * b` for every shape, the few-row ones it computes itself
//!   and the ones it leaves to nalgebra's blocked kernel;
//! - means and variances from one kernel matrix, and the kept predictions and their gradients,
//!   equal `predict`'s and the fresh ones;
//! - the means with gradients of many points equal each point's alone (and the full prediction's
//!   to rounding);
//! - every one of these gives the same bits in the baseline instructions as in AVX2's vectors
//!   ([`simd`]), which a machine with AVX2 takes.

use std::f64::consts::TAU;

use fcps::gp::product::product;
use fcps::gp::simd;
use fcps::gp::{Gp, GpSpec, InputScaling, PriorMean, Profile, Stationary};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::gp::{gp, outputs, random_points};

pub(crate) fn spec(profile: Profile, length_scales: Vec<f64>) -> GpSpec {
    GpSpec {
        kernel: Stationary::new(profile, length_scales, 1.3).with_period(1, TAU),
        noise_sd: 0.07,
        mean: PriorMean::OutputMean,
        scaling: InputScaling {
            offset: vec![0.1, 0.0, -0.3],
            scale: vec![1.5, 2.0, 0.9],
        },
    }
}

pub(crate) fn bits(m: &DMatrix<f64>) -> Vec<u64> {
    m.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn grown_training_kernel_equals_the_cross_covariance_at_the_training_inputs() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let point = |rng: &mut ChaCha8Rng| -> Vec<f64> {
        (0..3).map(|_| rng.random_range(-3.0..7.0)).collect()
    };
    for profile in [Profile::SquaredExp, Profile::Matern52] {
        let x: Vec<f64> = (0..40).flat_map(|_| point(&mut rng)).collect();
        let y = DMatrix::from_fn(40, 2, |_, _| rng.random_range(-2.0..1.0));
        let mut model =
            Gp::new(spec(profile, vec![0.8, 1.1, 0.6]), &x, y).unwrap_or_else(|e| panic!("{e}"));
        let mut raw = x.clone();
        let whole = model
            .grow_self_cross(&DMatrix::zeros(0, 0))
            .unwrap_or_else(|e| panic!("{e}"));
        let fresh = model.cross_raw(&raw).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(bits(&whole), bits(&fresh), "{profile:?}, from nothing");
        // Grown one append at a time, it stays the fresh matrix.
        let mut kept = whole;
        for k in 0..15 {
            let p = point(&mut rng);
            model
                .append(&p, &[rng.random_range(-2.0..1.0), 0.5])
                .unwrap_or_else(|e| panic!("{e}"));
            raw.extend(&p);
            kept = model
                .grow_self_cross(&kept)
                .unwrap_or_else(|e| panic!("{e}"));
            let fresh = model.cross_raw(&raw).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(bits(&kept), bits(&fresh), "{profile:?}, append {k}");
        }
        // Means at training points picked by index (repeats and any order), and at all of them
        // in order (read in place).
        let every: Vec<usize> = (0..model.len()).collect();
        for cols in [&[54, 0, 17, 17, 3][..], &every[..], &[][..]] {
            let got = model
                .means_at_training(&kept, cols)
                .unwrap_or_else(|e| panic!("{e}"));
            let at: Vec<f64> = cols
                .iter()
                .flat_map(|&c| raw[3 * c..3 * c + 3].iter().copied())
                .collect();
            let want = model
                .means_of(&model.cross_raw(&at).unwrap_or_else(|e| panic!("{e}")))
                .unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(
                bits(&got),
                bits(&want),
                "{profile:?}, means at {} training points",
                cols.len()
            );
        }
        // Under other hyperparameters the kept matrix is another one: what it holds depends on
        // the spec, and the learner recomputes it after a refit.
        let other = Gp::new(
            spec(profile, vec![0.5, 0.9, 1.4]),
            &raw,
            model.outputs().clone(),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let other_fresh = other.cross_raw(&raw).unwrap_or_else(|e| panic!("{e}"));
        assert_ne!(bits(&kept), bits(&other_fresh));
        // Shapes it cannot use are errors: not square, larger than the training set, an index
        // past it, a kept matrix of another size.
        let n = model.len();
        assert!(model.grow_self_cross(&DMatrix::zeros(3, 4)).is_err());
        assert!(
            model
                .grow_self_cross(&DMatrix::zeros(n + 1, n + 1))
                .is_err()
        );
        assert!(model.means_at_training(&kept, &[n]).is_err());
        let small = kept.view((0, 0), (n - 1, n - 1)).into_owned();
        assert!(model.means_at_training(&small, &[0]).is_err());
    }
}

#[test]
fn few_row_products_equal_nalgebras_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    // Values of mixed sign and size, exact zeros among them (a product of −0 and a sum of
    // opposite terms show where the first term is not added to a zero).
    let value = |rng: &mut ChaCha8Rng| -> f64 {
        match rng.random_range(0..10) {
            0 => 0.0,
            1 => -0.0,
            _ => rng.random_range(-3.0..3.0) * 10f64.powi(rng.random_range(-6..6)),
        }
    };
    let mut shapes = Vec::new();
    for t in [0, 1, 2, 3, 5, 6, 9] {
        for n in [0, 1, 2, 4, 5, 6, 37, 400] {
            for m in [0, 1, 3, 4, 5, 6, 7, 9, 130] {
                shapes.push((t, n, m));
            }
        }
    }
    for (t, n, m) in shapes {
        let a = DMatrix::from_fn(t, n, |_, _| value(&mut rng));
        let b = DMatrix::from_fn(n, m, |_, _| value(&mut rng));
        let fast = bits(&product(&a, &b));
        assert_eq!(fast, bits(&(&a * &b)), "{t} x {n} x {m}");
        let base = simd::baseline(|| bits(&product(&a, &b)));
        assert_eq!(fast, base, "{t} x {n} x {m}, baseline instructions");
    }
    // A sum whose order matters: reordered, these terms round to another value, so a product
    // that summed them in another order would differ here.
    let a = DMatrix::from_row_slice(1, 4, &[1.0, 1e16, -1e16, 1.0]);
    let b = DMatrix::from_column_slice(4, 1, &[1.0, 1.0, 1.0, 1.0]);
    assert_eq!(product(&a, &b)[(0, 0)], 1.0);
    assert_eq!((&a * &b)[(0, 0)], 1.0);
}

/// The four-partial-sum dot product the triangular products have always summed with.
fn dot4(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

#[test]
fn triangular_products_with_few_vectors_sum_as_one_vector_at_a_time() {
    // W·B and C·W for up to five vectors read W once for all of them; each output must still be
    // the sum of one vector alone: W·b by axpy down W's columns in order, c·W by the
    // four-partial-sum dot of c's tail with W's column.
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    // n around the four columns a pass takes (the triangle, the last columns alone) and a
    // column's chunks of four.
    for n in [1, 2, 3, 4, 5, 7, 8, 9, 11, 61, 64, 130] {
        let x: Vec<f64> = (0..3 * n).map(|_| rng.random_range(-2.0..2.0)).collect();
        let k = fcps::gp::model::gram(
            &Stationary::new(Profile::Matern52, vec![0.7, 0.9, 1.2], 1.1),
            &x,
            3,
            0.01,
        );
        let f = fcps::gp::factor::Factor::new(&k).unwrap_or_else(|e| panic!("{e}"));
        let w = f.w();
        for m in 0..=5 {
            let b = DMatrix::from_fn(n, m, |_, _| rng.random_range(-1.0..1.0));
            let mut reference = DMatrix::zeros(n, m);
            for c in 0..m {
                let mut col = reference.column_mut(c);
                for j in 0..n {
                    col.rows_mut(j, n - j)
                        .axpy(b[(j, c)], &w.column(j).rows(j, n - j), 1.0);
                }
            }
            assert_eq!(bits(&f.w_mul(&b)), bits(&reference), "W·B, n {n}, m {m}");
            let base = simd::baseline(|| bits(&f.w_mul(&b)));
            assert_eq!(
                base,
                bits(&reference),
                "W·B, n {n}, m {m}, baseline instructions"
            );
            let c = DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0));
            let reference = DMatrix::from_fn(m, n, |r, j| {
                let cr: Vec<f64> = (j..n).map(|i| c[(r, i)]).collect();
                let wj: Vec<f64> = (j..n).map(|i| w[(i, j)]).collect();
                dot4(&cr, &wj)
            });
            assert_eq!(bits(&f.mul_w(&c)), bits(&reference), "C·W, n {n}, m {m}");
            let base = simd::baseline(|| bits(&f.mul_w(&c)));
            assert_eq!(
                base,
                bits(&reference),
                "C·W, n {n}, m {m}, baseline instructions"
            );
        }
    }
}

/// The outcome learner's screen scores means at many points from one kernel matrix and variances
/// at a subset of its columns; both must be `predict`'s values exactly (the search's choices were
/// made from `predict` before), for any subset of more than five columns, in any order.
#[test]
fn means_and_variances_from_one_kernel_matrix_equal_predict_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (n, t, m) = (120, 2, 90);
    let x = random_points(&mut rng, n, 3, -3.0, 3.0);
    let model = gp(
        crate::gp::spec(Profile::SquaredExp, PriorMean::OutputMean),
        &x,
        outputs(&mut rng, n, t),
    );
    let cands = random_points(&mut rng, m, 3, -3.5, 3.5);
    let kt = model.cross_raw(&cands).unwrap_or_else(|e| panic!("{e}"));
    let means = model.means_of(&kt).unwrap_or_else(|e| panic!("{e}"));
    let cols: Vec<usize> = (0..m).filter(|j| j % 3 != 1).rev().collect();
    let vars = model
        .latent_vars_of(&kt.select_columns(&cols))
        .unwrap_or_else(|e| panic!("{e}"));
    let sub: Vec<f64> = cols
        .iter()
        .flat_map(|&j| cands[3 * j..3 * j + 3].iter().copied())
        .collect();
    let full = model.predict(&cands).unwrap_or_else(|e| panic!("{e}"));
    let of_sub = model.predict(&sub).unwrap_or_else(|e| panic!("{e}"));
    for (k, &j) in cols.iter().enumerate() {
        assert_eq!(
            vars[k].to_bits(),
            of_sub.var_latent[k].to_bits(),
            "variance {j}"
        );
        assert_eq!(
            vars[k].to_bits(),
            full.var_latent[j].to_bits(),
            "variance {j} in all"
        );
    }
    for j in 0..m {
        for c in 0..t {
            assert_eq!(
                means[(c, j)].to_bits(),
                full.mean[(c, j)].to_bits(),
                "mean {c},{j}"
            );
        }
    }
    assert!(model.latent_vars_of(&DMatrix::zeros(n - 1, 7)).is_err());
    assert!(model.means_of(&DMatrix::zeros(n + 1, 2)).is_err());
}

/// The kept mean gradient sums its dimensions side by side for 3, 4 and 5 inputs (FCPS-BO, its
/// environment contexts, BO-CPS) and one at a time beyond: every width gives the fresh gradient
/// bit for bit.
#[test]
fn kept_mean_gradients_equal_the_fresh_ones_in_three_to_six_dimensions() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let (n, t) = (70, 2);
    for d in 3..=6 {
        let spec = GpSpec {
            kernel: Stationary::new(
                Profile::SquaredExp,
                (0..d).map(|k| 0.6 + 0.2 * k as f64).collect(),
                1.3,
            )
            .with_period(1, TAU),
            noise_sd: 0.07,
            mean: PriorMean::OutputMean,
            scaling: InputScaling {
                offset: (0..d).map(|k| 0.1 * k as f64).collect(),
                scale: (0..d).map(|k| 1.0 + 0.3 * k as f64).collect(),
            },
        };
        let x = random_points(&mut rng, n, d, -3.0, 3.0);
        let model = gp(spec, &x, outputs(&mut rng, n, t));
        let out = model.outputs_ref();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for _ in 0..20 {
            let p = random_points(&mut rng, 1, d, -4.0, 4.0);
            for c in 0..t {
                let (_, kept) = model
                    .mean_kept_for(out, c, &p)
                    .unwrap_or_else(|e| panic!("{e}"));
                let (_, fresh) = model
                    .mean_with_grad_for(out, c, &p)
                    .unwrap_or_else(|e| panic!("{e}"));
                let g = model
                    .mean_grad_with(out, c, &p, &kept)
                    .unwrap_or_else(|e| panic!("{e}"));
                assert_eq!(g.len(), d);
                assert_eq!(bits(&g), bits(&fresh), "{d} inputs, output {c}");
            }
        }
    }
}

#[test]
fn kept_predictions_and_their_gradients_equal_the_fresh_ones_bit_for_bit() {
    // The polish takes the value from mean_kept_for and the gradient from mean_grad_with; the
    // searches' results stay those of mean_for and mean_with_grad_for only if both agree with
    // them in every bit (a periodic coordinate included, both profiles, every output column).
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let (n, t) = (90, 3);
    let x = random_points(&mut rng, n, 3, -3.0, 3.0);
    let y = outputs(&mut rng, n, t);
    for profile in [Profile::SquaredExp, Profile::Matern52] {
        let model = gp(
            crate::gp::spec(profile, PriorMean::OutputMean),
            &x,
            y.clone(),
        );
        let out = model.outputs_ref();
        for _ in 0..25 {
            let p = random_points(&mut rng, 1, 3, -9.0, 9.0);
            let fresh = model.mean_for(out, &p).unwrap_or_else(|e| panic!("{e}"));
            for c in 0..t {
                let (m, kept) = model
                    .mean_kept_for(out, c, &p)
                    .unwrap_or_else(|e| panic!("{e}"));
                assert_eq!(m.to_bits(), fresh[(c, 0)].to_bits(), "{profile:?} mean {c}");
                let (_, g_fresh) = model
                    .mean_with_grad_for(out, c, &p)
                    .unwrap_or_else(|e| panic!("{e}"));
                let g = model
                    .mean_grad_with(out, c, &p, &kept)
                    .unwrap_or_else(|e| panic!("{e}"));
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&g), bits(&g_fresh), "{profile:?} gradient {c}");
                // Factors from another point give another gradient: they are used.
                let q = random_points(&mut rng, 1, 3, -3.0, 3.0);
                let (_, other) = model
                    .mean_kept_for(out, c, &q)
                    .unwrap_or_else(|e| panic!("{e}"));
                let g_other = model
                    .mean_grad_with(out, c, &p, &other)
                    .unwrap_or_else(|e| panic!("{e}"));
                assert_ne!(bits(&g_other), bits(&g_fresh));
            }
        }
        // The same for the whole prediction (the variance's training search).
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for _ in 0..25 {
            let p = random_points(&mut rng, 1, 3, -9.0, 9.0);
            let fresh = model.predict_for(out, &p).unwrap_or_else(|e| panic!("{e}"));
            let (kept_p, kept) = model
                .predict_kept_for(out, &p)
                .unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(bits(kept_p.mean.as_slice()), bits(fresh.mean.as_slice()));
            assert_eq!(bits(&kept_p.var_latent), bits(&fresh.var_latent));
            let g_fresh = model
                .predict_with_grad_for(out, &p)
                .unwrap_or_else(|e| panic!("{e}"));
            let g = model
                .predict_grad_with(out, &p, &kept)
                .unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(bits(&g.mean), bits(&g_fresh.mean), "{profile:?}");
            assert_eq!(
                bits(g.mean_grad.as_slice()),
                bits(g_fresh.mean_grad.as_slice())
            );
            assert_eq!(g.var_latent.to_bits(), g_fresh.var_latent.to_bits());
            assert_eq!(bits(&g.var_grad), bits(&g_fresh.var_grad), "{profile:?}");
            let q = random_points(&mut rng, 1, 3, -3.0, 3.0);
            let (_, other) = model
                .predict_kept_for(out, &q)
                .unwrap_or_else(|e| panic!("{e}"));
            let g_other = model
                .predict_grad_with(out, &p, &other)
                .unwrap_or_else(|e| panic!("{e}"));
            assert_ne!(bits(&g_other.var_grad), bits(&g_fresh.var_grad));
        }
        assert!(model.predict_grad_with(out, &x[..3], &[1.0; 5]).is_err());
        assert!(model.mean_kept_for(out, t, &x[..3]).is_err());
        assert!(model.mean_kept_for(out, 0, &x[..6]).is_err());
        assert!(model.mean_grad_with(out, 0, &x[..3], &[1.0; 4]).is_err());
    }
}

/// The means and their gradients alone, many points at once: the full one-point prediction's to
/// rounding (for two outputs, the unrolled sums; for three, the general ones), each point's values
/// the same bit for bit whatever points are asked with it, and a ragged batch an error.
#[test]
fn means_with_gradients_alone_equal_the_full_prediction() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let x = random_points(&mut rng, 150, 3, -3.0, 3.0);
    for t in [2, 3] {
        let y = outputs(&mut rng, 150, t);
        for profile in [Profile::SquaredExp, Profile::Matern52] {
            let model = gp(
                crate::gp::spec(profile, PriorMean::OutputMean),
                &x,
                y.clone(),
            );
            let pts = random_points(&mut rng, 9, 3, -3.5, 3.5);
            let many = model
                .means_with_grad_many(model.outputs_ref(), &pts)
                .unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(many.len(), 9);
            for (j, (mean, grad)) in many.iter().enumerate() {
                let p = &pts[3 * j..3 * j + 3];
                let full = model.predict_with_grad(p).unwrap_or_else(|e| panic!("{e}"));
                let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + b.abs());
                for c in 0..t {
                    assert!(close(mean[c], full.mean[c]), "t {t}, mean {j},{c}");
                    for i in 0..3 {
                        assert!(
                            close(grad[(c, i)], full.mean_grad[(c, i)]),
                            "t {t}, grad {j},{c},{i}"
                        );
                    }
                }
                let alone = model
                    .means_with_grad_many(model.outputs_ref(), p)
                    .unwrap_or_else(|e| panic!("{e}"));
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&alone[0].0), bits(mean), "t {t}, alone {j}");
                assert_eq!(bits(alone[0].1.as_slice()), bits(grad.as_slice()));
            }
            assert!(
                model
                    .means_with_grad_many(model.outputs_ref(), &pts[..4])
                    .is_err()
            );
        }
    }
}

/// The kernel's r² and slopes, the products and the prediction with gradients are compiled for
/// AVX2 and for the baseline; a machine with AVX2 runs the former, one without the latter, and
/// every value must be the same on both (the searches' choices, and so every result file).
#[test]
fn the_avx2_copies_give_the_baselines_bits() {
    if !simd::avx2() {
        eprintln!("no AVX2 on this CPU: the baseline is the only copy that runs");
    }
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    for (profile, n) in [
        (Profile::SquaredExp, 1),
        (Profile::SquaredExp, 7),
        (Profile::Matern52, 61),
        (Profile::SquaredExp, 130),
    ] {
        let x = random_points(&mut rng, n, 3, -2.0, 2.0);
        let model = gp(
            spec(profile, vec![0.8, 1.1, 0.6]),
            &x,
            outputs(&mut rng, n, 2),
        );
        for m in [1, 2, 3, 9] {
            let xs = random_points(&mut rng, m, 3, -2.0, 2.0);
            let cross = |g: &Gp| bits(&g.cross_raw(&xs).unwrap_or_else(|e| panic!("{e}")));
            let preds = |g: &Gp| -> Vec<u64> {
                let p = g
                    .predict_with_grad_many(&xs)
                    .unwrap_or_else(|e| panic!("{e}"));
                p.iter()
                    .flat_map(|q| {
                        (q.mean.iter().chain(q.mean_grad.iter()).chain(&q.var_grad))
                            .chain([&q.var_latent])
                            .map(|v| v.to_bits())
                            .collect::<Vec<_>>()
                    })
                    .collect()
            };
            assert_eq!(
                cross(&model),
                simd::baseline(|| cross(&model)),
                "K(X, x*), n {n}, m {m}"
            );
            assert_eq!(
                preds(&model),
                simd::baseline(|| preds(&model)),
                "predictions, n {n}, m {m}"
            );
        }
    }
}
