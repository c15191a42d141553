//! Contract of the learners:
//! - FCPS-BO's re-scoring is the reward function applied to its stored impact points and commanded
//!   launches, and nothing else;
//! - its shared-factor posterior for a target equals a GP built separately on that target's rewards;
//! - the acquisition optimiser comes within 1 % of a dense-grid optimum of a fixed posterior,
//!   including an optimum across the azimuth wrap at 0 / 2π;
//! - a real learning test: on paper worlds 1–3, FCPS-BO's mean grid reward after 60 episodes beats
//!   BO-CPS's by more than 1.0 (measured here, analytic physics, authors' settings with their DIRECT:
//!   FCPS −0.41 / −0.25 / −0.37 against BO-CPS −4.08 / −3.52 / −3.08, gaps ≥ 2.7; rapier the same
//!   to two decimals);
//! - the environment path works: in `powder` (a 1-D environment context scaling the muzzle speed)
//!   both learners take s^e as a GP input, evaluation covers three environments, FCPS-BO improves
//!   (measured −5.85 → −1.68 over episodes 10–60) and commands more speed for weak powder than for
//!   strong (measured 5.00 against 3.18 m/s for one far target);
//! - the same seeds give the same run, bit for bit.

use fcps::experiment::{NoObserver, RunConfig};
use fcps::gp::{Gp, Profile, Stationary};
use fcps::learner::fcps::{Fcps, FcpsConfig};
use fcps::learner::optimise::{Objective, Search, SearchBox, maximise};
use fcps::learner::{Context, Learner, Settings};
use fcps::sim::{Physics, Record};
use fcps::task::{EnvContext, Launch, TargetContext};
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::common::{run_builtin, world};

fn trained_fcps(shots: usize) -> (Fcps, fcps::world::World) {
    let (learner, w, _) = crate::common::trained_fcps_with_shots(shots);
    (learner, w)
}

/// Re-scoring is the reward of each real shot's impact point and *commanded* launch for the query
/// target: it fails if `observe` stores another point (the realised launch, a wrong impact) or
/// uses the reward it was given.
#[test]
fn rescoring_is_the_reward_of_stored_points() {
    let (learner, w, shots) = crate::common::trained_fcps_with_shots(30);
    // The elevation noise makes commanded and realised launches differ: the test can tell them
    // apart.
    assert!(shots.iter().all(|s| s.commanded != s.realised));
    let targets = [
        TargetContext {
            x_m: 3.0,
            y_m: -4.0,
        },
        TargetContext {
            x_m: -10.0,
            y_m: 11.0,
        },
    ];
    let y = learner.rescored(&targets);
    assert_eq!(y.nrows(), shots.len());
    for (i, shot) in shots.iter().enumerate() {
        for (c, t) in targets.iter().enumerate() {
            let want = w.reward.reward(t, shot.flight.impact_xy(), &shot.commanded);
            assert_eq!(y[(i, c)].to_bits(), want.to_bits(), "shot {i}, target {c}");
            assert!(want < 0.0);
        }
    }
    // And the posterior is that of these rewards: the mean at a stored launch is near them.
    let outputs = learner.outputs_for(&targets[..1]);
    let s0 = &shots[0].commanded;
    let m = learner
        .gp()
        .mean_for(&outputs, &[s0.elevation_rad, s0.azimuth_rad, s0.speed_mps])
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        (m[(0, 0)] - y[(0, 0)]).abs() < 0.5,
        "{} vs {}",
        m[(0, 0)],
        y[(0, 0)]
    );
}

#[test]
fn shared_factor_equals_a_separate_gp() {
    let (learner, _) = trained_fcps(40);
    let target = TargetContext {
        x_m: -2.0,
        y_m: 6.5,
    };
    let y = learner.rescored(&[target]);
    let x: Vec<f64> = learner
        .shots()
        .iter()
        .flat_map(|s| {
            [
                s.commanded.elevation_rad,
                s.commanded.azimuth_rad,
                s.commanded.speed_mps,
            ]
        })
        .collect();
    let separate = Gp::new(learner.gp().spec().clone(), &x, y).unwrap_or_else(|e| panic!("{e}"));
    let thetas = fcps::sim::parity::random_launches(&world("random", 2).launch, 25, 9);
    let flat: Vec<f64> = thetas
        .iter()
        .flat_map(|l| [l.elevation_rad, l.azimuth_rad, l.speed_mps])
        .collect();
    let ctx = Context {
        target,
        env: EnvContext::default(),
    };
    let view = learner
        .inspect(&ctx, &flat)
        .unwrap_or_else(|e| panic!("{e}"));
    let specs = learner.surfaces();
    let (mean, sd) = match (view.get(specs, "mean"), view.get(specs, "sd")) {
        (Some(m), Some(s)) => (m, s),
        _ => panic!("FCPS-BO offers mean and sd"),
    };
    let p = separate.predict(&flat).unwrap_or_else(|e| panic!("{e}"));
    for j in 0..25 {
        assert!((mean[j] - p.mean[(0, j)]).abs() < 1e-9 * (1.0 + p.mean[(0, j)].abs()));
        assert!((sd[j] - p.var_latent[j].sqrt()).abs() < 1e-9);
    }
}

