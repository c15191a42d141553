//! Contract: the authors' backend marches as their simulator does (0.1 m steps, the first step
//! below ground, a stop past 24 m); a shot that leaves the terrain or outlasts the time limit ends
//! as an explicit outcome carrying a point that scores like any other (the authors' marching too,
//! and with no horizontal speed); the README's documented shot lands at v²/g.

use fcps::sim::{Outcome, Physics, Record};
use fcps::task::{Launch, TargetContext};

use crate::common::{fcps, world};

#[test]
fn authors_marching_quantises_the_landing() {
    let w = world("flat", 1);
    let backend = Physics::Authors.backend(&w);
    let l = Launch {
        elevation_rad: 0.4,
        azimuth_rad: 0.0,
        speed_mps: 3.0,
    };
    let f = match backend.impact(&l) {
        Ok(f) => f,
        Err(e) => panic!("{e}"),
    };
    let range = 9.0 * 0.8_f64.sin() / w.gravity_mps2;
    // First 0.1 m step strictly past the true range (the height there is below ground).
    let expected = (range / 0.1).floor() * 0.1 + 0.1;
    assert_eq!(f.outcome, Outcome::Landed);
    assert!(
        (f.impact_in_world[0] - expected).abs() < 1e-9,
        "{} vs {expected}",
        f.impact_in_world[0]
    );
    assert!(f.impact_in_world[1].abs() < 1e-12);
}

#[test]
fn authors_stop_past_24_m() {
    let w = world("flat", 1);
    let l = Launch {
        elevation_rad: std::f64::consts::FRAC_PI_4,
        azimuth_rad: 0.0,
        speed_mps: 5.0,
    };
    let f = match Physics::Authors.backend(&w).impact(&l) {
        Ok(f) => f,
        Err(e) => panic!("{e}"),
    };
    assert_eq!(f.outcome, Outcome::LeftTerrain);
    assert!(
        (f.impact_in_world[0] - 24.1).abs() < 1e-9,
        "{:?}",
        f.impact_in_world
    );
}

#[test]
fn leaving_the_terrain_is_an_outcome_with_a_point() {
    // 45° at 5 m/s reaches 25.5 m: with the cannon looking along the diagonal it crosses x = 30?
    // No — shrink the terrain instead, via a concrete world with a 20 m half extent.
    let mut spec = world("flat", 1).to_spec();
    spec.terrain.half_extent_m = 20.0;
    let w = match spec.check("small", 1) {
        Ok(w) => w,
        Err(e) => panic!("{e}"),
    };
    let l = Launch {
        elevation_rad: std::f64::consts::FRAC_PI_4,
        azimuth_rad: 0.3,
        speed_mps: 5.0,
    };
    for physics in [Physics::Rapier, Physics::Analytic] {
        let f = match physics.backend(&w).fly(&l, Record::Trajectory) {
            Ok(f) => f,
            Err(e) => panic!("{e}"),
        };
        assert_eq!(f.outcome, Outcome::LeftTerrain, "{physics:?}");
        let [x, y] = f.impact_xy();
        assert!((x - 20.0).abs() < 1e-6, "{physics:?} leaves at x = {x}");
        assert!(
            (y - 20.0 * 0.3_f64.tan()).abs() < 1e-3,
            "{physics:?} y = {y}"
        );
        let r = w
            .reward
            .reward(&TargetContext { x_m: 0.0, y_m: 0.0 }, f.impact_xy(), &l);
        assert!(r.is_finite() && r < -20.0, "scored like any point: {r}");
        let traj = f.trajectory.unwrap_or_default();
        assert!(traj.len() > 10, "{physics:?} trajectory recorded");
    }
}

#[test]
fn outlasting_the_time_limit_is_an_outcome() {
    let mut spec = world("flat", 1).to_spec();
    spec.flight.max_secs = 2.0;
    let w = match spec.check("short", 1) {
        Ok(w) => w,
        Err(e) => panic!("{e}"),
    };
    let l = Launch {
        elevation_rad: 1.2,
        azimuth_rad: 1.0,
        speed_mps: 4.0,
    };
    for physics in [Physics::Rapier, Physics::Analytic] {
        let f = match physics.backend(&w).impact(&l) {
            Ok(f) => f,
            Err(e) => panic!("{e}"),
        };
        assert_eq!(f.outcome, Outcome::TimedOut, "{physics:?}");
        assert!((f.flight_secs - 2.0).abs() < 1e-9);
        let horizontal = 4.0 * 1.2_f64.cos() * 2.0;
        assert!((f.impact_xy()[0].hypot(f.impact_xy()[1]) - horizontal).abs() < 1e-3);
    }
}

