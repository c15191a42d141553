//! Contract of the oracle: on a few targets it matches a brute-force grid search (it is never
//! worse than the grid's best and within 0.01 of it), and no learner's evaluation shot beats it by
//! more than 1e-3, in analytic physics; in rapier its reward is rapier's for its launch, never
//! below the analytic oracle's launch flown in rapier, and no rapier evaluation shot beats it.

use fcps::experiment::oracle::{OracleProblem, solve_target};
use fcps::experiment::{NoObserver, RunConfig, oracle_for};
use fcps::learner::Settings;
use fcps::sim::Physics;
use fcps::task::{Launch, TargetContext};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::common::world;

#[test]
fn oracle_matches_a_brute_force_grid() {
    let w = world("random", 1);
    let sim = Physics::Analytic.backend(&w);
    let b = w.launch;
    let (ne, na, nv) = (40, 90, 40);
    for target in [
        TargetContext {
            x_m: 7.0,
            y_m: -3.0,
        },
        TargetContext {
            x_m: -11.0,
            y_m: 11.0,
        },
        TargetContext { x_m: 1.5, y_m: 4.0 },
    ] {
        let mut grid_best = f64::NEG_INFINITY;
        for i in 0..ne {
            for j in 0..na {
                for k in 0..nv {
                    let l = Launch {
                        elevation_rad: b.elevation_rad.min
                            + b.elevation_rad.width() * i as f64 / (ne - 1) as f64,
                        azimuth_rad: b.azimuth_rad.min
                            + b.azimuth_rad.width() * j as f64 / na as f64,
                        speed_mps: b.speed_mps.min
                            + b.speed_mps.width() * k as f64 / (nv - 1) as f64,
                    };
                    if let Ok(f) = sim.impact(&l) {
                        grid_best = grid_best.max(w.reward.reward(&target, f.impact_xy(), &l));
                    }
                }
            }
        }
        let problem = OracleProblem {
            analytic: sim.as_ref(),
            physics: sim.as_ref(),
            bounds: &b,
            reward: &w.reward,
            target: &target,
            act: &|l: &Launch| *l,
            seeds: &[],
        };
        let o = solve_target(&problem, &mut ChaCha8Rng::seed_from_u64(2));
        assert!(
            o.reward >= grid_best - 1e-9,
            "{target:?}: oracle {} below grid {grid_best}",
            o.reward
        );
        assert!(
            o.reward - grid_best < 0.01,
            "{target:?}: oracle {} far above grid {grid_best}?",
            o.reward
        );
    }
}

#[test]
fn no_evaluation_shot_beats_the_oracle() {
    let w = world("random", 2);
    let oracle = oracle_for(&w, Physics::Analytic, 8, 2);
    for settings in [Settings::Authors, Settings::Tuned] {
        let config = RunConfig {
            method: crate::common::method("fcps"),
            settings,
            episodes: 100,
            initial: 9,
            eval_every: 10,
            grid: 8,
            physics: Physics::Analytic,
            world_seed: 2,
            learner_seed: 0,
            repeat: 0,
            overrides: Default::default(),
        };
        let r = crate::common::run_builtin(&w, &config, Some(oracle.clone()), &mut NoObserver)
            .unwrap_or_else(|e| panic!("{e}"));
        for cp in &r.checkpoints {
            for (o, achieved) in oracle.iter().zip(&cp.rewards) {
                assert!(
                    *achieved <= o.reward + 1e-3,
                    "{settings:?} episode {}: {achieved} beats oracle {}",
                    cp.episode,
                    o.reward
                );
            }
            assert!(cp.mean_regret.is_some_and(|r| r >= -1e-3));
        }
    }
}

