//! The GP's dense steps and exponentials that stand in for nalgebra's and libm's and must equal
//! them in every bit, in either instruction set: the kernel's exponentials four at a time
//! ([`exp::exp_in_place`] against `f64::exp`), the fit's A − t·WᵀW, the posterior covariance's
//! K** − VᵀV, the Cholesky factor and its inverse ([`fcps::gp::dense`] against nalgebra's
//! `gemm_tr`, `Cholesky` and `solve_lower_triangular`), on and off their fast paths; the
//! samples' leading product ([`fcps::gp::fused::product`] against nalgebra's `*`).

use std::f64::consts::TAU;

use fcps::gp::dense::{cholesky, lower_inverse, sub_cross, sub_gram, sub_scaled_wtw};
use fcps::gp::fused::{self, Operands};
use fcps::gp::{InputScaling, Kernel, Profile, Stationary, Whitened, exp, simd};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::gp::{gp, outputs, random_points};
use crate::gp_exact::{bits, spec};

/// The exponentials four at a time ([`exp::exp_in_place`], what the squared-exponential kernel's
/// values come from) are `f64::exp`'s bit for bit: on the kernels' range [−100, 0] densely, on
/// [−760, 720] (past both ends of the fast path), at the edges of every table entry the kernels
/// reach (x = k ln2/128 and its neighbours a few ulps away, where the rounding to k turns), and at
/// the special inputs, in chunks of four that mix fast and special lanes, and in chunks whose
/// lanes are drawn from every kind (fast, underflowing to +0, libm's). On a CPU with AVX2 and
/// FMA the vector path must be on (the self-check passing), or this machine runs the slow path.
#[test]
fn vector_exponentials_equal_libms_bit_for_bit() {
    #[cfg(target_arch = "x86_64")]
    if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
        assert!(
            exp::agrees_with_libm(),
            "the vector exp disagrees with this libm's: it is off here"
        );
        assert!(exp::vector_path());
        assert!(!simd::baseline(exp::vector_path));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(43);
    let mut xs: Vec<f64> = (0..2_000_000)
        .map(|_| -rng.random_range(0.0..100.0))
        .collect();
    xs.extend((0..500_000).map(|_| rng.random_range(-760.0..720.0)));
    for k in -18_500..=10 {
        let c = k as f64 * (std::f64::consts::LN_2 / 128.0);
        for d in -3i64..=3 {
            xs.push(f64::from_bits((c.to_bits() as i64 + d) as u64));
        }
    }
    let tiny = 2f64.powi(-54);
    for special in [
        0.0,
        -0.0,
        tiny,
        -tiny,
        f64::from_bits(tiny.to_bits() - 1),
        -f64::from_bits(tiny.to_bits() - 1),
        f64::MIN_POSITIVE,
        -5e-324,
        511.999_999_999,
        -511.999_999_999,
        512.0,
        -512.0,
        -745.2,
        -746.0,
        f64::from_bits((-746.0f64).to_bits() - 1),
        f64::from_bits((-746.0f64).to_bits() + 1),
        -1e300,
        f64::MIN,
        709.8,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ] {
        // Each special input in every lane of a chunk of otherwise fast ones.
        for lane in 0..4 {
            let mut chunk = [-1.5, -0.25, -37.0, -3.0];
            chunk[lane] = special;
            xs.extend(chunk);
        }
    }
    // Chunks whose lanes are each of any kind: fast, underflowing to +0 (x ≤ −746), or libm's
    // (|x| ≥ 512 above −746, tiny, NaN).
    xs.extend((0..400_000).map(|_| match rng.random_range(0..4) {
        0 => -rng.random_range(0.0..100.0),
        1 => rng.random_range(-5_000.0..-746.0),
        2 => rng.random_range(-746.0..-512.0),
        _ => [f64::NAN, 1e-17, 600.0, -0.0][rng.random_range(0..4)],
    }));
    xs.push(-2.5);
    let mut fast = xs.clone();
    exp::exp_in_place(&mut fast);
    let wrong: Vec<(f64, f64, f64)> = xs
        .iter()
        .zip(&fast)
        .filter(|(x, e)| x.exp().to_bits() != e.to_bits())
        .map(|(x, e)| (*x, *e, x.exp()))
        .take(5)
        .collect();
    assert!(wrong.is_empty(), "(x, vector, libm): {wrong:?}");
}

