//! Contract of the GP core (the kernels' conformance list is in `gp_kernels`, the fast paths that
//! must agree in every bit in `gp_exact`).
//! - The fast paths equal a plain dense reference (fresh O(n³) factorisation, explicit formulas)
//!   on random data to 1e-8 relative: append vs refactor, many right-hand sides vs one by one,
//!   batched vs single prediction, mean/variance gradients vs finite differences, posterior
//!   covariance, the log marginal likelihood and its gradient.
//! - Robustness: n = 0, n = 1, duplicate inputs (jitter added and reported), constant outputs,
//!   NaN rejected with a typed error.
//! - Fitting recovers the length scales of data drawn from a GP with known ones (ℓ within 10 % and
//!   20 %, noise within 20 %, on one fixed 250-point draw).

use fcps::gp::fit::{
    fit_data, log_marginal_likelihood_with_grad, spec_log_params, with_log_params,
};
use fcps::gp::{
    FitSpec, Gp, GpError, GpSpec, InputScaling, Kernel, PriorMean, Profile, Stationary,
};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const TAU: f64 = std::f64::consts::TAU;

pub(crate) fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

pub(crate) fn random_points(
    rng: &mut ChaCha8Rng,
    n: usize,
    d: usize,
    lo: f64,
    hi: f64,
) -> Vec<f64> {
    (0..n * d).map(|_| rng.random_range(lo..hi)).collect()
}

/// A spec over 3 inputs, the middle one periodic, with a scaling that is not the identity.
pub(crate) fn spec(profile: Profile, mean: PriorMean) -> GpSpec {
    GpSpec {
        kernel: Stationary::new(profile, vec![0.8, 1.1, 0.6], 1.3).with_period(1, TAU * 2.0),
        noise_sd: 0.07,
        mean,
        scaling: InputScaling {
            offset: vec![0.1, 0.0, -0.3],
            scale: vec![1.5, 2.0, 0.9],
        },
    }
}

pub(crate) fn outputs(rng: &mut ChaCha8Rng, n: usize, t: usize) -> DMatrix<f64> {
    DMatrix::from_fn(n, t, |_, _| rng.random_range(-2.0..1.0))
}

/// Dense reference: scaled inputs, K + σ²I inverted afresh, explicit formulas.
struct Dense {
    k_inv: DMatrix<f64>,
    x: Vec<f64>,
    spec: GpSpec,
}

impl Dense {
    fn new(spec: &GpSpec, x_raw: &[f64]) -> Self {
        let x: Vec<f64> = scale(spec, x_raw);
        let k = fcps::gp::model::gram(&spec.kernel, &x, 3, spec.noise_sd.powi(2));
        let k_inv = k
            .clone()
            .cholesky()
            .map(|c| c.inverse())
            .unwrap_or_else(|| panic!("reference not PD"));
        Self {
            k_inv,
            x,
            spec: spec.clone(),
        }
    }
    fn kstar(&self, p_raw: &[f64]) -> DMatrix<f64> {
        let p = scale(&self.spec, p_raw);
        DMatrix::from_iterator(
            self.x.len() / 3,
            1,
            self.x
                .chunks_exact(3)
                .map(|xi| self.spec.kernel.eval(xi, &p)),
        )
    }
    fn mean(&self, p: &[f64], y: &nalgebra::DVector<f64>, prior: f64) -> f64 {
        let r = y.add_scalar(-prior);
        (self.kstar(p).transpose() * &self.k_inv * r)[(0, 0)] + prior
    }
    fn var(&self, p: &[f64]) -> f64 {
        let ks = self.kstar(p);
        self.spec.kernel.diag() - (ks.transpose() * &self.k_inv * &ks)[(0, 0)]
    }
}

fn scale(spec: &GpSpec, x_raw: &[f64]) -> Vec<f64> {
    x_raw
        .chunks_exact(3)
        .flat_map(|r| (0..3).map(move |i| (r[i] - spec.scaling.offset[i]) * spec.scaling.scale[i]))
        .collect()
}

