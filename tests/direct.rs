//! Contract: the DIRECT module reaches the published accuracy on the standard test functions in
//! about the evaluations Jones, Perttunen & Stuckman (1993, Table 2, ε = 1e-4) report, and the
//! `authors` searches built on it behave as the authors ran them on a fixed posterior.

use fcps::learner::acquisition::{Acquisition, AcquisitionSpec};
use fcps::learner::direct::{self, DirectOptions, minimise};
use fcps::learner::fcps::Fcps;
use fcps::learner::optimise::{Objective, Search, SearchBox, maximise};
use fcps::learner::{Context, Learner, Settings};
use fcps::sim::Physics;
use fcps::task::{EnvContext, TargetContext};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Evaluations at the end of the iteration in which the best value found first came within
/// `pct` percent of the global minimum (Jones et al.'s measure: 100·(f_best − f*)/|f*| < pct,
/// checked after whole iterations), or `None` within `max_evals`.
fn evals_to_reach(
    f: impl Fn(&[f64]) -> f64,
    lo: &[f64],
    hi: &[f64],
    f_star: f64,
    pct: f64,
    max_evals: usize,
) -> Option<usize> {
    let d = lo.len();
    let mut count = 0;
    let mut best = f64::INFINITY;
    let mut reached_after = None;
    // One call is one iteration's batch (the first is the centre alone).
    let mut batch = |p: &[f64]| -> Vec<f64> {
        let values: Vec<f64> = p.chunks(d).map(&f).collect();
        count += values.len();
        best = values.iter().copied().fold(best, f64::min);
        if reached_after.is_none() && 100.0 * (best - f_star) / f_star.abs() < pct {
            reached_after = Some(count);
        }
        values
    };
    minimise(
        &mut batch,
        lo,
        hi,
        &DirectOptions::budget(max_evals, usize::MAX),
    );
    reached_after
}

fn branin(x: &[f64]) -> f64 {
    let pi = std::f64::consts::PI;
    let (a, b, c) = (1.0, 5.1 / (4.0 * pi * pi), 5.0 / pi);
    let (r, s, t) = (6.0, 10.0, 1.0 / (8.0 * pi));
    a * (x[1] - b * x[0] * x[0] + c * x[0] - r).powi(2) + s * (1.0 - t) * x[0].cos() + s
}

fn goldstein_price(x: &[f64]) -> f64 {
    let (x1, x2) = (x[0], x[1]);
    let a = 1.0
        + (x1 + x2 + 1.0).powi(2)
            * (19.0 - 14.0 * x1 + 3.0 * x1 * x1 - 14.0 * x2 + 6.0 * x1 * x2 + 3.0 * x2 * x2);
    let b = 30.0
        + (2.0 * x1 - 3.0 * x2).powi(2)
            * (18.0 - 32.0 * x1 + 12.0 * x1 * x1 + 48.0 * x2 - 36.0 * x1 * x2 + 27.0 * x2 * x2);
    a * b
}

fn hartmann3(x: &[f64]) -> f64 {
    const A: [[f64; 3]; 4] = [
        [3.0, 10.0, 30.0],
        [0.1, 10.0, 35.0],
        [3.0, 10.0, 30.0],
        [0.1, 10.0, 35.0],
    ];
    const C: [f64; 4] = [1.0, 1.2, 3.0, 3.2];
    const P: [[f64; 3]; 4] = [
        [0.3689, 0.1170, 0.2673],
        [0.4699, 0.4387, 0.7470],
        [0.1091, 0.8732, 0.5547],
        [0.038150, 0.5743, 0.8828],
    ];
    -(0..4)
        .map(|i| {
            let e: f64 = (0..3).map(|j| A[i][j] * (x[j] - P[i][j]).powi(2)).sum();
            C[i] * (-e).exp()
        })
        .sum::<f64>()
}

fn shekel(x: &[f64], m: usize) -> f64 {
    const A: [[f64; 4]; 10] = [
        [4.0, 4.0, 4.0, 4.0],
        [1.0, 1.0, 1.0, 1.0],
        [8.0, 8.0, 8.0, 8.0],
        [6.0, 6.0, 6.0, 6.0],
        [3.0, 7.0, 3.0, 7.0],
        [2.0, 9.0, 2.0, 9.0],
        [5.0, 5.0, 3.0, 3.0],
        [8.0, 1.0, 8.0, 1.0],
        [6.0, 2.0, 6.0, 2.0],
        [7.0, 3.6, 7.0, 3.6],
    ];
    const C: [f64; 10] = [0.1, 0.2, 0.2, 0.4, 0.4, 0.6, 0.3, 0.7, 0.5, 0.5];
    -(0..m)
        .map(|i| {
            let e: f64 = (0..4).map(|j| (x[j] - A[i][j]).powi(2)).sum();
            1.0 / (e + C[i])
        })
        .sum::<f64>()
}

