//! Contract of the outcome learner (`--method outcome`):
//! - the closed-form mean and variance of the reward equal a Monte Carlo estimate over a Gaussian
//!   impact, and the objective's gradient equals finite differences;
//! - on `flat` the learned impact model converges to the textbook range, faster along the
//!   azimuth than in world coordinates, and as well with every impact turned from the azimuth;
//! - the greedy launches of the 64 grid targets (one shared prediction, then a polish) reach the
//!   best E[R] of a dense grid over the launch box, to 1e-3;
//! - it stores what FCPS-BO stores, and a blocked shot or one that leaves the terrain enters at the
//!   point the episode was scored with;
//! - it learns where the bearing is not the azimuth (azimuth noise), is deterministic, and beats
//!   FCPS-BO at episode 50 on three fixed worlds; `authors` settings are refused.

use fcps::experiment::{NoObserver, RunConfig};
use fcps::learner::optimise::{Objective, to_array};
use fcps::learner::outcome::{ImpactFrame, OutcomeConfig, OutcomeLearner, reward_moments};
use fcps::learner::{Context, Learner, Settings};
use fcps::sim::{Outcome, Physics, Record, Shot};
use fcps::task::{EnvContext, Launch, TargetContext};
use fcps::world::World;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::common::{fcps, run_builtin, world};

fn ctx(x_m: f64, y_m: f64) -> Context {
    Context {
        target: TargetContext { x_m, y_m },
        env: EnvContext::default(),
    }
}

/// The outcome learner (`settings`) after `n` noisy random shots in `w` (analytic physics).
fn trained(w: &World, settings: Settings, n: usize, seed: u64) -> OutcomeLearner {
    trained_with(w, OutcomeConfig::new(settings, &[]), n, seed, 0.0)
}