#[test]
fn launch_into_the_ground_is_blocked_at_the_muzzle() {
    let w = world("flat", 1);
    // Into the ground, and with no speed to leave the muzzle (the authors' marching cannot step
    // the first; it reaches its first sample below ground 0.1 m on, as theirs did).
    for (elevation_rad, speed_mps, backends) in [
        (-0.05, 2.0, &[Physics::Rapier, Physics::Analytic][..]),
        (
            0.5,
            0.0,
            &[Physics::Rapier, Physics::Analytic, Physics::Authors][..],
        ),
    ] {
        let l = Launch {
            elevation_rad,
            azimuth_rad: 0.0,
            speed_mps,
        };
        for &physics in backends {
            let f = match physics.backend(&w).impact(&l) {
                Ok(f) => f,
                Err(e) => panic!("{e}"),
            };
            assert_eq!(f.outcome, Outcome::Blocked, "{physics:?}: {l:?} {f:?}");
            assert!(
                f.flight_secs == 0.0 && f.impact_xy()[0].abs() < 1e-6 && f.incidence_rad.is_none(),
                "{physics:?}: {l:?} {f:?}"
            );
        }
    }
}

#[test]
fn documented_shot_lands_at_v_squared_over_g() {
    let out = fcps(&[
        "shoot",
        "--world",
        "flat",
        "--elevation-rad",
        "0.7854",
        "--azimuth-rad",
        "0",
        "--speed-mps",
        "5",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = match serde_json::from_slice(&out.stdout) {
        Ok(v) => v,
        Err(e) => panic!("{e}"),
    };
    let x = v["flight"]["impact_in_world"][0]
        .as_f64()
        .unwrap_or(f64::NAN);
    let y = v["flight"]["impact_in_world"][1]
        .as_f64()
        .unwrap_or(f64::NAN);
    assert!((x - 25.0 / 0.981).abs() < 1e-3, "x = {x}");
    assert!(y.abs() < 1e-6);
    assert_eq!(v["flight"]["outcome"], "landed");
}

#[test]
fn target_gives_the_reward() {
    // On `flat` the ball starts and lands with its centre one radius above the ground, so the
    // impact is the textbook range v²·sin 2θ / g along the azimuth: an expected value that does
    // not come from the program under test.
    let (e, az, v, g) = (0.5_f64, 1.0_f64, 3.0_f64, 0.981);
    let range = v * v * (2.0 * e).sin() / g;
    let (x, y) = (range * az.cos(), range * az.sin());
    let (tx, ty) = (2.0, -1.0);
    // R = −0.05·[|hit − target|² + 0.1·v + 3·θ_elev²] (worlds/flat.toml).
    let expected = -0.05 * ((x - tx).powi(2) + (y - ty).powi(2) + 0.1 * v + 3.0 * e * e);
    for physics in ["analytic", "rapier"] {
        let out = fcps(&[
            "shoot",
            "--world",
            "flat",
            "--elevation-rad",
            "0.5",
            "--azimuth-rad",
            "1",
            "--speed-mps",
            "3",
            "--target",
            "2,-1",
            "--physics",
            physics,
            "--json",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
        let r = v["reward"].as_f64().unwrap_or(f64::NAN);
        // Analytic to its solver tolerance; rapier within its measured parity (2 mm moves this
        // reward by < 1e-3).
        let tol = if physics == "analytic" { 1e-9 } else { 1e-3 };
        assert!((r - expected).abs() < tol, "{physics}: {r} vs {expected}");
    }
}

/// The authors' marching with no horizontal speed (it once reported a null flight time at speed
/// 0, and a landing after the time limit at elevation π/2), and its time limit (once ignored).
#[test]
fn authors_backend_without_horizontal_speed_and_within_the_time_limit() {
    let w = world("flat", 1);
    let g = w.gravity_mps2;
    let authors = Physics::Authors.backend(&w);
    let fly = |b: &dyn fcps::sim::Ballistics, l: Launch| match b.impact(&l) {
        Ok(f) => f,
        Err(e) => panic!("{e}"),
    };
    let still = fly(
        authors.as_ref(),
        Launch {
            elevation_rad: 0.5,
            azimuth_rad: 0.0,
            speed_mps: 0.0,
        },
    );
    assert_eq!(still.outcome, Outcome::Blocked);
    assert_eq!(still.flight_secs.to_bits(), 0.0_f64.to_bits());
    assert!(still.impact_xy()[0].abs() < 1e-12 && still.impact_xy()[1].abs() < 1e-12);
    let up = fly(
        authors.as_ref(),
        Launch {
            elevation_rad: std::f64::consts::FRAC_PI_2,
            azimuth_rad: 0.0,
            speed_mps: 4.0,
        },
    );
    assert_eq!(up.outcome, Outcome::Landed);
    assert!((up.flight_secs - 2.0 * 4.0 / g).abs() < 1e-9, "{up:?}");
    let mut spec = w.to_spec();
    spec.flight.max_secs = 2.0;
    let short = spec.check("short", 1).unwrap_or_else(|e| panic!("{e}"));
    let authors = Physics::Authors.backend(&short);
    for (elevation_rad, speed_mps) in [(1.2, 4.0), (std::f64::consts::FRAC_PI_2, 4.0)] {
        let f = fly(
            authors.as_ref(),
            Launch {
                elevation_rad,
                azimuth_rad: 1.0,
                speed_mps,
            },
        );
        assert_eq!(f.outcome, Outcome::TimedOut, "{f:?}");
        let step_secs = 0.1 / (speed_mps * elevation_rad.cos()).max(1e-300);
        assert!(
            f.flight_secs >= 2.0 && f.flight_secs <= 2.0 + step_secs.min(1.0),
            "{f:?}"
        );
    }
}

/// rapier caps a body's speed at 400 m/s (flight times beyond it were wrong, positions right): a
/// world may ask for up to 400 m/s, where rapier's flight time matches the analytic one, and a
/// faster realised launch is a typed error, not a mistimed shot.
#[test]
fn speeds_beyond_what_rapier_flies_are_refused() {
    let mut spec = world("flat", 1).to_spec();
    spec.launch.speed_mps.max = fcps::world::MAX_SPEED_MPS;
    let fast = spec.check("fast", 1).unwrap_or_else(|e| panic!("{e}"));
    let at = |speed_mps: f64| Launch {
        elevation_rad: 0.5,
        azimuth_rad: 0.3,
        speed_mps,
    };
    let rapier = Physics::Rapier.backend(&fast);
    let analytic = Physics::Analytic.backend(&fast);
    for v in [100.0, 399.0, 400.0] {
        let (r, a) = match (rapier.impact(&at(v)), analytic.impact(&at(v))) {
            (Ok(r), Ok(a)) => (r, a),
            other => panic!("{v}: {other:?}"),
        };
        assert_eq!(r.outcome, a.outcome);
        assert!(
            (r.flight_secs - a.flight_secs).abs() < 1e-4,
            "{v}: {r:?} vs {a:?}"
        );
    }
    match rapier.impact(&at(450.0)) {
        Err(e) => assert!(e.to_string().contains("400"), "{e}"),
        Ok(f) => panic!("450 m/s flown: {f:?}"),
    }
    spec.launch.speed_mps.max = 401.0;
    let err = spec
        .check("too-fast", 1)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        err.contains("launch.speed_mps") && err.contains("400"),
        "{err}"
    );
    // What is flown counts: 350 m/s commanded, scaled by a powder charge of up to 1.2, is 420.
    let mut powder = world("powder", 1).to_spec();
    powder.launch.speed_mps.max = 350.0;
    let err = powder
        .check("strong-powder", 1)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        err.contains("launch.speed_mps") && err.contains("speed factor"),
        "{err}"
    );
    powder.launch.speed_mps.max = 300.0;
    assert!(powder.check("powder-ok", 1).is_ok());
}

#[test]
fn rapier_flights_in_one_batch_are_each_the_flight_alone() {
    // A hilly world whose flights end every way: landings on the hills, shots off the edge (a
    // 30 m square), lobs past the time limit (4 s), launches into the ground; and launches rapier
    // refuses, between them.
    let mut spec = world("random", 2).to_spec();
    spec.terrain.half_extent_m = 15.0;
    spec.flight.max_secs = 4.0;
    let w = spec.check("batch", 2).unwrap_or_else(|e| panic!("{e}"));
    let mut launches = fcps::sim::parity::random_launches(&w.launch, 300, 7);
    let at = |elevation_rad: f64, speed_mps: f64| Launch {
        elevation_rad,
        azimuth_rad: 0.7,
        speed_mps,
    };
    for (i, l) in [
        at(0.6, 14.0),     // off the edge
        at(1.45, 14.0),    // past the time limit
        at(-0.05, 2.0),    // into the ground
        at(0.5, 450.0),    // too fast for rapier
        at(f64::NAN, 3.0), // not a launch
    ]
    .into_iter()
    .enumerate()
    {
        launches.insert(40 * i + 3, l);
    }
    // More than one physics world's worth, each recorded or not.
    assert!(launches.len() > 2 * fcps::sim::rapier::BATCH_FLIGHTS);
    let batch: Vec<(Launch, Record)> = launches
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let record = if i % 3 == 0 {
                Record::Trajectory
            } else {
                Record::ImpactOnly
            };
            (*l, record)
        })
        .collect();
    let rapier = fcps::sim::rapier::RapierBallistics::new(&w);
    let together = rapier.flights(&batch);
    assert_eq!(together.len(), batch.len());
    let mut seen = std::collections::BTreeSet::new();
    for ((l, record), f) in batch.iter().zip(&together) {
        let alone = fcps::sim::Ballistics::fly(&rapier, l, *record);
        // Bit for bit: the same outcome, point, time, incidence and samples, or the same error
        // (compared as printed: a float prints as the shortest text that reads back to it, and
        // a refused NaN launch equals itself this way).
        assert_eq!(format!("{f:?}"), format!("{alone:?}"), "{l:?}");
        seen.insert(match f {
            Ok(f) => format!("{:?}", f.outcome),
            Err(_) => "refused".to_string(),
        });
        if let Ok(f) = f {
            assert_eq!(f.trajectory.is_some(), *record == Record::Trajectory);
        }
    }
    for what in ["Landed", "LeftTerrain", "TimedOut", "Blocked", "refused"] {
        assert!(seen.contains(what), "no flight ended {what}: {seen:?}");
    }
    // The trait's batch gives the same flights (impact only).
    let impacts = fcps::sim::Ballistics::impacts(&rapier, &launches);
    for (f, g) in impacts.iter().zip(&together) {
        let strip = |f: &Result<fcps::sim::Flight, fcps::sim::SimError>| {
            f.clone().map(|mut f| {
                f.trajectory = None;
                f
            })
        };
        assert_eq!(format!("{:?}", strip(f)), format!("{:?}", strip(g)));
    }
}