pub(crate) fn gp(spec: GpSpec, x: &[f64], y: DMatrix<f64>) -> Gp {
    Gp::new(spec, x, y).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn batched_prediction_equals_dense_formulas_and_single_points() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for profile in [Profile::SquaredExp, Profile::Matern52] {
        let (n, t, m) = (70, 5, 33);
        let x = random_points(&mut rng, n, 3, -3.0, 3.0);
        let y = outputs(&mut rng, n, t);
        let model = gp(spec(profile, PriorMean::OutputMean), &x, y.clone());
        let dense = Dense::new(model.spec(), &x);
        let cands = random_points(&mut rng, m, 3, -3.5, 3.5);
        let pred = model.predict(&cands).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((pred.mean.nrows(), pred.mean.ncols()), (t, m));
        for j in 0..m {
            let p = &cands[3 * j..3 * j + 3];
            let single = model.predict(p).unwrap_or_else(|e| panic!("{e}"));
            assert!(rel_close(single.var_latent[0], pred.var_latent[j], 1e-12));
            assert!(
                rel_close(pred.var_latent[j], dense.var(p), 1e-8),
                "{} vs {}",
                pred.var_latent[j],
                dense.var(p)
            );
            for c in 0..t {
                let yc = y.column(c).into_owned();
                let expected = dense.mean(p, &yc, yc.mean());
                assert!(rel_close(pred.mean[(c, j)], expected, 1e-8), "mean {c},{j}");
                assert!(rel_close(single.mean[(c, 0)], pred.mean[(c, j)], 1e-12));
            }
        }
    }
}

#[test]
fn many_right_hand_sides_equal_one_at_a_time() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (n, t) = (50, 8);
    let x = random_points(&mut rng, n, 3, -3.0, 3.0);
    let y = outputs(&mut rng, n, t);
    let all = gp(
        spec(Profile::Matern52, PriorMean::Constant(-0.5)),
        &x,
        y.clone(),
    );
    let cands = random_points(&mut rng, 20, 3, -3.0, 3.0);
    let pa = all.predict(&cands).unwrap_or_else(|e| panic!("{e}"));
    let alpha_t = all.alpha_for(&y).alpha_t;
    for c in 0..t {
        let one = gp(
            spec(Profile::Matern52, PriorMean::Constant(-0.5)),
            &x,
            y.columns(c, 1).into_owned(),
        );
        let po = one.predict(&cands).unwrap_or_else(|e| panic!("{e}"));
        let via_outputs = one
            .predict_for(&all.alpha_for(&y.columns(c, 1).into_owned()), &cands)
            .unwrap_or_else(|e| panic!("{e}"));
        for j in 0..20 {
            assert!(rel_close(pa.mean[(c, j)], po.mean[(0, j)], 1e-10));
            assert!(rel_close(via_outputs.mean[(0, j)], po.mean[(0, j)], 1e-10));
        }
        for i in 0..n {
            assert!(rel_close(alpha_t[(c, i)], one.alpha_t()[(0, i)], 1e-9));
        }
    }
}

#[test]
fn append_equals_refactor() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let (n0, extra, t) = (10, 40, 3);
    let x = random_points(&mut rng, n0 + extra, 3, -3.0, 3.0);
    let y = outputs(&mut rng, n0 + extra, t);
    let s = spec(Profile::SquaredExp, PriorMean::OutputMean);
    let mut grown = gp(s.clone(), &x[..3 * n0], y.rows(0, n0).into_owned());
    for i in n0..n0 + extra {
        let row: Vec<f64> = y.row(i).iter().copied().collect();
        grown
            .append(&x[3 * i..3 * i + 3], &row)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    let fresh = gp(s, &x, y);
    let (lg, lf) = (grown.factor().l(), fresh.factor().l());
    let (wg, wf) = (grown.factor().w(), fresh.factor().w());
    assert!(
        (&lg - &lf).amax() < 1e-10 * lf.amax(),
        "L differs by {}",
        (&lg - &lf).amax()
    );
    assert!(
        (&wg - &wf).amax() < 1e-8 * wf.amax(),
        "W differs by {}",
        (&wg - &wf).amax()
    );
    assert!((grown.alpha_t() - fresh.alpha_t()).amax() < 1e-8 * fresh.alpha_t().amax());
    assert!(rel_close(
        grown.log_marginal_likelihood(),
        fresh.log_marginal_likelihood(),
        1e-10
    ));
}