/// The outcome learner (`config`) after `n` noisy random shots in `w` (analytic physics), each
/// impact point turned by `turn_rad` about the cannon (a bearing that differs from the azimuth
/// everywhere, as a steady crosswind would make it).
fn trained_with(
    w: &World,
    config: OutcomeConfig,
    n: usize,
    seed: u64,
    turn_rad: f64,
) -> OutcomeLearner {
    let mut learner =
        OutcomeLearner::new(config, w.launch, w.reward).unwrap_or_else(|e| panic!("{e}"));
    let sim = Physics::Analytic.backend(w);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for l in fcps::sim::parity::random_launches(&w.launch, n, seed) {
        let mut shot = sim
            .shoot(&l, &w.noise, &mut rng, Record::ImpactOnly)
            .unwrap_or_else(|e| panic!("{e}"));
        let [x, y, _] = shot.flight.impact_in_world;
        let (s, c) = turn_rad.sin_cos();
        shot.flight.impact_in_world[..2].copy_from_slice(&[c * x - s * y, s * x + c * y]);
        let reward = w
            .reward
            .reward(&ctx(0.0, 0.0).target, shot.flight.impact_xy(), &l);
        learner
            .observe(&ctx(0.0, 0.0), &shot, reward)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    learner
}

#[test]
fn reward_moments_equal_monte_carlo() {
    let w = world("paper", 1);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n = 400_000;
    for (mu, var, target, theta) in [
        ([3.0, -2.0], 0.4, (2.5, -1.0), [0.3, 1.0, 3.0]),
        ([-8.0, 6.0], 2.5, (-10.0, 11.0), [1.1, 2.4, 4.5]),
        ([0.1, 0.2], 0.01, (0.0, 0.0), [0.05, 5.0, 0.5]),
    ] {
        let t = TargetContext {
            x_m: target.0,
            y_m: target.1,
        };
        let launch = Launch {
            elevation_rad: theta[0],
            azimuth_rad: theta[1],
            speed_mps: theta[2],
        };
        let sd: f64 = f64::sqrt(var);
        let rewards: Vec<f64> = (0..n)
            .map(|_| {
                let zx: f64 = StandardNormal.sample(&mut rng);
                let zy: f64 = StandardNormal.sample(&mut rng);
                w.reward
                    .reward(&t, [mu[0] + sd * zx, mu[1] + sd * zy], &launch)
            })
            .collect();
        let m = rewards.iter().sum::<f64>() / n as f64;
        let dev2: Vec<f64> = rewards.iter().map(|r| (r - m).powi(2)).collect();
        let v = dev2.iter().sum::<f64>() / (n - 1) as f64;
        let se_m = (v / n as f64).sqrt();
        let se_v = (dev2.iter().map(|d| (d - v).powi(2)).sum::<f64>() / n as f64).sqrt()
            / (n as f64).sqrt();
        let (cm, cv) = reward_moments(&w.reward, &t, mu, var, &theta);
        assert!((cm - m).abs() < 4.0 * se_m, "mean {cm} vs MC {m} ± {se_m}");
        assert!(
            (cv - v).abs() < 4.0 * se_v,
            "variance {cv} vs MC {v} ± {se_v}"
        );
    }
}

#[test]
fn objective_gradient_equals_finite_differences() {
    let w = world("paper", 2);
    let learner = trained(&w, Settings::Tuned, 40, 3);
    let target = TargetContext {
        x_m: 4.0,
        y_m: -3.0,
    };
    for kappa in [0.0, 1.0] {
        let obj = learner.objective(&[], target, kappa);
        for theta in [[0.3, 5.5, 3.0], [0.8, 1.0, 2.0], [0.15, 3.0, 4.4]] {
            let (v, g) = obj.value_grad(&theta);
            assert!((v - obj.values(&theta)[0]).abs() < 1e-9);
            for k in 0..3 {
                let h = 1e-6;
                let (mut a, mut b) = (theta, theta);
                a[k] += h;
                b[k] -= h;
                let fd = (obj.values(&a)[0] - obj.values(&b)[0]) / (2.0 * h);
                assert!(
                    (g[k] - fd).abs() < 1e-4 * (1.0 + fd.abs()),
                    "κ {kappa}, θ {theta:?}, ∂{k}: {} vs {fd}",
                    g[k]
                );
            }
        }
    }
}

/// Random noisy shots over the whole box (most far beyond the target square); the error of the
/// predicted impact at 200 fresh launches that land 1–11 m out (the elevation noise spreads
/// impacts by up to ~0.9 m at long range; the one fitted noise sd averages it). Measured after 50
/// and 200 shots: median 0.13 → 0.075 m, largest 3.4 → 0.62 m along the azimuth; 0.39 → 0.12 m
/// and 4.0 → 1.24 m in world coordinates — and the same to 1e-6 m with every impact turned by
/// 0.3 rad from the azimuth: neither frame assumes the bearing is the azimuth.
#[test]
fn flat_impact_model_converges_to_the_textbook_range() {
    for turn in [0.0, 0.3] {
        let [(a50, _), (a200, aw200)] = flat_errors(ImpactFrame::Azimuth, turn);
        let [(w50, _), (w200, ww200)] = flat_errors(ImpactFrame::World, turn);
        let at = format!("impacts turned {turn} rad");
        assert!(
            a200 < 0.1,
            "{at}, azimuth frame: median after 200 shots {a200} m"
        );
        assert!(
            aw200 < 1.0,
            "{at}, azimuth frame: largest after 200 {aw200} m"
        );
        assert!(
            a50 < 0.2,
            "{at}, azimuth frame: median after 50 shots {a50} m"
        );
        assert!(
            w200 < 0.15,
            "{at}, world frame: median after 200 shots {w200} m"
        );
        assert!(
            ww200 < 1.5,
            "{at}, world frame: largest after 200 {ww200} m"
        );
        assert!(
            w200 < w50 / 2.0,
            "{at}, world frame converging: {w50} → {w200} m"
        );
        assert!(
            a50 < w50 / 2.0,
            "{at}: after 50 shots {a50} m against {w50} m"
        );
    }
}

/// The median and largest error of the predicted impact after 50 and 200 shots in `flat` under
/// `frame`, at 200 fresh launches that land 1–11 m out, each impact turned by `turn_rad`.
fn flat_errors(frame: ImpactFrame, turn_rad: f64) -> [(f64, f64); 2] {
    let w = world("flat", 1);
    let g = w.gravity_mps2;
    let median_worst = |n: usize| -> (f64, f64) {
        let mut config = OutcomeConfig::new(Settings::Tuned, &[]);
        config.frame = frame;
        let learner = trained_with(&w, config, n, 11, turn_rad);
        let mut errors = Vec::new();
        for l in fcps::sim::parity::random_launches(&w.launch, 2000, 12) {
            let range = l.speed_mps.powi(2) * (2.0 * l.elevation_rad).sin() / g;
            if !(1.0..=11.0).contains(&range) {
                continue;
            }
            let bearing = l.azimuth_rad + turn_rad;
            let want = [range * bearing.cos(), range * bearing.sin()];
            let (got, _) = learner
                .predict_impact(&[], &l)
                .unwrap_or_else(|e| panic!("{e}"));
            errors.push((got[0] - want[0]).hypot(got[1] - want[1]));
            if errors.len() == 200 {
                break;
            }
        }
        errors.sort_by(f64::total_cmp);
        (errors[errors.len() / 2], errors[errors.len() - 1])
    };
    [median_worst(50), median_worst(200)]
}

#[test]
fn greedy_for_the_grid_reaches_the_dense_grid_optimum() {
    let w = world("paper", 3);
    let learner = trained(&w, Settings::Tuned, 100, 5);
    let contexts = w.evaluation_contexts(8);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let greedy = learner.greedy_many(&contexts, &mut rng);
    // A dense grid over the launch box; its prediction is shared by every target.
    let (ne, na, nv) = (40, 90, 40);
    let b = w.launch;
    let mut grid = Vec::with_capacity(ne * na * nv * 3);
    for i in 0..ne {
        for j in 0..na {
            for k in 0..nv {
                grid.extend([
                    b.elevation_rad.min + b.elevation_rad.width() * i as f64 / (ne - 1) as f64,
                    b.azimuth_rad.min + b.azimuth_rad.width() * j as f64 / na as f64,
                    b.speed_mps.min + b.speed_mps.width() * k as f64 / (nv - 1) as f64,
                ]);
            }
        }
    }
    let p = learner
        .predict_many(&[], &grid)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut short = Vec::new();
    for (c, l) in contexts.iter().zip(&greedy) {
        let dense = grid
            .chunks_exact(3)
            .enumerate()
            .map(|(j, th)| {
                let mu = [p.mean[(0, j)], p.mean[(1, j)]];
                reward_moments(&w.reward, &c.target, mu, p.var_latent[j], th).0
            })
            .fold(f64::NEG_INFINITY, f64::max);
        let got = learner.objective(&[], c.target, 0.0).values(&to_array(l))[0];
        if got < dense - 1e-3 {
            short.push((c.target, got, dense));
        }
    }
    assert!(
        short.is_empty(),
        "greedy E[R] below the dense grid's by more than 1e-3: {short:?}"
    );
}

#[test]
fn stores_what_fcps_stores_and_scores_non_landings_at_their_point() {
    // Terrain of 5 m half extent: a long shot leaves it.
    let range = toml::Value::Array(vec![toml::Value::Float(-4.0), toml::Value::Float(4.0)]);
    let small = [
        ("targets.x_m".to_string(), range.clone()),
        ("targets.y_m".to_string(), range),
        ("terrain.half_extent_m".to_string(), toml::Value::Float(5.0)),
    ];
    let w = World::load_with("flat", 1, &small).unwrap_or_else(|e| panic!("{e}"));
    let mut learner = trained(&w, Settings::Tuned, 20, 2);
    let sim = Physics::Analytic.backend(&w);
    let cases = [
        // Commanded above the floor, realised into the ground: blocked at the muzzle.
        (0.02, -0.01, Outcome::Blocked),
        // Far beyond the 5 m terrain.
        (0.7, 0.7, Outcome::LeftTerrain),
    ];
    for (commanded_e, realised_e, outcome) in cases {
        let commanded = Launch {
            elevation_rad: commanded_e,
            azimuth_rad: 1.0,
            speed_mps: 4.5,
        };
        let realised = Launch {
            elevation_rad: realised_e,
            ..commanded
        };
        let flight = sim
            .fly(&realised, Record::ImpactOnly)
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(flight.outcome, outcome);
        let point = flight.impact_xy();
        let (before, _) = learner
            .predict_impact(&[], &commanded)
            .unwrap_or_else(|e| panic!("{e}"));
        let shot = Shot {
            commanded,
            realised,
            flight,
        };
        learner
            .observe(&ctx(0.0, 0.0), &shot, -1.0)
            .unwrap_or_else(|e| panic!("{e}"));
        let stored = learner.shots().last().unwrap_or_else(|| panic!("stored"));
        assert_eq!(
            stored.commanded, commanded,
            "the commanded launch, not the realised"
        );
        assert_eq!(stored.impact_xy, point);
        let (after, _) = learner
            .predict_impact(&[], &commanded)
            .unwrap_or_else(|e| panic!("{e}"));
        let dist = |p: [f64; 2]| (p[0] - point[0]).hypot(p[1] - point[1]);
        assert!(
            dist(after) < 0.5 * dist(before),
            "{outcome:?}: the prediction moves to the point ({before:?} → {after:?}, point {point:?})"
        );
    }
}

fn config(name: &str, settings: Settings, episodes: usize, seed: u64) -> RunConfig {
    crate::common::analytic_config(name, settings, episodes, seed)
}

/// Azimuth noise of 0.1 rad: the impact bearing scatters about the azimuth. Measured: mean grid
/// reward −0.170 at episode 10 and −0.051 at 50 along the azimuth; −1.42 and −0.081 in world
/// coordinates (`learner.frame = "world"`).
#[test]
fn learns_where_the_bearing_is_not_the_azimuth() {
    let noisy = [("noise.azimuth_sd_rad".to_string(), toml::Value::Float(0.1))];
    let w = World::load_with("flat", 1, &noisy).unwrap_or_else(|e| panic!("{e}"));
    let mut in_world = config("outcome", Settings::Tuned, 50, 1);
    in_world.overrides.insert(
        "learner.frame".to_string(),
        toml::Value::String("world".to_string()),
    );
    let mut finals = Vec::new();
    for c in [config("outcome", Settings::Tuned, 50, 1), in_world] {
        let r = run_builtin(&w, &c, None, &mut NoObserver).unwrap_or_else(|e| panic!("{e}"));
        let (first, last) = (r.checkpoints[0].mean_reward, r.checkpoints[4].mean_reward);
        assert!(
            r.episodes
                .iter()
                .any(|e| (e.realised.azimuth_rad - e.commanded.azimuth_rad).abs() > 0.05)
        );
        assert!(last > first, "{:?}: {first} → {last}", c.overrides);
        finals.push((first, last));
    }
    let [(a10, a50), (w10, w50)] = finals[..] else {
        panic!("two runs")
    };
    assert!(a50 > -0.1, "along the azimuth: {a10} → {a50}");
    assert!(w50 > -0.2 && w50 > w10 + 1.0, "world frame: {w10} → {w50}");
    assert!(a10 > w10 + 0.5, "at episode 10: {a10} against {w10}");
}

#[test]
fn same_seeds_same_run() {
    let w = world("random", 4);
    let c = config("outcome", Settings::Tuned, 30, 4);
    let a = run_builtin(&w, &c, None, &mut NoObserver).unwrap_or_else(|e| panic!("{e}"));
    let b = run_builtin(&w, &c, None, &mut NoObserver).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a.episodes, b.episodes);
    assert_eq!(a.checkpoints, b.checkpoints);
}

