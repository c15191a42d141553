use fcps::experiment::episode::DrawnContexts;
use fcps::gp::{Gp, GpSpec, InputScaling, PriorMean, Profile, Stationary};
use fcps::learner::Settings;
use fcps::learner::entropy::{EntropySearch, EsSpec};
use fcps::learner::optimise::{Search, SearchBox};
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::common::{analytic_config, run_builtin, world};

/// θ ∈ [0, 1] × [0, 2] × [0, 2], no coordinate periodic.
fn toy_box() -> SearchBox {
    SearchBox {
        lo: vec![0.0; 3],
        hi: vec![1.0, 2.0, 2.0],
        periodic: vec![false; 3],
    }
}

/// A zero-mean SE GP over θ, six poor shots in one corner of the box: the rest is unexplored
/// and, under the zero prior mean, promising.
fn toy_gp() -> Gp {
    let spec = GpSpec {
        kernel: Stationary::new(Profile::SquaredExp, vec![0.3, 0.6, 0.6], 1.0),
        noise_sd: 0.05,
        mean: PriorMean::Zero,
        scaling: InputScaling::identity(3),
    };
    let x = [
        0.1, 0.1, 0.1, 0.2, 0.3, 0.1, 0.1, 0.4, 0.3, 0.3, 0.2, 0.4, 0.2, 0.5, 0.5, 0.05, 0.2, 0.6,
    ];
    let y = DMatrix::from_column_slice(6, 1, &[-1.5, -1.0, -1.2, -0.8, -0.9, -1.1]);
    Gp::new(spec, &x, y).unwrap_or_else(|e| panic!("{e}"))
}

fn toy_spec(samples: usize) -> EsSpec {
    EsSpec {
        pool: 2_000,
        keep: 0.2,
        preselect: 60,
        preselect_samples: 1_000,
        representers: 8,
        samples,
        fantasies: 10,
        fantasy_with_noise: false,
        contexts: 1,
        nearest: None,
        search: Search::RandomBudget {
            first: 10,
            refine: 10,
        },
    }
}