/// The fit's A − t·WᵀW through W's triangle ([`sub_scaled_wtw`]) is nalgebra's
/// `gemm_tr(−t, W, W, 1)` bit for bit, for W the inverse factor of a kernel matrix (lower
/// triangular) at sizes around the dot's chunks of eight, in either instruction set.
#[test]
fn triangular_wtw_equals_nalgebras_gemm_tr_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(47);
    for n in [1, 2, 7, 8, 9, 16, 17, 63, 130] {
        let x = random_points(&mut rng, n, 3, -2.0, 2.0);
        let model = gp(
            spec(Profile::SquaredExp, vec![0.8, 1.1, 0.6]),
            &x,
            outputs(&mut rng, n, 2),
        );
        let w = model.factor().w();
        let alpha = DMatrix::from_fn(2, n, |_, _| rng.random_range(-3.0..3.0));
        let a0 = alpha.tr_mul(&alpha);
        for t in [1.0, 2.0] {
            let mut want = a0.clone();
            want.gemm_tr(-t, &w, &w, 1.0);
            let mut got = a0.clone();
            sub_scaled_wtw(&mut got, &w, t);
            assert_eq!(bits(&got), bits(&want), "n {n}, t {t}");
            let mut base = a0.clone();
            simd::baseline(|| sub_scaled_wtw(&mut base, &w, t));
            assert_eq!(bits(&base), bits(&want), "baseline, n {n}, t {t}");
        }
        if n > 1 {
            // Off the fast path's assumptions it is still gemm_tr: a W with an entry above its
            // diagonal, an A that is not symmetric.
            let mut upper = w.clone();
            upper[(0, n - 1)] = 0.5;
            let mut lopsided = a0.clone();
            lopsided[(n - 1, 0)] += 1.0;
            for (w, a) in [(&upper, &a0), (&w, &lopsided)] {
                let mut want = a.clone();
                want.gemm_tr(-1.0, w, w, 1.0);
                let mut got = a.clone();
                sub_scaled_wtw(&mut got, w, 1.0);
                assert_eq!(bits(&got), bits(&want), "off the fast path, n {n}");
            }
        }
    }
}

/// The posterior covariance's K** − VᵀV ([`sub_gram`]) is nalgebra's `gemm_tr(−1, V, V, 1)` bit
/// for bit for V = W K(X, X*) at m candidates around the chunks of eight, in either instruction
/// set, and so are `Gp::posterior_cov`, which takes it, and `Gp::cov` of whitened points against
/// `Gp::cross_cov` of the points with themselves.
#[test]
fn posterior_covariance_products_equal_nalgebras_gemm_tr_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(59);
    for (n, m) in [(1, 1), (5, 3), (9, 8), (40, 17), (130, 64)] {
        let x = random_points(&mut rng, n, 3, -2.0, 2.0);
        // Unscaled inputs, so that the check below can build K** from the raw points.
        let mut sp = spec(Profile::SquaredExp, vec![0.8, 1.1, 0.6]);
        sp.scaling = InputScaling::identity(3);
        let model = gp(sp, &x, outputs(&mut rng, n, 2));
        let xs = random_points(&mut rng, m, 3, -2.0, 2.0);
        let kt = model.cross_raw(&xs).unwrap_or_else(|e| panic!("{e}"));
        let v = model.factor().w_mul(&kt);
        let c0 = model
            .cross_raw(&xs)
            .map(|k| k.tr_mul(&k))
            .unwrap_or_else(|e| panic!("{e}"));
        let mut want = c0.clone();
        want.gemm_tr(-1.0, &v, &v, 1.0);
        let mut got = c0.clone();
        sub_gram(&mut got, &v);
        assert_eq!(bits(&got), bits(&want), "n {n}, m {m}");
        let mut base = c0.clone();
        simd::baseline(|| sub_gram(&mut base, &v));
        assert_eq!(bits(&base), bits(&want), "baseline, n {n}, m {m}");
        if m > 1 {
            // A C that is not symmetric: still gemm_tr.
            let mut lopsided = c0.clone();
            lopsided[(0, m - 1)] += 1.0;
            let mut want = lopsided.clone();
            want.gemm_tr(-1.0, &v, &v, 1.0);
            sub_gram(&mut lopsided, &v);
            assert_eq!(bits(&lopsided), bits(&want), "not symmetric, n {n}, m {m}");
        }
        let cov = model.posterior_cov(&xs).unwrap_or_else(|e| panic!("{e}"));
        let mut fresh = fcps::gp::model::gram(&model.spec().kernel, &xs, 3, 0.0);
        fresh.gemm_tr(-1.0, &v, &v, 1.0);
        assert_eq!(bits(&cov), bits(&fresh), "posterior_cov, n {n}, m {m}");
        let w = model.whiten(&xs).unwrap_or_else(|e| panic!("{e}"));
        let cross = model.cross_cov(&w, &w);
        assert_eq!(bits(&model.cov(&w)), bits(&cross), "cov, n {n}, m {m}");
    }
}