fn hartmann6(x: &[f64]) -> f64 {
    const A: [[f64; 6]; 4] = [
        [10.0, 3.0, 17.0, 3.5, 1.7, 8.0],
        [0.05, 10.0, 17.0, 0.1, 8.0, 14.0],
        [3.0, 3.5, 1.7, 10.0, 17.0, 8.0],
        [17.0, 8.0, 0.05, 10.0, 0.1, 14.0],
    ];
    const C: [f64; 4] = [1.0, 1.2, 3.0, 3.2];
    const P: [[f64; 6]; 4] = [
        [0.1312, 0.1696, 0.5569, 0.0124, 0.8283, 0.5886],
        [0.2329, 0.4135, 0.8307, 0.3736, 0.1004, 0.9991],
        [0.2348, 0.1451, 0.3522, 0.2883, 0.3047, 0.6650],
        [0.4047, 0.8828, 0.8732, 0.5743, 0.1091, 0.0381],
    ];
    -(0..4)
        .map(|i| {
            let e: f64 = (0..6).map(|j| A[i][j] * (x[j] - P[i][j]).powi(2)).sum();
            C[i] * (-e).exp()
        })
        .sum::<f64>()
}

fn six_hump_camel(x: &[f64]) -> f64 {
    let (a, b) = (x[0], x[1]);
    (4.0 - 2.1 * a * a + a.powi(4) / 3.0) * a * a + a * b + (-4.0 + 4.0 * b * b) * b * b
}

fn shubert(x: &[f64]) -> f64 {
    x.iter()
        .map(|&xi| {
            (1..=5)
                .map(|j| {
                    let j = f64::from(j);
                    j * ((j + 1.0) * xi + j).cos()
                })
                .sum::<f64>()
        })
        .product()
}

#[test]
fn direct_evaluation_counts_on_standard_functions() {
    // (name, f, box, f*, Jones et al.'s evaluations to a 0.01 % error)
    type Case = (
        &'static str,
        fn(&[f64]) -> f64,
        Vec<f64>,
        Vec<f64>,
        f64,
        usize,
    );
    let cases: Vec<Case> = vec![
        (
            "branin",
            branin,
            vec![-5.0, 0.0],
            vec![10.0, 15.0],
            0.397887357729739,
            195,
        ),
        (
            "goldstein-price",
            goldstein_price,
            vec![-2.0, -2.0],
            vec![2.0, 2.0],
            3.0,
            191,
        ),
        (
            "hartmann3",
            hartmann3,
            vec![0.0; 3],
            vec![1.0; 3],
            -3.862782147820756,
            199,
        ),
        (
            "shekel5",
            |x| shekel(x, 5),
            vec![0.0; 4],
            vec![10.0; 4],
            -10.15319967905823,
            155,
        ),
        (
            "shekel7",
            |x| shekel(x, 7),
            vec![0.0; 4],
            vec![10.0; 4],
            -10.402940566818664,
            145,
        ),
        (
            "shekel10",
            |x| shekel(x, 10),
            vec![0.0; 4],
            vec![10.0; 4],
            -10.536409816692046,
            145,
        ),
        (
            "hartmann6",
            hartmann6,
            vec![0.0; 6],
            vec![1.0; 6],
            -3.322368011415515,
            571,
        ),
        (
            "six-hump camel",
            six_hump_camel,
            vec![-3.0, -2.0],
            vec![3.0, 2.0],
            -1.031628453489877,
            285,
        ),
        (
            "shubert",
            shubert,
            vec![-10.0, -10.0],
            vec![10.0, 10.0],
            -186.7309088310239,
            2967,
        ),
    ];
    for (name, f, lo, hi, f_star, published) in cases {
        let got = evals_to_reach(f, &lo, &hi, f_star, 0.01, 5000);
        println!("direct {name}: {got:?} evaluations (Jones et al.: {published})");
        match name {
            // Fewer than published (measured 153 and 177): these two have exactly tied values
            // (the camel is symmetric), and the order in which ties are divided is not in the
            // paper.
            "shekel5" | "six-hump camel" => {
                assert!(got.is_some_and(|n| n <= published), "{name}: {got:?}")
            }
            _ => assert_eq!(got, Some(published), "{name}"),
        }
    }
}

/// A fixed FCPS-BO posterior: 40 noisy analytic shots in paper world 2, the authors' settings.
fn fixed_posterior() -> (Fcps, fcps::world::World) {
    let (learner, w, _) = crate::common::trained_fcps_with_shots(40);
    (learner, w)
}