fn search(gp: &Gp, samples: usize, seed: u64) -> EntropySearch<'_> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let outputs = gp.outputs_ref().clone();
    EntropySearch::new(
        gp,
        outputs,
        &[(vec![], 0)],
        &toy_box(),
        toy_spec(samples),
        &mut rng,
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

/// The Monte Carlo p_opt over the representers (4,000 samples) against 200,000 samples drawn
/// apart (the GP's own Cholesky sampler): within 5 sd of their difference's Monte Carlo error.
/// A p_opt of the argmin, or of samples with the wrong covariance, falls outside.
#[test]
fn monte_carlo_p_opt_matches_brute_force() {
    let gp = toy_gp();
    let es = search(&gp, 4_000, 1);
    let b = &es.contexts[0];
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let brute = gp
        .sample_joint(&b.points, 0, 200_000, &mut rng)
        .unwrap_or_else(|e| panic!("{e}"));
    // Counted here, not by the code under test.
    let mut p_bf = vec![0.0; brute.nrows()];
    for col in brute.column_iter() {
        let best = (0..col.len()).fold(0, |b, i| if col[i] > col[b] { i } else { b });
        p_bf[best] += 1.0 / brute.ncols() as f64;
    }
    let top = p_bf.iter().copied().fold(0.0, f64::max);
    assert!(
        top < 0.9,
        "the representers must compete for the optimum: {p_bf:?}"
    );
    for (r, (p, q)) in b.p_opt.iter().zip(&p_bf).enumerate() {
        let var = q.max(1.0 / 4_000.0) * (1.0 - q) * (1.0 / 4_000.0 + 1.0 / 200_000.0);
        assert!(
            (p - q).abs() <= 5.0 * var.sqrt(),
            "representer {r}: {p} vs brute force {q}"
        );
    }
    assert!((b.p_opt.iter().sum::<f64>() - 1.0).abs() < 1e-12);
}

/// The pathwise update (no refactorisation) gives samples with the mean and covariance of the GP
/// conditioned on the fantasy point, within 5 sd of the Monte Carlo error of 20,000 samples; and
/// it moves them (a no-op update would keep the unconditioned mean, outside the tolerance).
#[test]
fn pathwise_fantasy_samples_are_the_conditioned_posterior() {
    let gp = toy_gp();
    let es = search(&gp, 20_000, 2);
    let points = es.contexts[0].points.clone();
    let query = [0.6, 1.2, 1.0];
    let y = 0.4;
    let f = es
        .fantasy_samples(0, &query, y)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut conditioned = gp.clone();
    conditioned
        .append(&query, &[y])
        .unwrap_or_else(|e| panic!("{e}"));
    let mean = conditioned
        .predict(&points)
        .unwrap_or_else(|e| panic!("{e}"))
        .mean;
    let before = gp.predict(&points).unwrap_or_else(|e| panic!("{e}")).mean;
    let cov = conditioned
        .posterior_cov(&points)
        .unwrap_or_else(|e| panic!("{e}"));
    let (r, s) = f.shape();
    let n = s as f64;
    let sample_mean: Vec<f64> = (0..r).map(|i| f.row(i).mean()).collect();
    let mut moved = false;
    for i in 0..r {
        let tol = 5.0 * (cov[(i, i)] / n).sqrt() + 1e-9;
        assert!(
            (sample_mean[i] - mean[(0, i)]).abs() <= tol,
            "mean {i}: {} vs {}",
            sample_mean[i],
            mean[(0, i)]
        );
        moved |= (before[(0, i)] - mean[(0, i)]).abs() > 3.0 * tol;
        for j in 0..r {
            let c: f64 = (0..s)
                .map(|k| (f[(i, k)] - sample_mean[i]) * (f[(j, k)] - sample_mean[j]))
                .sum::<f64>()
                / (n - 1.0);
            let sd = ((cov[(i, i)] * cov[(j, j)] + cov[(i, j)].powi(2)) / n).sqrt();
            assert!(
                (c - cov[(i, j)]).abs() <= 5.0 * sd + 1e-9,
                "cov ({i}, {j}): {c} vs {}",
                cov[(i, j)]
            );
        }
    }
    assert!(moved, "the fantasy at the query must move the representers");
}

/// A query far outside every length scale cannot move p_opt: its loss is exactly zero. The
/// representer most likely to be best, unexplored, is worth more than a query on top of the data.
#[test]
fn the_loss_prefers_the_unexplored_and_is_zero_where_nothing_can_change() {
    let gp = toy_gp();
    let es = search(&gp, 1_000, 3);
    let b = &es.contexts[0];
    let k = b
        .p_opt
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(k, _)| k);
    let unexplored = b.points[3 * k..3 * k + 3].to_vec();
    let on_data = [0.1, 0.1, 0.1];
    let far = [0.5, 1.0, 60.0];
    let queries: Vec<f64> = [unexplored.as_slice(), &on_data, &far].concat();
    let loss = es.loss(&queries).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(loss[2], 0.0, "far away: {loss:?}");
    assert!(
        loss[0] < loss[1] && loss[0] < -1e-3,
        "unexplored {} vs on the data {}",
        loss[0],
        loss[1]
    );
    // Common random numbers: the same query scores the same in any batch.
    let alone = es.loss(&unexplored).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(alone[0], loss[0]);
}

/// After the initial shots ACES trains in targets of its own (inside the square), not the drawn
/// ones; active FCPS-BO keeps the drawn target and chooses the environment (`powder`).
#[test]
fn active_learners_choose_their_contexts() {
    let episodes = 12;
    let w = world("random", 4);
    let c = analytic_config("aces", Settings::Authors, episodes, 4);
    let c = fcps::experiment::RunConfig { eval_every: 0, ..c };
    let r = run_builtin(&w, &c, None, &mut fcps::experiment::NoObserver)
        .unwrap_or_else(|e| panic!("{e}"));
    let drawn = DrawnContexts::first(&w, 4, 0, episodes);
    for (e, d) in r.episodes.iter().zip(&drawn) {
        if e.initial {
            assert_eq!(e.target, d.target);
        } else {
            assert_ne!(e.target, d.target, "episode {}", e.episode);
            assert!(w.targets.x_m.contains(e.target.x_m) && w.targets.y_m.contains(e.target.y_m));
        }
    }
    let p = world("powder", 1);
    let c = analytic_config("fcps-active", Settings::Tuned, episodes, 1);
    let c = fcps::experiment::RunConfig { eval_every: 0, ..c };
    let r = run_builtin(&p, &c, None, &mut fcps::experiment::NoObserver)
        .unwrap_or_else(|e| panic!("{e}"));
    let drawn = DrawnContexts::first(&p, 1, 0, episodes);
    let range = p.environment.map(|e| e.bounds()).unwrap_or_default();
    for (e, d) in r.episodes.iter().zip(&drawn) {
        assert_eq!(e.target, d.target);
        if !e.initial {
            assert_ne!(e.env, d.env, "episode {}", e.episode);
            assert!(range[0].contains(e.env.0[0]));
        }
    }
}