/// The posterior cross-covariance's K(A, B) − V_aᵀ V_b ([`sub_cross`]) is nalgebra's
/// `gemm_tr(−1, V_a, V_b, 1)` bit for bit, in either instruction set, for n from 0 to 19 rows
/// (the chunks of eight and their remainders) and 0 to 5 columns each side (the pairs and their
/// remainder), with C, V_a and V_b of unrelated values; and `Gp::cross_cov` of two whitened sets
/// is the block of `Gp::cov` of both as one set. Pairing the partial sums otherwise, or writing
/// one column's dots to another, fails it.
#[test]
fn cross_covariance_equals_nalgebras_gemm_tr_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(61);
    for n in 0..20 {
        for (ma, mb) in [(0, 2), (2, 0), (1, 1), (2, 3), (5, 4), (4, 5)] {
            let mut draw = |r: usize, c: usize| {
                DMatrix::from_fn(r, c, |_, _| {
                    (rng.random::<f64>() - 0.5) * 1e2_f64.powf(rng.random())
                })
            };
            let (va, vb, c0) = (draw(n, ma), draw(n, mb), draw(ma, mb));
            let mut want = c0.clone();
            want.gemm_tr(-1.0, &va, &vb, 1.0);
            let mut got = c0.clone();
            sub_cross(&mut got, &va, &vb);
            assert_eq!(bits(&got), bits(&want), "n {n}, {ma} × {mb}");
            let mut base = c0.clone();
            simd::baseline(|| sub_cross(&mut base, &va, &vb));
            assert_eq!(bits(&base), bits(&want), "baseline, n {n}, {ma} × {mb}");
        }
    }
    // Gp::cross_cov of a whitened set with itself, and between two sets, against Gp::cov (K** −
    // VᵀV by `sub_gram`, held to gemm_tr by the test above).
    for (n, ma, mb) in [(9, 8, 3), (40, 17, 10), (130, 40, 11)] {
        let x = random_points(&mut rng, n, 3, -2.0, 2.0);
        let model = gp(
            spec(Profile::SquaredExp, vec![0.8, 1.1, 0.6]),
            &x,
            outputs(&mut rng, n, 2),
        );
        let whiten = |p: &[f64]| model.whiten(p).unwrap_or_else(|e| panic!("{e}"));
        let (pa, pb) = (
            random_points(&mut rng, ma, 3, -2.0, 2.0),
            random_points(&mut rng, mb, 3, -2.0, 2.0),
        );
        let (a, b) = (whiten(&pa), whiten(&pb));
        assert_eq!(
            bits(&model.cross_cov(&a, &a)),
            bits(&model.cov(&a)),
            "n {n}"
        );
        // Between two sets: the off-diagonal block of the covariance of both as one set (the
        // same whitened columns side by side), which `sub_gram` makes as gemm_tr does.
        let join = |x: &DMatrix<f64>, y: &DMatrix<f64>| {
            DMatrix::from_iterator(n, ma + mb, x.iter().chain(y.iter()).copied())
        };
        let union = Whitened {
            xs: [a.xs.clone(), b.xs.clone()].concat(),
            kt: join(&a.kt, &b.kt),
            v: join(&a.v, &b.v),
        };
        let block = model.cov(&union).view((0, ma), (ma, mb)).into_owned();
        assert_eq!(bits(&model.cross_cov(&a, &b)), bits(&block), "A × B, n {n}");
    }
}