/// The UCB (κ = 1, noise in σ) or the posterior mean of `learner` for `target`, counting
/// evaluations.
struct Posterior<'a> {
    learner: &'a Fcps,
    outputs: fcps::gp::Outputs,
    acq: Acquisition,
    noise_var: f64,
    evals: std::cell::Cell<usize>,
}

impl Objective for Posterior<'_> {
    fn values(&self, thetas: &[f64]) -> Vec<f64> {
        self.evals.set(self.evals.get() + thetas.len() / 3);
        let p = self
            .learner
            .gp()
            .predict_for(&self.outputs, thetas)
            .unwrap_or_else(|e| panic!("{e}"));
        (0..p.var_latent.len())
            .map(|j| self.acq.value(p.mean[(0, j)], p.var_latent[j], p.noise_var))
            .collect()
    }

    fn value_grad(&self, x: &[f64]) -> (f64, Vec<f64>) {
        self.evals.set(self.evals.get() + 1);
        let p = self
            .learner
            .gp()
            .predict_with_grad_for(&self.outputs, x)
            .unwrap_or_else(|e| panic!("{e}"));
        let g: Vec<f64> = (0..3).map(|k| p.mean_grad[(0, k)]).collect();
        self.acq
            .value_grad(p.mean[0], &g, p.var_latent, &p.var_grad, self.noise_var)
    }
}

fn posterior<'a>(learner: &'a Fcps, target: TargetContext, acq: Acquisition) -> Posterior<'a> {
    Posterior {
        learner,
        outputs: learner.outputs_for(&[target]),
        acq,
        noise_var: learner.gp().spec().noise_sd.powi(2),
        evals: std::cell::Cell::new(0),
    }
}

/// The best value of `obj` on a 41³ grid of the launch box.
fn dense_max(obj: &dyn Objective, sbox: &SearchBox) -> f64 {
    let n = 41;
    let mut grid = Vec::with_capacity(3 * n * n * n);
    let at = |k: usize, i: usize| sbox.lo[k] + sbox.width(k) * i as f64 / (n - 1) as f64;
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                grid.extend([at(0, i), at(1, j), at(2, k)]);
            }
        }
    }
    obj.values(&grid)
        .into_iter()
        .fold(f64::NEG_INFINITY, f64::max)
}

const TARGETS: [TargetContext; 3] = [
    TargetContext {
        x_m: 3.0,
        y_m: -4.0,
    },
    TargetContext {
        x_m: -9.0,
        y_m: 8.0,
    },
    TargetContext {
        x_m: 0.5,
        y_m: 10.0,
    },
];

/// The `authors` training search on a fixed posterior: DIRECT over the box within its budget,
/// then DIRECT in the ±10 % box around that result, whose result is the launch — the one the
/// learner chooses, whatever its random stream.
#[test]
fn direct_training_search_of_the_authors_settings() {
    let (mut learner, w) = fixed_posterior();
    let spec = AcquisitionSpec::AUTHORS;
    let sbox = SearchBox::launch(&w.launch).plain();
    let Search::DirectTwice {
        first,
        second,
        half,
    } = spec.training_search
    else {
        panic!("the authors' training search is two DIRECT runs");
    };
    for target in TARGETS {
        let obj = posterior(&learner, target, spec.training);
        let mut negated = |p: &[f64]| obj.values(p).into_iter().map(|v| -v).collect::<Vec<_>>();
        let stage1 = direct::minimise(&mut negated, &sbox.lo, &sbox.hi, &first);
        // The budget is checked after whole iterations: at most one iteration over.
        assert!(stage1.iters <= first.max_iters, "{stage1:?}");
        assert!(stage1.evals > first.max_evals || stage1.iters == first.max_iters);
        obj.evals.set(0);
        let (theta, value) = maximise(
            &obj,
            &sbox,
            &spec.training_search,
            &[],
            &mut ChaCha8Rng::seed_from_u64(0),
        );
        let spent = obj.evals.get();
        for k in 0..3 {
            let (lo, hi) = (
                (stage1.x[k] - half * sbox.width(k)).max(sbox.lo[k]),
                (stage1.x[k] + half * sbox.width(k)).min(sbox.hi[k]),
            );
            assert!(
                theta[k] >= lo && theta[k] <= hi,
                "{k}: {theta:?} outside the second box of {:?}",
                stage1.x
            );
        }
        // Used as is: exactly the second DIRECT run over that box, which starts at its centre —
        // the first result, unless the box was clipped.
        let lo: Vec<f64> = (0..3)
            .map(|k| (stage1.x[k] - half * sbox.width(k)).max(sbox.lo[k]))
            .collect();
        let hi: Vec<f64> = (0..3)
            .map(|k| (stage1.x[k] + half * sbox.width(k)).min(sbox.hi[k]))
            .collect();
        let stage2 = direct::minimise(&mut negated, &lo, &hi, &second);
        assert_eq!(theta, stage2.x);
        assert_eq!(spent, stage1.evals + stage2.evals);
        let clipped = (0..3).any(|k| lo[k] == sbox.lo[k] || hi[k] == sbox.hi[k]);
        assert!(
            clipped || value >= -stage1.value,
            "{value} < {}",
            -stage1.value
        );
        // What a 200-evaluation budget finds against a dense grid (not asserted: the authors'
        // budget is small for a 3-D UCB).
        println!(
            "direct training {target:?}: {spent} evaluations, UCB {value:.4} (first stage {:.4}, 41³ grid {:.4})",
            -stage1.value,
            dense_max(&obj, &sbox)
        );
        // The learner's own choice is this launch, for any random stream.
        for seed in [1, 2] {
            let choice = learner
                .choose(
                    &Context {
                        target,
                        env: EnvContext::default(),
                    },
                    &mut ChaCha8Rng::seed_from_u64(seed),
                )
                .unwrap_or_else(|e| panic!("{e}"));
            let got = [
                choice.launch.elevation_rad,
                choice.launch.azimuth_rad,
                choice.launch.speed_mps,
            ];
            assert_eq!(
                got.map(f64::to_bits),
                [theta[0], theta[1], theta[2]].map(f64::to_bits)
            );
        }
    }
}

