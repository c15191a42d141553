//! K(X, X) grown with the training set ([`Gp::grow_self_cross`]) and the kernel matrix built from
//! it ([`Gp::cross_raw_and_training`]): both equal [`Gp::cross_raw`] at the training inputs bit for
//! bit, so a search that takes its stored launches' columns from them scores what it scored
//! before.

use std::f64::consts::TAU;

use fcps::gp::{Gp, GpSpec, InputScaling, PriorMean, Profile, Stationary};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn spec(profile: Profile, length_scales: Vec<f64>) -> GpSpec {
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

fn bits(m: &DMatrix<f64>) -> Vec<u64> {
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
        // Candidates, then training points picked by index (repeats and any order).
        let cands: Vec<f64> = (0..9).flat_map(|_| point(&mut rng)).collect();
        let cols = [54, 0, 17, 17, 3];
        let both = model
            .cross_raw_and_training(&cands, &kept, &cols)
            .unwrap_or_else(|e| panic!("{e}"));
        let mut all = cands.clone();
        for &c in &cols {
            all.extend_from_slice(&raw[3 * c..3 * c + 3]);
        }
        let fresh = model.cross_raw(&all).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            bits(&both),
            bits(&fresh),
            "{profile:?}, candidates and training"
        );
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
        assert!(model.cross_raw_and_training(&cands, &kept, &[n]).is_err());
        let small = kept.view((0, 0), (n - 1, n - 1)).into_owned();
        assert!(model.cross_raw_and_training(&cands, &small, &[0]).is_err());
    }
}