/// A fixed posterior with a sharp optimum near `peak`.
struct Bump {
    gp: Gp,
}

impl Bump {
    fn new(peak: [f64; 3]) -> Self {
        let k = Stationary::new(Profile::SquaredExp, vec![0.15, 0.3, 0.4], 1.0)
            .with_period(1, std::f64::consts::TAU);
        let spec = fcps::gp::GpSpec {
            kernel: k,
            noise_sd: 0.01,
            mean: fcps::gp::PriorMean::Zero,
            scaling: fcps::gp::InputScaling::identity(3),
        };
        let mut pts = vec![];
        let mut ys = vec![];
        for (dx, y) in [(0.0, 1.0), (0.3, 0.2), (-0.3, 0.2)] {
            pts.extend([peak[0], peak[1] + dx, peak[2]]);
            ys.push(y);
        }
        pts.extend([0.8, 3.0, 1.0]);
        ys.push(0.5);
        let gp = Gp::new(spec, &pts, DMatrix::from_column_slice(4, 1, &ys))
            .unwrap_or_else(|e| panic!("{e}"));
        Self { gp }
    }
}

impl Objective for Bump {
    fn values(&self, thetas: &[f64]) -> Vec<f64> {
        self.gp
            .predict(thetas)
            .map(|p| p.mean.row(0).iter().copied().collect())
            .unwrap_or_default()
    }
    fn value_grad(&self, theta: &[f64]) -> (f64, Vec<f64>) {
        let p = self
            .gp
            .predict_with_grad(theta)
            .unwrap_or_else(|e| panic!("{e}"));
        (p.mean[0], (0..3).map(|k| p.mean_grad[(0, k)]).collect())
    }
}

#[test]
fn acquisition_optimiser_is_within_one_percent_of_a_dense_grid() {
    let bounds = world("paper", 1).launch;
    for peak in [[0.6, 3.0, 2.5], [0.4, 0.02, 3.5], [0.9, 6.27, 1.5]] {
        let bump = Bump::new(peak);
        let mut grid = vec![];
        let n = 60;
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let f = |iv: fcps::task::Interval, a: usize| {
                        iv.min + iv.width() * a as f64 / (n - 1) as f64
                    };
                    grid.extend([
                        f(bounds.elevation_rad, i),
                        f(bounds.azimuth_rad, j),
                        f(bounds.speed_mps, k),
                    ]);
                }
            }
        }
        let dense = bump
            .values(&grid)
            .into_iter()
            .fold(f64::NEG_INFINITY, f64::max);
        // The tuned settings' search.
        {
            let search = Search::Polished {
                candidates: 512,
                polish: 3,
                iters: 30,
            };
            let (theta, v) = maximise(
                &bump,
                &SearchBox::launch(&bounds),
                &search,
                &[],
                &mut ChaCha8Rng::seed_from_u64(3),
            );
            assert!(
                v >= dense - 0.01 * dense.abs(),
                "peak {peak:?}: {v} vs dense {dense} at {theta:?}"
            );
            assert!(
                bounds
                    .check(&Launch {
                        elevation_rad: theta[0],
                        azimuth_rad: theta[1],
                        speed_mps: theta[2]
                    })
                    .is_ok()
            );
        }
    }
}

fn config(name: &str, episodes: usize, seed: u64) -> RunConfig {
    crate::common::analytic_config(name, Settings::Authors, episodes, seed)
}