/// The fused product of strided operands ([`fused::product`], the joint samples' leading sums)
/// is nalgebra's `*` of the same matrices bit for bit, in either instruction set: at rows around
/// its tiles' 12, 8 and 4 (and below six, nalgebra's other path), inner dimensions from 1 to
/// past matrixmultiply's one block of 256, and columns around its fours, b's columns strided.
/// Summing the terms unfused (in the tiles or in the rows past them) or in another order fails it.
#[test]
fn fused_product_equals_nalgebras_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(67);
    let mut draw = |len: usize| -> Vec<f64> {
        (0..len)
            .map(|_| (rng.random::<f64>() - 0.5) * 1e3_f64.powf(rng.random()))
            .collect()
    };
    for m in [0, 1, 5, 6, 7, 11, 12, 13, 20, 23, 24, 28, 200] {
        for k in [1, 5, 6, 7, 31, 32, 33, 256, 257] {
            for n in [0, 3, 5, 6, 7, 9, 13] {
                let ldb = k + 3;
                let (a, b) = (draw(m * k), draw(n * ldb));
                let o = Operands {
                    a: &a,
                    m,
                    k,
                    b: &b,
                    ldb,
                    n,
                };
                let (am, bm) = o.matrices();
                let want = &am * &bm;
                // The views the samples' product is of: a's leading columns, b's first rows.
                let wide = DMatrix::from_column_slice(ldb, n, &b);
                assert_eq!(bits(&(&am * wide.rows(0, k))), bits(&want), "views");
                let got = fused::product(o);
                assert_eq!(bits(&got), bits(&want), "{m} × {k} × {n}");
                let base = simd::baseline(|| fused::product(o));
                assert_eq!(bits(&base), bits(&want), "baseline, {m} × {k} × {n}");
            }
        }
    }
}

/// The Cholesky factor and its inverse ([`cholesky`], [`lower_inverse`]) are nalgebra's
/// `Cholesky::new(m).unpack()` and `solve_lower_triangular(&I)` bit for bit, in either
/// instruction set, for kernel matrices at sizes around the vectors' chunks (with a jitter too
/// small to matter, and one that is not positive definite: both refuse it), and for a triangle
/// with a negative diagonal entry (nalgebra's own path).
#[test]
fn cholesky_and_its_inverse_equal_nalgebras_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(53);
    for n in [1, 2, 3, 7, 8, 9, 16, 17, 63, 130] {
        let x = random_points(&mut rng, n, 3, -2.0, 2.0);
        let k = fcps::gp::model::gram(
            &Stationary::new(Profile::SquaredExp, vec![0.8, 1.1, 0.6], 1.3).with_period(1, TAU),
            &x,
            3,
            0.07 * 0.07,
        );
        let want = nalgebra::Cholesky::new(k.clone()).map(|c| c.unpack());
        let want = want.unwrap_or_else(|| panic!("n {n}: not positive definite"));
        for got in [cholesky(k.clone()), simd::baseline(|| cholesky(k.clone()))] {
            let got = got.unwrap_or_else(|| panic!("n {n}: refused"));
            assert_eq!(bits(&got), bits(&want), "cholesky, n {n}");
        }
        let w = want.solve_lower_triangular(&DMatrix::identity(n, n));
        let w = w.unwrap_or_else(|| panic!("n {n}: no inverse"));
        for got in [
            lower_inverse(&want),
            simd::baseline(|| lower_inverse(&want)),
        ] {
            let got = got.unwrap_or_else(|| panic!("n {n}: refused"));
            assert_eq!(bits(&got), bits(&w), "inverse, n {n}");
        }
        if n > 1 {
            let mut bad = k.clone();
            bad[(n - 1, n - 1)] = -1.0;
            assert!(nalgebra::Cholesky::new(bad.clone()).is_none());
            assert!(cholesky(bad).is_none(), "n {n}: not positive definite");
            let mut neg = want.clone();
            neg[(n / 2, n / 2)] *= -1.0;
            let w = neg.solve_lower_triangular(&DMatrix::identity(n, n));
            assert_eq!(
                lower_inverse(&neg).map(|m| bits(&m)),
                w.map(|m| bits(&m)),
                "negative diagonal, n {n}"
            );
        }
    }
}