/// The analytic model's bound on the miss distance ([`Ballistics::impact_distance_bound`]) never
/// exceeds the miss, whatever the outcome — landings on hills and hollows, launches blocked at the
/// muzzle, balls leaving the square, flights cut by the time limit — for points at the impact, a
/// ball's radius or a metre from it, and anywhere on the square; and it rules out most of the
/// square for most launches (what lets the oracle skip their flights).
#[test]
fn the_analytic_miss_bound_never_exceeds_the_miss() {
    use rand::{RngExt, SeedableRng};
    let mut short = world("random", 3).to_spec();
    short.flight.max_secs = 0.6;
    let short = match short.check("short", 3) {
        Ok(w) => w,
        Err(e) => panic!("{e}"),
    };
    let mut seen = std::collections::BTreeSet::new();
    let (mut far, mut anywhere) = (0, 0);
    for w in [
        world("random", 1),
        world("random", 3),
        world("flat", 1),
        short,
    ] {
        let sim = Physics::Analytic.backend(&w);
        let half = w.terrain.half_extent_m();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..3000 {
            let l = Launch {
                elevation_rad: rng.random_range(-0.3..1.45),
                azimuth_rad: rng.random_range(0.0..std::f64::consts::TAU),
                speed_mps: rng.random_range(0.0..6.0),
            };
            let f = match sim.impact(&l) {
                Ok(f) => f,
                Err(e) => panic!("{}: {l:?}: {e}", w.name),
            };
            seen.insert(f.outcome.name());
            let at = f.impact_xy();
            let angle = rng.random_range(0.0..std::f64::consts::TAU);
            let near = |r: f64| [at[0] + r * angle.cos(), at[1] + r * angle.sin()];
            let uniform = [rng.random_range(-half..half), rng.random_range(-half..half)];
            for (q, is_uniform) in [
                (at, false),
                (near(w.ball_radius_m), false),
                (near(1.0), false),
                (uniform, true),
            ] {
                let Some(bound) = sim.impact_distance_bound(&l, q) else {
                    panic!("{}: no bound for {l:?}", w.name)
                };
                let miss = (at[0] - q[0]).hypot(at[1] - q[1]);
                assert!(
                    bound <= miss,
                    "{}: {l:?} {:?} at {at:?}: bound {bound} > miss {miss} from {q:?}",
                    w.name,
                    f.outcome
                );
                if is_uniform {
                    anywhere += 1;
                    far += usize::from(bound > 1.0);
                }
            }
        }
    }
    for outcome in [
        Outcome::Landed,
        Outcome::Blocked,
        Outcome::LeftTerrain,
        Outcome::TimedOut,
    ] {
        assert!(
            seen.contains(outcome.name()),
            "{outcome:?} never seen: {seen:?}"
        );
    }
    assert!(
        far * 10 > anywhere * 7,
        "the bound rules out a metre for {far} of {anywhere} points anywhere"
    );
}