#[test]
fn fcps_beats_bocps_after_60_episodes_on_three_worlds() {
    for seed in [1, 2, 3] {
        let w = world("random", seed);
        let f = run_builtin(&w, &config("fcps", 60, seed), None, &mut NoObserver)
            .unwrap_or_else(|e| panic!("{e}"));
        let b = run_builtin(&w, &config("bocps", 60, seed), None, &mut NoObserver)
            .unwrap_or_else(|e| panic!("{e}"));
        let (rf, rb) = (f.checkpoints[5].mean_reward, b.checkpoints[5].mean_reward);
        assert_eq!(f.checkpoints[5].episode, 60);
        // Paired design: the same targets and the same initial shots in both.
        assert_eq!(f.episodes[..9], b.episodes[..9]);
        assert!(rf > rb + 1.0, "seed {seed}: fcps {rf} vs bocps {rb}");
    }
}

#[test]
fn same_seeds_same_run() {
    let w = world("random", 4);
    let a = run_builtin(&w, &config("fcps", 30, 4), None, &mut NoObserver)
        .unwrap_or_else(|e| panic!("{e}"));
    let b = run_builtin(&w, &config("fcps", 30, 4), None, &mut NoObserver)
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a.episodes, b.episodes);
    assert_eq!(a.checkpoints, b.checkpoints);
}

/// A run whose length is not a multiple of the checkpoint interval ends on its final policy (a
/// 15-episode run is evaluated at 10 and 15), the evaluation after its last episode changes
/// nothing before it, and a multiple gets no second checkpoint at its end; 0 means none.
#[test]
fn a_run_ends_on_a_checkpoint_of_its_final_policy() {
    let w = world("random", 4);
    let run = |episodes: usize, every: usize| {
        let c = RunConfig {
            eval_every: every,
            grid: 3,
            ..config("fcps", episodes, 4)
        };
        run_builtin(&w, &c, None, &mut NoObserver).unwrap_or_else(|e| panic!("{e}"))
    };
    let at = |r: &fcps::experiment::RunResult| -> Vec<usize> {
        r.checkpoints.iter().map(|c| c.episode).collect()
    };
    let (r15, r20) = (run(15, 10), run(20, 10));
    assert_eq!(at(&r15), [10, 15]);
    assert_eq!(at(&r20), [10, 20]);
    assert_eq!(r15.checkpoints[0], r20.checkpoints[0]);
    assert_eq!(r15.episodes[..], r20.episodes[..15]);
    assert_eq!(at(&run(5, 10)), [5]);
    assert_eq!(at(&run(12, 4)), [4, 8, 12]);
    assert!(run(12, 0).checkpoints.is_empty());
}