/// Mean grid reward at episode 50, analytic physics, against the authors' FCPS-BO. Measured:
/// outcome −0.050 / −0.062 / −0.061 against FCPS-BO −0.489 / −0.265 / −0.884 on worlds 1–3 (the
/// same worlds as the FCPS-BO against BO-CPS test), margins 0.44, 0.20, 0.82.
#[test]
fn beats_fcps_at_episode_50_on_three_worlds() {
    for seed in [1, 2, 3] {
        let w = world("random", seed);
        let o = run_builtin(
            &w,
            &config("outcome", Settings::Tuned, 50, seed),
            None,
            &mut NoObserver,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let f = run_builtin(
            &w,
            &config("fcps", Settings::Authors, 50, seed),
            None,
            &mut NoObserver,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let (ro, rf) = (o.checkpoints[4].mean_reward, f.checkpoints[4].mean_reward);
        assert_eq!(o.checkpoints[4].episode, 50);
        assert_eq!(o.episodes[..9], f.episodes[..9], "paired initial shots");
        assert!(ro > rf + 0.1, "seed {seed}: outcome {ro} vs fcps {rf}");
    }
}

#[test]
fn authors_settings_are_refused() {
    let out = fcps(&[
        "--method",
        "outcome",
        "--settings",
        "authors",
        "--world",
        "flat",
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("method `outcome` has no `authors` settings; allowed: tuned, fixed"),
        "{err}"
    );
}