#[test]
fn gradients_of_mean_and_variance_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let x = random_points(&mut rng, 40, 3, -3.0, 3.0);
    let y = outputs(&mut rng, 40, 2);
    for profile in [Profile::SquaredExp, Profile::Matern52] {
        let model = gp(spec(profile, PriorMean::Zero), &x, y.clone());
        for _ in 0..10 {
            let p = random_points(&mut rng, 1, 3, -3.0, 3.0);
            let pp = model
                .predict_with_grad(&p)
                .unwrap_or_else(|e| panic!("{e}"));
            let at = |q: &[f64]| model.predict(q).unwrap_or_else(|e| panic!("{e}"));
            let base = at(&p);
            assert!(rel_close(pp.var_latent, base.var_latent[0], 1e-12));
            // The mean-only paths agree with the full ones.
            let mean_only = model
                .mean_for(model.outputs_ref(), &p)
                .unwrap_or_else(|e| panic!("{e}"));
            for c in 0..2 {
                assert!(rel_close(mean_only[(c, 0)], base.mean[(c, 0)], 1e-12));
                let (m, g) = model
                    .mean_with_grad_for(model.outputs_ref(), c, &p)
                    .unwrap_or_else(|e| panic!("{e}"));
                assert!(rel_close(m, base.mean[(c, 0)], 1e-12));
                for (i, gi) in g.iter().enumerate() {
                    assert!(rel_close(*gi, pp.mean_grad[(c, i)], 1e-12));
                }
            }
            for i in 0..3 {
                let h = 1e-6;
                let (mut a, mut b) = (p.clone(), p.clone());
                a[i] += h;
                b[i] -= h;
                let (pa, pb) = (at(&a), at(&b));
                let fd_var = (pa.var_latent[0] - pb.var_latent[0]) / (2.0 * h);
                assert!(
                    rel_close(pp.var_grad[i], fd_var, 1e-5),
                    "var grad {i}: {} vs {fd_var}",
                    pp.var_grad[i]
                );
                for c in 0..2 {
                    let fd = (pa.mean[(c, 0)] - pb.mean[(c, 0)]) / (2.0 * h);
                    assert!(
                        rel_close(pp.mean_grad[(c, i)], fd, 1e-5),
                        "mean grad {c},{i}"
                    );
                }
            }
        }
    }
}

#[test]
fn gradients_at_many_points_at_once_equal_one_point_at_a_time() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let x = random_points(&mut rng, 150, 3, -3.0, 3.0);
    let y = outputs(&mut rng, 150, 2);
    for profile in [Profile::SquaredExp, Profile::Matern52] {
        let model = gp(spec(profile, PriorMean::OutputMean), &x, y.clone());
        // 70 points: more than one block of the triangular products.
        let pts = random_points(&mut rng, 70, 3, -3.5, 3.5);
        let many = model
            .predict_with_grad_many(&pts)
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(many.len(), 70);
        for (j, got) in many.iter().enumerate() {
            let one = model
                .predict_with_grad(&pts[3 * j..3 * j + 3])
                .unwrap_or_else(|e| panic!("{e}"));
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + b.abs());
            assert!(close(got.var_latent, one.var_latent), "var {j}");
            for i in 0..3 {
                assert!(close(got.var_grad[i], one.var_grad[i]), "var grad {j},{i}");
                for c in 0..2 {
                    assert!(
                        close(got.mean_grad[(c, i)], one.mean_grad[(c, i)]),
                        "{j},{c},{i}"
                    );
                }
            }
            for c in 0..2 {
                assert!(close(got.mean[c], one.mean[c]), "mean {j},{c}");
            }
        }
    }
    assert!(model_of_dim_zero_is_refused());
}