/// The oracle in rapier physics, apart from the analytic one it searches on: its reward is what
/// rapier gives its launch (bit for bit), it is never worse in rapier than the analytic oracle's
/// own launch, and no evaluation shot of a rapier run beats it.
#[test]
fn the_rapier_oracle_decides_in_rapier() {
    let w = world("random", 2);
    let grid = 4;
    let rapier_oracle = oracle_for(&w, Physics::Rapier, grid, 2);
    let analytic_oracle = oracle_for(&w, Physics::Analytic, grid, 2);
    let rapier = Physics::Rapier.backend(&w);
    let in_rapier = |t: &TargetContext, l: &Launch| {
        let f = rapier.impact(l).unwrap_or_else(|e| panic!("{e}"));
        w.reward.reward(t, f.impact_xy(), l)
    };
    assert_eq!(rapier_oracle.len(), grid * grid);
    for (o, a) in rapier_oracle.iter().zip(&analytic_oracle) {
        assert_eq!(o.target, a.target);
        assert_eq!(
            in_rapier(&o.target, &o.launch).to_bits(),
            o.reward.to_bits(),
            "{o:?}"
        );
        let analytic_in_rapier = in_rapier(&a.target, &a.launch);
        assert!(
            o.reward >= analytic_in_rapier,
            "{:?}: rapier oracle {} < analytic oracle's launch in rapier {analytic_in_rapier}",
            o.target,
            o.reward
        );
    }
    let config = RunConfig {
        method: crate::common::method("fcps"),
        settings: Settings::Authors,
        episodes: 60,
        initial: 9,
        eval_every: 10,
        grid,
        physics: Physics::Rapier,
        world_seed: 2,
        learner_seed: 0,
        repeat: 0,
        overrides: Default::default(),
    };
    let r = crate::common::run_builtin(&w, &config, Some(rapier_oracle.clone()), &mut NoObserver)
        .unwrap_or_else(|e| panic!("{e}"));
    for cp in &r.checkpoints {
        for (o, achieved) in rapier_oracle.iter().zip(&cp.rewards) {
            assert!(
                *achieved <= o.reward + 1e-3,
                "episode {}: {achieved} beats the oracle {}",
                cp.episode,
                o.reward
            );
        }
    }
}

/// The flat-ground reference: on `flat` it is the oracle itself (nothing to not know); in a world
/// with hills it is never better than the oracle and misses where hills are in the way. Measured
/// (analytic): mean regret 3e-11 on flat, 0.103 in paper world 3 with 7 of 64 targets above 0.1.
#[test]
fn flat_ground_policy_is_the_oracle_without_hills_and_worse_with_them() {
    use fcps::experiment::oracle::flat_ground_rewards;
    for (name, hilly) in [("flat", false), ("random", true)] {
        let w = world(name, 3);
        let oracle = oracle_for(&w, Physics::Analytic, 8, 3);
        let contexts = w.evaluation_contexts(8);
        let flat = flat_ground_rewards(&w, Physics::Analytic, &contexts, 3);
        assert_eq!(flat.len(), 64);
        let regrets: Vec<f64> = oracle
            .iter()
            .zip(&flat)
            .map(|(o, f)| o.reward - f.unwrap_or_else(|| panic!("every flight lands")))
            .collect();
        // The oracle's own record carries the same numbers.
        for (o, f) in oracle.iter().zip(&flat) {
            assert_eq!(o.flat_ground_reward, *f);
        }
        assert!(regrets.iter().all(|r| *r > -1e-3), "{name}: {regrets:?}");
        let mean = regrets.iter().sum::<f64>() / 64.0;
        let far = regrets.iter().filter(|r| **r > 0.1).count();
        if hilly {
            assert!(
                mean > 0.02 && far >= 3,
                "{name}: mean {mean}, {far} targets > 0.1"
            );
        } else {
            assert!(mean < 1e-3 && far == 0, "{name}: mean {mean}");
        }
    }
}