/// The kernel a column at a time ([`Stationary::eval_many`], which the entropy search's
/// covariances and every K(X, X) go through) is [`Kernel::eval`] of each pair bit for bit: the
/// squared exponential with and without a periodic dimension and the Matérn, at points near and far
/// (exponents down past −746, where e^x is +0), for column lengths around the vector's four; its
/// factor over a range of the dimensions a column at a time ([`Stationary::partial_many`], which
/// the entropy search's pool means take) is [`Stationary::partial`]'s; and `gram` is the
/// per-pair matrix.
#[test]
fn kernel_columns_equal_pairwise_kernels_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(53);
    let kernels = [
        Stationary::new(Profile::SquaredExp, vec![0.7, 1.3, 0.15], 1.9),
        Stationary::new(Profile::SquaredExp, vec![0.7, 1.3, 0.15], 1.9)
            .with_period(1, std::f64::consts::TAU),
        Stationary::new(Profile::Matern52, vec![0.7, 1.3, 0.4], 1.9),
    ];
    for kernel in &kernels {
        for m in [0, 1, 3, 4, 5, 9, 64] {
            let a = random_points(&mut rng, m, 3, -6.0, 6.0);
            let b = random_points(&mut rng, 1, 3, -6.0, 6.0);
            let mut got = vec![f64::NAN; m];
            kernel.eval_many(&a, &b, &mut got);
            let want: Vec<f64> = a.chunks_exact(3).map(|ai| kernel.eval(ai, &b)).collect();
            let to_bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(to_bits(&got), to_bits(&want), "{kernel:?}, {m} points");
            assert!(
                m < 64 || kernel.profile != Profile::SquaredExp || got.contains(&0.0),
                "no pair far enough to underflow"
            );
            // The factor over a range of the dimensions, as the pool's means take it.
            for dims in [0..3, 1..3, 0..1, 2..2] {
                let w = dims.len();
                let a_part: Vec<f64> = a
                    .chunks_exact(3)
                    .flat_map(|p| p[dims.clone()].to_vec())
                    .collect();
                let b_part = &b[dims.clone()];
                let mut got = vec![f64::NAN; m];
                let done = kernel.partial_many(dims.clone(), &a_part, b_part, &mut got);
                assert_eq!(done, kernel.separable(), "{kernel:?}");
                if done {
                    let want: Vec<f64> = (0..m)
                        .map(|i| {
                            let ai = &a_part[w * i..w * (i + 1)];
                            kernel.partial(dims.clone(), ai, b_part).unwrap_or(f64::NAN)
                        })
                        .collect();
                    assert_eq!(
                        to_bits(&got),
                        to_bits(&want),
                        "{kernel:?}, {m} points, {dims:?}"
                    );
                }
            }
        }
        let x = random_points(&mut rng, 37, 3, -6.0, 6.0);
        let k = fcps::gp::model::gram(kernel, &x, 3, 0.01);
        let point = |i: usize| &x[3 * i..3 * (i + 1)];
        for i in 0..37 {
            for j in 0..37 {
                // The lower triangle is k(x_i, x_j) with i > j, the upper its mirror.
                let want = match i.cmp(&j) {
                    std::cmp::Ordering::Equal => kernel.diag() + 0.01,
                    std::cmp::Ordering::Greater => kernel.eval(point(i), point(j)),
                    std::cmp::Ordering::Less => kernel.eval(point(j), point(i)),
                };
                assert_eq!(k[(i, j)].to_bits(), want.to_bits(), "gram ({i}, {j})");
            }
        }
    }
}