/// The active arms give the same curves on one thread and on two.
#[test]
fn active_runs_do_not_depend_on_the_thread_count() {
    use fcps::experiment::runner::{Arm, ExperimentSpec, Silent, run_experiment};
    let spec = ExperimentSpec {
        world: "paper".into(),
        seeds: vec![1, 2],
        arms: ["fcps-active", "aces"]
            .iter()
            .map(|m| Arm {
                method: crate::common::method(m),
                settings: Settings::Tuned,
            })
            .collect(),
        episodes: 12,
        physics: fcps::sim::Physics::Analytic,
        initial: 9,
        eval_every: 6,
        grid: 2,
        points: vec![Default::default()],
        repeats: 1,
    };
    let registry = fcps::learner::registry::Registry::builtin();
    let curves = |threads: usize| {
        let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("active-threads-{threads}"));
        let _ = std::fs::remove_dir_all(&dir);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap_or_else(|e| panic!("{e}"));
        pool.install(|| run_experiment(&registry, &spec, &dir, None, &Silent))
            .unwrap_or_else(|e| panic!("{e}"));
        let loaded = fcps::report::load(&[dir]);
        assert!(loaded.problems.is_empty(), "{:?}", loaded.problems);
        loaded
            .curves
            .into_iter()
            .map(|c| (c.label, c.rewards, c.regrets))
            .collect::<Vec<_>>()
    };
    let one = curves(1);
    assert_eq!(one.len(), 2);
    assert_eq!(one, curves(2));
}

/// After a training choice the p_opt panel holds the nearest representer context's whole
/// distribution (it sums to 1 over the image); before any choice it is empty.
#[test]
fn p_opt_surface_holds_the_last_search() {
    use fcps::learner::Context;
    let w = world("random", 3);
    let mut l = fcps::learner::registry::Registry::builtin()
        .build(
            "fcps-active",
            Settings::Authors,
            &w,
            &fcps::learner::method::LearnerOverrides::default(),
        )
        .unwrap_or_else(|e| panic!("{e}"));
    let sim = fcps::sim::Physics::Analytic.backend(&w);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let ctx = Context {
        target: fcps::task::TargetContext {
            x_m: 3.0,
            y_m: -2.0,
        },
        env: Default::default(),
    };
    for launch in fcps::sim::parity::random_launches(&w.launch, 12, 7) {
        let shot = sim
            .shoot(&launch, &w.noise, &mut rng, fcps::sim::Record::ImpactOnly)
            .unwrap_or_else(|e| panic!("{e}"));
        l.observe(&ctx, &shot, 0.0)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    let grid: Vec<f64> = (0..20)
        .flat_map(|i| (0..20).map(move |j| (i, j)))
        .flat_map(|(i, j)| {
            [
                w.launch.elevation_rad.min
                    + w.launch.elevation_rad.width() * (i as f64 + 0.5) / 20.0,
                w.launch.azimuth_rad.min + w.launch.azimuth_rad.width() * (j as f64 + 0.5) / 20.0,
                8.0,
            ]
        })
        .collect();
    let specs = l.surfaces();
    let before = l.inspect(&ctx, &grid).unwrap_or_else(|e| panic!("{e}"));
    let p0 = before.get(specs, "p_opt").unwrap_or_default().to_vec();
    assert!(p0.iter().all(|&v| v == 0.0));
    l.choose(&ctx, &mut rng).unwrap_or_else(|e| panic!("{e}"));
    let after = l.inspect(&ctx, &grid).unwrap_or_else(|e| panic!("{e}"));
    let p = after.get(specs, "p_opt").unwrap_or_default();
    assert_eq!(p.len(), 400);
    assert!(
        (p.iter().sum::<f64>() - 1.0).abs() < 1e-9,
        "{}",
        p.iter().sum::<f64>()
    );
    assert!(after.get(specs, "mean").is_some() && after.get(specs, "sd").is_some());
}