/// A GP over no inputs has no gradient to give: a shape error, not a panic.
fn model_of_dim_zero_is_refused() -> bool {
    let spec = GpSpec {
        kernel: Stationary::new(Profile::SquaredExp, vec![], 1.0),
        noise_sd: 0.1,
        mean: PriorMean::Zero,
        scaling: InputScaling {
            offset: vec![],
            scale: vec![],
        },
    };
    match Gp::new(spec, &[], DMatrix::zeros(0, 1)) {
        Ok(model) => model.predict_with_grad_many(&[]).is_err(),
        Err(_) => true,
    }
}

#[test]
fn posterior_covariance_and_joint_samples() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let x = random_points(&mut rng, 30, 3, -2.0, 2.0);
    let y = outputs(&mut rng, 30, 2);
    let model = gp(spec(Profile::SquaredExp, PriorMean::Zero), &x, y);
    let pts = random_points(&mut rng, 4, 3, -2.0, 2.0);
    let cov = model.posterior_cov(&pts).unwrap_or_else(|e| panic!("{e}"));
    let dense = Dense::new(model.spec(), &x);
    for i in 0..4 {
        let (pi, pj) = (
            &pts[3 * i..3 * i + 3],
            &pts[3 * ((i + 1) % 4)..3 * ((i + 1) % 4) + 3],
        );
        assert!(rel_close(cov[(i, i)], dense.var(pi), 1e-8));
        let (ki, kj) = (dense.kstar(pi), dense.kstar(pj));
        let expected = model
            .spec()
            .kernel
            .eval(&scale(model.spec(), pi), &scale(model.spec(), pj))
            - (ki.transpose() * &dense.k_inv * kj)[(0, 0)];
        assert!(rel_close(cov[(i, (i + 1) % 4)], expected, 1e-8));
    }
    let n_s = 40_000;
    let s = model
        .sample_joint(&pts, 1, n_s, &mut ChaCha8Rng::seed_from_u64(9))
        .unwrap_or_else(|e| panic!("{e}"));
    let pred = model.predict(&pts).unwrap_or_else(|e| panic!("{e}"));
    for i in 0..4 {
        let mean = s.row(i).mean();
        let se = (cov[(i, i)] / n_s as f64).sqrt();
        assert!(
            (mean - pred.mean[(1, i)]).abs() < 5.0 * se + 1e-9,
            "sample mean {i}"
        );
        for j in 0..4 {
            let emp = (s.row(i).add_scalar(-mean)).dot(&s.row(j).add_scalar(-s.row(j).mean()))
                / (n_s - 1) as f64;
            let scale_ij = (cov[(i, i)] * cov[(j, j)]).sqrt();
            assert!(
                (emp - cov[(i, j)]).abs() < 0.05 * scale_ij + 1e-9,
                "sample cov {i},{j}: {emp} vs {}",
                cov[(i, j)]
            );
        }
    }
}

