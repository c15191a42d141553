//! Every kernel (SE and Matérn-5/2, each plain and with a periodic dimension) passes one
//! conformance list: input and hyperparameter gradients equal central finite differences
//! (relative 1e-5), the Gram matrix equals pairwise evaluation, diag(k) = k(a, a), symmetry,
//! positive semi-definiteness on random inputs, and periodicity of the periodic dimension.

use fcps::gp::{Kernel, Profile, Stationary};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::gp::{random_points, rel_close};

const TAU: f64 = std::f64::consts::TAU;

fn kernels() -> Vec<(&'static str, Stationary)> {
    let base = |p| Stationary::new(p, vec![0.7, 1.3, 0.4], 1.6);
    vec![
        ("se", base(Profile::SquaredExp)),
        ("matern52", base(Profile::Matern52)),
        ("se periodic", base(Profile::SquaredExp).with_period(1, TAU)),
        (
            "matern52 periodic",
            base(Profile::Matern52).with_period(1, TAU),
        ),
    ]
}

fn point() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-3.0..3.0_f64, 3)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn input_gradient_matches_finite_differences(a in point(), b in point()) {
        for (name, k) in kernels() {
            let mut g = vec![0.0; 3];
            let v = k.eval_grad_a(&a, &b, &mut g);
            prop_assert!(rel_close(v, k.eval(&a, &b), 1e-14), "{name}");
            for i in 0..3 {
                let h = 1e-6;
                let (mut ap, mut am) = (a.clone(), a.clone());
                ap[i] += h;
                am[i] -= h;
                let fd = (k.eval(&ap, &b) - k.eval(&am, &b)) / (2.0 * h);
                prop_assert!(rel_close(g[i], fd, 1e-5), "{name} dim {i}: {} vs {fd}", g[i]);
            }
        }
    }

    #[test]
    fn phased_evaluation_equals_the_plain_one(a in point(), b in point(), turns in -3i32..4) {
        // Far outside one period too: the phases carry the wrap, no reduction of the inputs.
        let mut far = a.clone();
        far[1] += f64::from(turns) * TAU;
        for (name, k) in kernels() {
            let phases = |x: &[f64]| {
                let mut out = Vec::new();
                k.phases_into(x, &mut out);
                out
            };
            let (pa, pb) = (phases(&far), phases(&b));
            prop_assert_eq!(pa.len(), 2 * k.n_periodic());
            let plain = k.eval(&far, &b);
            prop_assert!((k.prepared().eval(&far, &pa, &b, &pb) - plain).abs() < 1e-12, "{name}");
            let (mut g, mut gp) = (vec![0.0; 3], vec![0.0; 3]);
            let v = k.eval_grad_a(&far, &b, &mut g);
            let vp = k.prepared().eval_grad_a(&far, &pa, &b, &pb, &mut gp);
            prop_assert!((v - vp).abs() < 1e-12, "{name}");
            for i in 0..3 {
                prop_assert!((g[i] - gp[i]).abs() < 1e-12, "{name} dim {i}: {} vs {}", g[i], gp[i]);
            }
        }
    }

    #[test]
    fn parameter_gradient_matches_finite_differences(a in point(), b in point(), shift in -0.5..0.5_f64) {
        for (name, mut k) in kernels() {
            let mut p = k.log_params();
            for v in p.iter_mut() { *v += shift; }
            k.set_log_params(&p);
            let mut g = vec![0.0; k.n_params()];
            k.eval_grad_params(&a, &b, &mut g);
            for i in 0..k.n_params() {
                let h = 1e-6;
                let (mut kp, mut km) = (k.clone(), k.clone());
                let (mut pp, mut pm) = (p.clone(), p.clone());
                pp[i] += h;
                pm[i] -= h;
                kp.set_log_params(&pp);
                km.set_log_params(&pm);
                let fd = (kp.eval(&a, &b) - km.eval(&a, &b)) / (2.0 * h);
                prop_assert!(rel_close(g[i], fd, 1e-5), "{name} param {i}: {} vs {fd}", g[i]);
            }
        }
    }

    #[test]
    fn symmetric_with_the_right_diagonal_and_periodic(a in point(), b in point(), turns in -2i32..3) {
        for (name, k) in kernels() {
            prop_assert!(rel_close(k.eval(&a, &b), k.eval(&b, &a), 1e-14), "{name} symmetry");
            prop_assert!(rel_close(k.eval(&a, &a), k.diag(), 1e-14), "{name} diag");
            if k.periods[1].is_some() {
                let mut w = a.clone();
                w[1] += f64::from(turns) * TAU;
                prop_assert!(rel_close(k.eval(&w, &b), k.eval(&a, &b), 1e-9), "{name} period");
            }
        }
    }
}

#[test]
fn gram_equals_pairwise_and_is_positive_semidefinite() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let x = random_points(&mut rng, 60, 3, -2.0, 2.0);
    for (name, k) in kernels() {
        let g = fcps::gp::model::gram(&k, &x, 3, 0.0);
        for i in 0..60 {
            for j in 0..60 {
                let e = k.eval(&x[3 * i..3 * i + 3], &x[3 * j..3 * j + 3]);
                assert!(rel_close(g[(i, j)], e, 1e-14), "{name} ({i}, {j})");
            }
        }
        let eig = g.symmetric_eigenvalues();
        let min = eig.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(
            min > -1e-10 * 60.0 * k.diag(),
            "{name}: min eigenvalue {min}"
        );
    }
}