/// The `authors` greedy search on a fixed posterior: DIRECT (15 iterations / 200 evaluations),
/// then a quasi-Newton polish that ends at a stationary point at least as good — the learner's
/// greedy launch, whatever its random stream.
#[test]
fn direct_greedy_search_of_the_authors_settings() {
    let (learner, w) = fixed_posterior();
    let spec = AcquisitionSpec::AUTHORS;
    let sbox = SearchBox::launch(&w.launch).plain();
    let Search::DirectPolished { direct: budget, .. } = spec.greedy_search else {
        panic!("the authors' greedy search is DIRECT and a polish");
    };
    for target in TARGETS {
        let obj = posterior(&learner, target, Acquisition::Mean);
        let mut negated = |p: &[f64]| obj.values(p).into_iter().map(|v| -v).collect::<Vec<_>>();
        let alone = direct::minimise(&mut negated, &sbox.lo, &sbox.hi, &budget);
        let (theta, value) = maximise(
            &obj,
            &sbox,
            &spec.greedy_search,
            &[],
            &mut ChaCha8Rng::seed_from_u64(0),
        );
        println!(
            "direct greedy {target:?}: mean {value:.5} (DIRECT alone {:.5}, 41³ grid {:.5})",
            -alone.value,
            dense_max(&obj, &sbox)
        );
        assert!(value >= -alone.value, "the polish made it worse");
        let inside = (0..3).all(|k| theta[k] > sbox.lo[k] + 1e-6 && theta[k] < sbox.hi[k] - 1e-6);
        if inside {
            let (_, g) = obj.value_grad(&theta);
            let norm = g.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!(norm < 1e-3, "not stationary: gradient {g:?} at {theta:?}");
        }
        for seed in [1, 2] {
            let l = learner.greedy(
                &Context {
                    target,
                    env: EnvContext::default(),
                },
                &mut ChaCha8Rng::seed_from_u64(seed),
            );
            let got = [l.elevation_rad, l.azimuth_rad, l.speed_mps];
            assert_eq!(
                got.map(f64::to_bits),
                [theta[0], theta[1], theta[2]].map(f64::to_bits)
            );
        }
    }
}

/// Under `authors` nothing in the learner is random: two learner seeds give the same run, bit for
/// bit (the random-budget search they replaced did not); under `tuned` they differ.
#[test]
fn direct_makes_authors_runs_independent_of_the_learner_seed() {
    let w = crate::common::world("random", 4);
    for (name, settings) in [
        ("fcps", Settings::Authors),
        ("bocps", Settings::Authors),
        ("fcps", Settings::Tuned),
    ] {
        let run = |learner_seed| {
            let config = fcps::experiment::RunConfig {
                method: crate::common::method(name),
                settings,
                episodes: 30,
                initial: 9,
                eval_every: 10,
                grid: 4,
                physics: Physics::Analytic,
                world_seed: 4,
                learner_seed,
                repeat: 0,
                overrides: Default::default(),
            };
            crate::common::run_builtin(&w, &config, None, &mut fcps::experiment::NoObserver)
                .unwrap_or_else(|e| panic!("{e}"))
        };
        let (a, b) = (run(0), run(7));
        let same = a.episodes == b.episodes && a.checkpoints == b.checkpoints;
        assert_eq!(
            same,
            settings == Settings::Authors,
            "{name} {settings:?}: learner seed changed the run: {}",
            !same
        );
    }
}