#[test]
fn log_marginal_likelihood_and_gradient() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let x = random_points(&mut rng, 45, 3, -3.0, 3.0);
    let y = outputs(&mut rng, 45, 3);
    for mean in [PriorMean::Zero, PriorMean::OutputMean] {
        let s = spec(Profile::Matern52, mean);
        let model = gp(s.clone(), &x, y.clone());
        let xs = model.inputs_scaled().to_vec();
        let (v, g) =
            log_marginal_likelihood_with_grad(&s, &xs, &y).unwrap_or_else(|e| panic!("{e}"));
        assert!(rel_close(v, model.log_marginal_likelihood(), 1e-10));
        // Dense value: Σ_t −½ rᵀK⁻¹r − ½ log det K − n/2 log 2π.
        let dense = Dense::new(&s, &x);
        let det = fcps::gp::model::gram(&s.kernel, &xs, 3, s.noise_sd.powi(2)).determinant();
        let mut expected = 0.0;
        for c in 0..3 {
            let yc = y.column(c).into_owned();
            let m = if mean == PriorMean::Zero {
                0.0
            } else {
                yc.mean()
            };
            let r = yc.add_scalar(-m);
            expected += -0.5 * (r.transpose() * &dense.k_inv * &r)[(0, 0)]
                - 0.5 * det.ln()
                - 22.5 * (TAU).ln();
        }
        assert!(rel_close(v, expected, 1e-8), "{v} vs {expected}");
        let p0 = spec_log_params(&s);
        for i in 0..p0.len() {
            let h = 1e-6;
            let (mut a, mut b) = (p0.clone(), p0.clone());
            a[i] += h;
            b[i] -= h;
            let fa = log_marginal_likelihood_with_grad(&with_log_params(&s, &a), &xs, &y)
                .map(|r| r.0)
                .unwrap_or(f64::NAN);
            let fb = log_marginal_likelihood_with_grad(&with_log_params(&s, &b), &xs, &y)
                .map(|r| r.0)
                .unwrap_or(f64::NAN);
            let fd = (fa - fb) / (2.0 * h);
            assert!(rel_close(g[i], fd, 1e-5), "param {i}: {} vs {fd}", g[i]);
        }
    }
}

#[test]
fn empty_single_duplicate_and_constant_data_work() {
    let s = spec(Profile::SquaredExp, PriorMean::Constant(0.25));
    let empty = gp(s.clone(), &[], DMatrix::zeros(0, 2));
    let p = empty
        .predict(&[0.0, 1.0, 2.0])
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        rel_close(p.mean[(0, 0)], 0.25, 1e-15)
            && rel_close(p.var_latent[0], s.kernel.diag(), 1e-15)
    );
    let mut grown = empty.clone();
    grown
        .append(&[0.0, 1.0, 2.0], &[1.0, -1.0])
        .unwrap_or_else(|e| panic!("{e}"));
    let one = gp(
        s.clone(),
        &[0.0, 1.0, 2.0],
        DMatrix::from_row_slice(1, 2, &[1.0, -1.0]),
    );
    assert!((grown.alpha_t() - one.alpha_t()).amax() < 1e-12);
    // Duplicates without noise: singular, needs jitter, which is reported.
    let mut no_noise = s.clone();
    no_noise.noise_sd = 0.0;
    let dup = [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 1.0, 2.0, 0.0];
    let model = gp(
        no_noise.clone(),
        &dup,
        DMatrix::from_column_slice(3, 1, &[1.0, 1.0, 0.0]),
    );
    assert!(model.jitter() > 0.0, "jitter reported");
    let mut appended = gp(
        no_noise,
        &dup[..3],
        DMatrix::from_column_slice(1, 1, &[1.0]),
    );
    appended
        .append(&dup[3..6], &[1.0])
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(appended.jitter() > 0.0 && appended.len() == 2);
    // Constant outputs with the output mean: the posterior is that constant.
    let flat = gp(
        spec(Profile::Matern52, PriorMean::OutputMean),
        &dup,
        DMatrix::from_element(3, 1, 3.0),
    );
    let pf = flat
        .predict(&[2.0, -1.0, 0.3])
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(rel_close(pf.mean[(0, 0)], 3.0, 1e-12));
    // NaN is an error, not a panic.
    let bad = Gp::new(s.clone(), &[f64::NAN, 0.0, 0.0], DMatrix::zeros(1, 1));
    assert_eq!(bad.err(), Some(GpError::NonFinite { what: "inputs" }));
    assert!(one.predict(&[0.0, f64::NAN, 0.0]).is_err());
    let mut m = one.clone();
    assert!(
        m.append(&[0.0, 0.0], &[1.0, 1.0]).is_err(),
        "wrong dimension"
    );
}