/// The main job says how many contexts its oracle solves: the grid's 64 targets in a world
/// without environments, and 64 in each of `powder`'s three (192 contexts, as its oracle file
/// holds) — "64 grid targets" there undercounted the work threefold.
#[test]
fn the_main_job_announces_the_oracles_contexts() {
    for (name, said, contexts) in [
        ("flat", "oracle for 64 grid targets (", 64),
        (
            "powder",
            "oracle for 64 grid targets in 3 environments (192 contexts)",
            192,
        ),
    ] {
        let out = std::env::temp_dir().join(format!("fcps-oracle-announce-{name}"));
        let _ = std::fs::remove_dir_all(&out);
        let dir = out.to_string_lossy().to_string();
        let o = crate::common::fcps(&[
            "--world",
            name,
            "--episodes",
            "10",
            "--physics",
            "analytic",
            "--no-record",
            "--out",
            &dir,
        ]);
        let text =
            String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{name}: {text}");
        assert!(text.contains(said), "{name}: {text}");
        let files: Vec<_> = std::fs::read_dir(out.join("oracle"))
            .unwrap_or_else(|e| panic!("{e}"))
            .flatten()
            .collect();
        assert_eq!(files.len(), 1, "{name}: one oracle file");
        let held: Vec<serde_json::Value> = serde_json::from_str(
            &std::fs::read_to_string(files[0].path()).unwrap_or_else(|e| panic!("{e}")),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(held.len(), contexts, "{name}: the file's contexts");
        let _ = std::fs::remove_dir_all(&out);
    }
}

/// The analytic model counting its flights, with its miss bound or without.
struct Counted<'a> {
    sim: &'a dyn fcps::sim::Ballistics,
    bounded: bool,
    flights: std::sync::atomic::AtomicUsize,
}

impl fcps::sim::Ballistics for Counted<'_> {
    fn fly(
        &self,
        realised: &Launch,
        record: fcps::sim::Record,
    ) -> Result<fcps::sim::Flight, fcps::sim::SimError> {
        self.flights
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.sim.fly(realised, record)
    }

    fn impact_distance_bound(&self, realised: &Launch, point_xy: [f64; 2]) -> Option<f64> {
        self.bounded
            .then(|| self.sim.impact_distance_bound(realised, point_xy))
            .flatten()
    }
}

/// The candidates whose bound rules them out are not flown, and the answer is the one with every
/// candidate flown, bit for bit, for the grid's search and the training targets' (whose two
/// finalists make the cut-off sharpest), with and without the landing family's seeds.
#[test]
fn skipping_ruled_out_candidates_changes_no_answer() {
    use fcps::experiment::oracle::{OracleBudget, landing_family, solve_target_with};
    let w = world("random", 3);
    let sim = Physics::Analytic.backend(&w);
    let (mut screened, mut all) = (0, 0);
    for (i, target) in w
        .evaluation_contexts(4)
        .iter()
        .map(|c| c.target)
        .enumerate()
    {
        let family = landing_family(
            &w.launch,
            &target,
            w.gravity_mps2,
            w.ball_start_in_world()[2],
            w.terrain.height(target.x_m, target.y_m) + w.ball_radius_m,
            1.0,
            60,
        );
        for budget in [OracleBudget::GRID, OracleBudget::TRAINING] {
            for seeds in [&family[..], &[]] {
                let solve = |bounded: bool| {
                    let counted = Counted {
                        sim: sim.as_ref(),
                        bounded,
                        flights: Default::default(),
                    };
                    let problem = OracleProblem {
                        analytic: &counted,
                        physics: &counted,
                        bounds: &w.launch,
                        reward: &w.reward,
                        target: &target,
                        act: &|l: &Launch| *l,
                        seeds,
                    };
                    let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
                    let o = solve_target_with(&problem, &budget, &mut rng);
                    (o, counted.flights.into_inner())
                };
                let (fast, fast_flights) = solve(true);
                let (slow, slow_flights) = solve(false);
                assert_eq!(
                    format!("{fast:?}"),
                    format!("{slow:?}"),
                    "{target:?} {budget:?}"
                );
                screened += fast_flights;
                all += slow_flights;
            }
        }
    }
    // Of the candidates (a third to half of all flights; the polishes are the rest), most are
    // ruled out.
    assert!(
        screened * 4 < all * 3,
        "{screened} flights with the bound against {all}"
    );
}