#[test]
fn environment_context_reaches_the_learners() {
    // `powder`: the flown speed is the commanded one times s^e ~ U[0.8, 1.2], known to the learner.
    let w = world("powder", 1);
    assert!(w.environment.is_some());
    for name in ["fcps", "bocps"] {
        let r = run_builtin(&w, &config(name, 60, 1), None, &mut NoObserver)
            .unwrap_or_else(|e| panic!("{e}"));
        for e in &r.episodes {
            assert_eq!(e.env.0.len(), 1);
            assert!((0.8..=1.2).contains(&e.env.0[0]));
            assert!((e.realised.speed_mps - e.commanded.speed_mps * e.env.0[0]).abs() < 1e-12);
        }
        // Evaluation covers the grid in three environments.
        assert_eq!(r.checkpoints[0].rewards.len(), 3 * 64);
        if name == "fcps" {
            let (first, last) = (r.checkpoints[0].mean_reward, r.checkpoints[5].mean_reward);
            println!("powder: FCPS-BO {first:.2} -> {last:.2} over episodes 10-60");
            assert!(
                last > first + 0.5,
                "FCPS learns across environments: {first} -> {last}"
            );
        }
    }
    // A learner that knows the environment commands more speed when the powder is weak.
    let mut learner = Fcps::new(
        FcpsConfig::new(Settings::Authors, &w.env_length_scales()),
        w.launch,
        w.targets,
        w.reward,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let sim = Physics::Analytic.backend(&w);
    for (k, l) in fcps::sim::parity::random_launches(&w.launch, 150, 4)
        .iter()
        .enumerate()
    {
        let env = EnvContext(vec![0.8 + 0.4 * (k % 11) as f64 / 10.0]);
        let shot = sim
            .shoot_noise_free(&w, l, &env)
            .unwrap_or_else(|e| panic!("{e}"));
        let ctx = Context {
            target: TargetContext { x_m: 0.0, y_m: 0.0 },
            env,
        };
        learner
            .observe(&ctx, &shot, 0.0)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    let far = TargetContext { x_m: 9.0, y_m: 8.0 };
    let at = |s: f64| {
        let ctx = Context {
            target: far,
            env: EnvContext(vec![s]),
        };
        learner.greedy(&ctx, &mut ChaCha8Rng::seed_from_u64(1))
    };
    let (weak, strong) = (at(0.8), at(1.2));
    println!(
        "powder: {:.2} m/s for weak powder, {:.2} for strong",
        weak.speed_mps, strong.speed_mps
    );
    assert!(
        weak.speed_mps > strong.speed_mps + 0.3,
        "weak {weak:?} strong {strong:?}"
    );
    // A context of the wrong dimension is an error, not a panic.
    let bad = Context {
        target: far,
        env: EnvContext(vec![]),
    };
    let shot = fcps::sim::Shot {
        commanded: weak,
        realised: weak,
        flight: sim
            .fly(&weak, Record::ImpactOnly)
            .unwrap_or_else(|e| panic!("{e}")),
    };
    assert!(learner.observe(&bad, &shot, 0.0).is_err());
}

/// The authors' constants (DESIGN.md, read from their code), pinned: a change to any of them is a
/// change to what `authors` means.
#[test]
fn authors_settings_are_the_authors_constants() {
    use fcps::gp::{Hyperparameters, PriorMean};
    use fcps::learner::acquisition::{Acquisition, AcquisitionSpec, Sigma};
    use fcps::learner::bocps::BocpsConfig;
    use fcps::learner::direct::DirectOptions;
    let ucb = Acquisition::Ucb {
        kappa: 1.0,
        sigma: Sigma::WithNoise,
    };
    let authors = AcquisitionSpec::AUTHORS;
    assert_eq!(authors.training, ucb);
    assert_eq!(
        authors.training_search,
        Search::DirectTwice {
            first: DirectOptions {
                max_evals: 100,
                max_iters: 10,
                epsilon: 1e-4
            },
            second: DirectOptions {
                max_evals: 100,
                max_iters: 10,
                epsilon: 1e-4
            },
            half: 0.1,
        }
    );
    assert!(matches!(
        authors.greedy_search,
        Search::DirectPolished {
            direct: DirectOptions {
                max_evals: 200,
                max_iters: 15,
                ..
            },
            ..
        }
    ));
    assert!(!authors.wrap_azimuth);

    let f = FcpsConfig::new(Settings::Authors, &[]);
    assert_eq!(f.gp.kernel.profile, Profile::SquaredExp);
    assert_eq!(f.gp.kernel.length_scales, [0.6453, 1.5913, 1.2515]);
    assert_eq!(f.gp.kernel.signal_sd, 1.4872);
    assert!(f.gp.kernel.periods.iter().all(Option::is_none));
    assert_eq!(f.gp.noise_sd, 0.0548);
    assert_eq!(f.gp.mean, PriorMean::Zero);
    assert_eq!(f.gp.scaling.scale, [1.0; 3]);
    assert_eq!(f.acquisition, authors);
    assert_eq!(f.hyper, Hyperparameters::Fixed);

    let b = BocpsConfig::new(Settings::Authors, &[]);
    assert_eq!(b.gp.kernel.profile, Profile::SquaredExp);
    assert_eq!(
        b.gp.kernel.length_scales,
        [0.9469, 0.9375, 1.1843, 1.7052, 1.7179]
    );
    assert_eq!(b.gp.kernel.signal_sd, 1.9085);
    assert!(b.gp.kernel.periods.iter().all(Option::is_none));
    assert_eq!(b.gp.noise_sd, 0.0548);
    assert_eq!(b.gp.mean, PriorMean::Zero);
    // Targets divided by 10, θ in raw units.
    assert_eq!(b.gp.scaling.scale, [0.1, 0.1, 1.0, 1.0, 1.0]);
    assert_eq!(b.gp.scaling.offset, [0.0; 5]);
    assert_eq!(b.acquisition, authors);
    assert_eq!(b.hyper, Hyperparameters::Fixed);

    // The protocol's constants: 9 initial shots, a checkpoint every 10 episodes, an 8 × 8 grid.
    let p = fcps::experiment::runner::Preset::Paper;
    let spec = p.spec(&fcps::learner::registry::Registry::builtin());
    assert_eq!((spec.initial, spec.eval_every, spec.grid), (9, 10, 8));
    assert_eq!((spec.seeds.len(), spec.episodes), (50, 400));
    assert_eq!(spec.seeds, (1..=50).collect::<Vec<u64>>());
}

/// Tuned BO-CPS's grid greedy shares one candidate pool across the 64 targets (the separable
/// kernel's θ part computed once, [`Gp::pool_means`]). Fails if the pool's means are not the GP's
/// (a wrong prefix scaling or column), or if sharing loses what a search of each target's own
/// finds.
#[test]
fn bocps_grid_greedy_with_one_shared_pool_matches_per_target_searches() {
    use fcps::learner::bocps::{Bocps, BocpsConfig};
    let w = world("paper", 2);
    let sim = Physics::Analytic.backend(&w);
    let mut learner = Bocps::new(BocpsConfig::new(Settings::Tuned, &[]), w.launch)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let grid = w.evaluation_contexts(8);
    for (i, l) in fcps::sim::parity::random_launches(&w.launch, 150, 6)
        .iter()
        .enumerate()
    {
        let ctx = &grid[(i * 7) % grid.len()];
        let shot = sim
            .shoot(l, &w.noise, &mut rng, Record::ImpactOnly)
            .unwrap_or_else(|e| panic!("{e}"));
        let reward = w.reward.reward(&ctx.target, shot.flight.impact_xy(), l);
        learner
            .observe(ctx, &shot, reward)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    // The pool's means against the GP's own prediction at the same inputs.
    let pool: Vec<f64> = fcps::sim::parity::random_launches(&w.launch, 40, 7)
        .iter()
        .flat_map(|l| [l.elevation_rad, l.azimuth_rad, l.speed_mps])
        .collect();
    let contexts: Vec<(Vec<f64>, usize)> = grid[..5]
        .iter()
        .map(|c| (vec![c.target.x_m, c.target.y_m], 0))
        .collect();
    let gp = learner.gp();
    let means = gp
        .pool_means(gp.outputs_ref(), &contexts, &pool, 3)
        .unwrap_or_else(|e| panic!("{e}"));
    for (c, (prefix, _)) in contexts.iter().enumerate() {
        let xs: Vec<f64> = pool
            .chunks_exact(3)
            .flat_map(|t| prefix.iter().chain(t).copied())
            .collect();
        let direct = gp.predict(&xs).unwrap_or_else(|e| panic!("{e}"));
        for j in 0..40 {
            let (a, b) = (means[(c, j)], direct.mean[(0, j)]);
            assert!(
                (a - b).abs() < 1e-9 * (1.0 + b.abs()),
                "context {c}, point {j}: {a} vs {b}"
            );
        }
    }
    // Malformed requests are refused, not answered with a panic or a wrong row.
    let bad_column = [(vec![0.0, 0.0], 1)];
    let short_prefix = [(vec![0.0], 0)];
    assert!(
        gp.pool_means(gp.outputs_ref(), &bad_column, &pool, 3)
            .is_err()
    );
    assert!(
        gp.pool_means(gp.outputs_ref(), &short_prefix, &pool, 3)
            .is_err()
    );
    assert!(
        gp.pool_means(gp.outputs_ref(), &contexts, &pool[..7], 3)
            .is_err()
    );
    assert!(
        gp.pool_means(gp.outputs_ref(), &contexts, &pool, 6)
            .is_err()
    );
    // Shared pool against one search per target, by the posterior mean at the launch. The search
    // is random (candidates) and the mean surface multimodal, so a per-target search run twice
    // differs too: sharing must lose no more than that rerun does (measured: −0.014 against
    // −0.021 on average over the 64 targets).
    let shared = learner.greedy_many(&grid, &mut rng);
    let mean_at = |ctx: &Context, l: &Launch| {
        learner
            .inspect(ctx, &[l.elevation_rad, l.azimuth_rad, l.speed_mps])
            .unwrap_or_else(|e| panic!("{e}"))
            .values[0][0]
    };
    let (mut shared_gap, mut rerun_gap) = (0.0, 0.0);
    for (ctx, l) in grid.iter().zip(&shared) {
        let own = mean_at(ctx, &learner.greedy(ctx, &mut rng));
        let again = mean_at(ctx, &learner.greedy(ctx, &mut rng));
        shared_gap += (mean_at(ctx, l) - own) / grid.len() as f64;
        rerun_gap += (again - own) / grid.len() as f64;
    }
    assert!(
        shared_gap > rerun_gap - 0.02,
        "shared pool {shared_gap} below per-target searches, a rerun {rerun_gap}"
    );
}