#[test]
fn fitting_recovers_known_length_scales() {
    // Data from a 2-D SE GP with length scales (0.4, 1.5), signal sd 1, noise sd 0.05, drawn on
    // 250 points of [0, 4]²; then fitted from 4 seeded starts.
    let truth = Stationary::new(Profile::SquaredExp, vec![0.4, 1.5], 1.0);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let n = 250;
    let x: Vec<f64> = (0..2 * n).map(|_| rng.random_range(0.0..4.0)).collect();
    let k = fcps::gp::model::gram(&truth, &x, 2, 0.05 * 0.05);
    let l = k
        .cholesky()
        .unwrap_or_else(|| panic!("truth not PD"))
        .unpack();
    let z = DMatrix::from_fn(n, 1, |_, _| StandardNormal.sample(&mut rng));
    let y = l * z;
    let start = GpSpec {
        kernel: Stationary::new(Profile::SquaredExp, vec![1.0, 1.0], 0.5),
        noise_sd: 0.2,
        mean: PriorMean::Zero,
        scaling: InputScaling::identity(2),
    };
    let fit = FitSpec {
        log_bounds: vec![[-3.0, 2.0], [-3.0, 2.0], [-3.0, 2.0], [-6.0, 0.0]],
        priors: vec![],
        starts: 4,
        max_iters: 60,
        seed: 5,
    };
    let out = fit_data(&start, &x, &y, &fit, None).unwrap_or_else(|e| panic!("{e}"));
    let ls = &out.spec.kernel.length_scales;
    // Measured: ℓ = (0.407, 1.362), noise 0.0528 — within sampling error of one 250-point draw.
    assert!(
        (ls[0] / 0.4 - 1.0).abs() < 0.1,
        "ℓ1 = {} (truth 0.4)",
        ls[0]
    );
    assert!(
        (ls[1] / 1.5 - 1.0).abs() < 0.2,
        "ℓ2 = {} (truth 1.5)",
        ls[1]
    );
    assert!(
        (out.spec.noise_sd / 0.05 - 1.0).abs() < 0.2,
        "noise {}",
        out.spec.noise_sd
    );
    // The optimum beats the truth's likelihood (it is the maximiser on this sample).
    let truth_spec = GpSpec {
        kernel: truth,
        noise_sd: 0.05,
        ..start.clone()
    };
    let (v_truth, _) =
        log_marginal_likelihood_with_grad(&truth_spec, &x, &y).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        out.objective >= v_truth - 1e-6,
        "{} < {v_truth}",
        out.objective
    );
    // A warm start from the optimum with no random starts stays there.
    let again = fit_data(
        &start,
        &x,
        &y,
        &FitSpec { starts: 0, ..fit },
        Some(&out.log_params),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert!(again.objective >= out.objective - 1e-6);
}

#[test]
fn triangular_products_equal_dense_ones_for_few_and_many_columns() {
    // Few right-hand sides take a column-by-column path, many the blocked one: both must equal
    // the dense products with W.
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let n = 150;
    let x = random_points(&mut rng, n, 3, -3.0, 3.0);
    let s = spec(Profile::SquaredExp, PriorMean::Zero);
    let k = fcps::gp::model::gram(&s.kernel, &scale(&s, &x), 3, s.noise_sd.powi(2));
    let f = fcps::gp::factor::Factor::new(&k).unwrap_or_else(|e| panic!("{e}"));
    let w = f.w();
    for m in [1, 2, 4, 5, 6, 9, 70] {
        let b = DMatrix::from_fn(n, m, |_, _| rng.random_range(-1.0..1.0));
        let c = DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0));
        let (wb, cw) = (f.w_mul(&b), f.mul_w(&c));
        let (wb_ref, cw_ref) = (&w * &b, &c * &w);
        assert!(
            (wb - &wb_ref).amax() <= 1e-12 * wb_ref.amax(),
            "W·B, m = {m}"
        );
        assert!(
            (cw - &cw_ref).amax() <= 1e-12 * cw_ref.amax(),
            "C·W, m = {m}"
        );
    }
}
