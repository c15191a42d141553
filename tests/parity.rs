//! Contract: over 200 random launches from the paper's launch box on `flat`, `fixed-hills` and five
//! random paper worlds, rapier (heightfield collider, rigid body, default 1/60 s step, 0.05 m cells)
//! and the analytic model (smooth surface, exact to 1e-9 m) agree:
//! - every launch has the same outcome in both (measured: 0 mismatches in 2,000);
//! - every landing both make, grazing ones included, is within 2 mm (measured max 1.3 mm over paper
//!   seeds 1–5 × 300 launches, 0.8 mm over 1,000 on `fixed-hills`), except a launch whose analytic
//!   path passes within 1 mm of the surface before it lands (one surface may touch there and the
//!   other clear by microns): those are counted and printed, and must stay rare;
//! - over landings at an incidence ≥ 0.1 rad, within 1 mm (measured max 0.55 mm, p95 ≤ 0.16 mm);
//!   the median over all landings within 0.1 mm;
//! - every flight of either backend keeps the physics invariants: a landing has a positive time,
//!   lies ahead of the muzzle along the launch's direction, and its flight time agrees within 2 ms;
//!   a launch the ground blocks at the muzzle is `blocked` (time 0, at the muzzle) in both.
//!
//! A sweep of 1,000 low launches (elevation ≤ 0.15 rad, where the grazing landings are) holds the
//! same invariants and outcomes, every landing within 6 mm and 5 ms with no exemption (measured max
//! 5.0 mm and 4.1 ms: at grazing incidence a surface difference δz moves the impact by
//! δz / tan(incidence)); before the contact fix about 3 % of them landed behind the cannon at a
//! negative time. Two such launches now land where the analytic model (which agrees with an
//! independent oracle there) says.
//!
//! Where a hill is too narrow for the cells to follow it within the ball's radius, every command that
//! loads the world says so (no paper or shipped world has one).
//!
//! On `flat`, both match the textbook range v² sin 2θ / g and flight time 2 v sin θ / g: analytic to
//! 1e-6 m and 1e-9 s, rapier to 0.5 mm and 5e-5 s (measured 0.12 mm and 1.4e-5 s).

use fcps::sim::parity::{compare, random_launches, summarise};
use fcps::sim::{Flight, Outcome, Physics};
use fcps::task::Launch;
use fcps::world::World;

use crate::common::world;

const LAUNCHES: usize = 200;
const STEEP_RAD: f64 = 0.1;
/// Every landing both backends make, grazing included, within this (measured max 1.3 mm).
const LANDED_BOUND_M: f64 = 2e-3;
/// ... and their flight times within this (measured max 0.9 ms).
const LANDED_BOUND_SECS: f64 = 2e-3;
/// Low launches (elevation ≤ 0.15 rad) land at grazing incidence, where a surface difference δz
/// moves the impact by δz / tan(incidence): every one within this (measured max 5.0 mm over 1,000).
const LOW_BOUND_M: f64 = 6e-3;
/// ... and its flight time within this (measured max 4.1 ms).
const LOW_BOUND_SECS: f64 = 5e-3;
/// A launch whose analytic path comes this close to the surface before it lands is exempt.
const NEAR_GRAZE_M: f64 = 1e-3;

/// The closest the analytic path of `l` comes to the smooth surface (ball clearance: centre distance
/// minus radius) between leaving the muzzle and its final approach to the landing at `t_land`,
/// from 2 ms samples: the departure (clearance rising from the muzzle) and the approach (falling
/// to the landing) are left out, so what is left are the dips of a pass over the ground.
fn near_graze_m(w: &World, l: &Launch, t_land: f64) -> f64 {
    let start = w.ball_start_in_world();
    let v = l.velocity_in_world();
    let g = w.gravity_mps2;
    let n = ((t_land / 2e-3).ceil() as usize).max(2);
    let c: Vec<f64> = (0..=n)
        .map(|i| {
            let t = t_land * i as f64 / n as f64;
            let p = [
                start[0] + v[0] * t,
                start[1] + v[1] * t,
                start[2] + v[2] * t - 0.5 * g * t * t,
            ];
            w.terrain.project(p).signed_distance_m - w.ball_radius_m
        })
        .collect();
    let mut i0 = 0;
    while i0 < n && c[i0 + 1] >= c[i0] {
        i0 += 1;
    }
    let mut i1 = n;
    while i1 > i0 && c[i1 - 1] >= c[i1] {
        i1 -= 1;
    }
    c[i0..=i1].iter().copied().fold(f64::INFINITY, f64::min)
}

/// The physics invariants of one flight of `l` (see the module doc).
fn check_invariants(w: &World, l: &Launch, f: &Flight, label: &str) {
    let start = w.ball_start_in_world();
    if f.outcome == Outcome::Blocked {
        let [x, y] = f.impact_xy();
        assert!(
            f.flight_secs == 0.0 && (x - start[0]).hypot(y - start[1]) <= w.ball_radius_m,
            "{label}: a blocked launch away from the muzzle or after a time: {l:?} {f:?}"
        );
        return;
    }
    assert!(f.flight_secs > 0.0, "{label}: {l:?} {f:?}");
    if f.outcome != Outcome::Landed {
        return;
    }
    let (sa, ca) = l.azimuth_rad.sin_cos();
    let along = (f.impact_in_world[0] - start[0]) * ca + (f.impact_in_world[1] - start[1]) * sa;
    // The contact point may sit up to one radius behind the centre on a slope.
    assert!(
        along >= -w.ball_radius_m,
        "{label}: landing behind the muzzle ({along} m along): {l:?} {f:?}"
    );
}

/// Flies `launches` through both backends and holds them to the contract; returns how many
/// landings were exempt as near grazes.
fn check_launches(
    w: &World,
    launches: &[Launch],
    label: &str,
    bound_m: f64,
    bound_secs: f64,
) -> usize {
    let rapier = Physics::Rapier.backend(w);
    let analytic = Physics::Analytic.backend(w);
    let mut exempt = 0;
    for l in launches {
        let (fr, fa) = match (rapier.impact(l), analytic.impact(l)) {
            (Ok(r), Ok(a)) => (r, a),
            (r, a) => panic!("{label}: {l:?}: rapier {r:?}, analytic {a:?}"),
        };
        check_invariants(w, l, &fr, &format!("{label} rapier"));
        check_invariants(w, l, &fa, &format!("{label} analytic"));
        assert_eq!(fr.outcome, fa.outcome, "{label}: {l:?}: {fr:?} vs {fa:?}");
        if fr.outcome != Outcome::Landed {
            continue;
        }
        let [xr, yr] = fr.impact_xy();
        let [xa, ya] = fa.impact_xy();
        let gap = (xr - xa).hypot(yr - ya);
        let dt = (fr.flight_secs - fa.flight_secs).abs();
        if gap > bound_m || dt > bound_secs {
            let near = near_graze_m(w, l, fa.flight_secs);
            assert!(
                near < NEAR_GRAZE_M,
                "{label}: {l:?}: impact gap {gap} m, time gap {dt} s, closest pass {near} m"
            );
            exempt += 1;
            println!(
                "{label}: exempt {l:?}: impact gap {gap:.2e} m, time gap {dt:.2e} s, closest pass {near:.2e} m"
            );
        }
    }
    if exempt > 0 {
        println!(
            "{label}: {exempt} of {} launches exempt as near grazes",
            launches.len()
        );
    }
    exempt
}

fn check_world(name: &str, seed: u64) {
    let w = world(name, seed);
    let launches = random_launches(&w.launch, LAUNCHES, 1000 + seed);
    let label = format!("{name} seed {seed}");
    let exempt = check_launches(&w, &launches, &label, LANDED_BOUND_M, LANDED_BOUND_SECS);
    assert!(exempt <= LAUNCHES / 100, "{label}: {exempt} exempt");
    let rapier = Physics::Rapier.backend(&w);
    let analytic = Physics::Analytic.backend(&w);
    let cases = match compare(rapier.as_ref(), analytic.as_ref(), &launches) {
        Ok(c) => c,
        Err(e) => panic!("{name}: {e}"),
    };
    let stats = summarise(&cases, STEEP_RAD);
    let label = format!("{label}: {stats:?}");
    assert_eq!(stats.outcome_mismatches, 0, "{label}");
    assert!(stats.steep.max_m <= 1e-3, "{label}");
    assert!(stats.landed.median_m <= 1e-4, "{label}");
    assert!(stats.steep.count >= LAUNCHES / 2, "{label}");
}

#[test]
fn low_launches_agree_on_outcome_time_and_direction() {
    let mut exempt = 0;
    for seed in 1..=5 {
        let w = world("random", seed);
        let mut low = w.launch;
        low.elevation_rad.max = 0.15;
        let launches = random_launches(&low, 200, 77 + seed);
        let label = format!("low launches, paper seed {seed}");
        exempt += check_launches(&w, &launches, &label, LOW_BOUND_M, LOW_BOUND_SECS);
    }
    assert_eq!(exempt, 0, "{exempt} of 1000 low launches exempt");
}

/// Two launches that once landed behind the cannon after a negative time (the contact's Newton
/// step left its bracket): now where the analytic model lands them.
#[test]
fn launches_that_once_landed_at_a_negative_time() {
    for (name, seed, elevation_rad, azimuth_rad, speed_mps, x_m, t_secs) in [
        ("random", 3, 0.023463, 2.765519, 3.503515, -0.4005, 0.1231),
        ("fixed-hills", 1, 0.5, 0.0, 0.1, 0.0088, 0.0873),
    ] {
        let w = world(name, seed);
        let l = Launch {
            elevation_rad,
            azimuth_rad,
            speed_mps,
        };
        for physics in [Physics::Rapier, Physics::Analytic] {
            let f = physics
                .backend(&w)
                .impact(&l)
                .unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(f.outcome, Outcome::Landed);
            assert!(
                (f.impact_in_world[0] - x_m).abs() < 1e-3,
                "{physics:?} {f:?}"
            );
            assert!((f.flight_secs - t_secs).abs() < 1e-3, "{physics:?} {f:?}");
            check_invariants(&w, &l, &f, name);
        }
    }
}

#[test]
fn flat_world_agrees() {
    check_world("flat", 1);
}

#[test]
fn fixed_hills_agree() {
    check_world("fixed-hills", 1);
}

#[test]
fn five_random_worlds_agree() {
    for seed in 1..=5 {
        check_world("random", seed);
    }
}

#[test]
fn flat_world_matches_the_textbook() {
    let w = world("flat", 1);
    let g = w.gravity_mps2;
    let rapier = Physics::Rapier.backend(&w);
    let analytic = Physics::Analytic.backend(&w);
    let mut checked = 0;
    for l in random_launches(&w.launch, LAUNCHES, 99) {
        let range = l.speed_mps.powi(2) * (2.0 * l.elevation_rad).sin() / g;
        let flight = 2.0 * l.speed_mps * l.elevation_rad.sin() / g;
        if range > w.terrain.half_extent_m() - 0.1 {
            continue; // leaves the terrain: checked in `backends`
        }
        let expected = [range * l.azimuth_rad.cos(), range * l.azimuth_rad.sin()];
        for (backend, tol_m, tol_s) in [(&rapier, 5e-4, 5e-5), (&analytic, 1e-6, 1e-9)] {
            let f = match backend.impact(&l) {
                Ok(f) => f,
                Err(e) => panic!("{e}"),
            };
            assert_eq!(f.outcome, Outcome::Landed, "{l:?}");
            let [x, y] = f.impact_xy();
            let gap = (x - expected[0]).hypot(y - expected[1]);
            assert!(gap <= tol_m, "{l:?}: gap {gap} m");
            assert!(
                (f.flight_secs - flight).abs() <= tol_s,
                "{l:?}: {} vs {flight}",
                f.flight_secs
            );
            assert!(f.impact_in_world[2].abs() < 1e-6);
        }
        checked += 1;
    }
    assert!(
        checked > LAUNCHES / 2,
        "only {checked} launches stayed on the terrain"
    );
}

/// Where the contract cannot hold, the user is told first: a hill far narrower than a cell (a
/// 50 m spike of spread 0.001 m², about 3 cm wide, against 5 cm cells: `fcps parity` measured
/// landings 32 m apart) is named on stderr by every command that loads the world, with the bound
/// that says why; no paper world (seeds 1–50) and no shipped world comes near it.
#[test]
fn a_hill_too_narrow_for_the_cells_is_named() {
    let base = include_str!("../worlds/fixed-hills.toml");
    let at = base
        .find("hill = [")
        .unwrap_or_else(|| panic!("the fixture lists hills"));
    let spiky = format!(
        "{}hill = [\n  {{ x_m = 3.0, y_m = 0.5, height_m = 0.3, spread_m2 = 4.0 }},\n  {{ x_m = 6.0, y_m = 0.0, height_m = 50.0, spread_m2 = 0.001 }},\n]\n",
        &base[..at]
    );
    let path = crate::common::scratch_file("spike.toml", &spiky);
    let path = path.to_string_lossy();
    for args in [
        vec!["world", "--world", &path],
        vec![
            "shoot",
            "--world",
            &path,
            "--elevation-rad",
            "0.5",
            "--azimuth-rad",
            "0",
            "--speed-mps",
            "3",
        ],
        vec!["parity", "--world", &path, "--launches", "10"],
    ] {
        let out = crate::common::fcps(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{args:?}: {err}");
        assert!(
            err.contains("note: hill 1 (height 50 m, spread 0.001 m²) is too narrow")
                && err.contains("up to 50.000 m off it"),
            "{args:?}: {err}"
        );
    }
    // `fcps parity --cell-m` notes what the world it flies has: the 0.3 m hill alone, followed
    // within 9 mm by 5 cm cells (0.3·0.05²/8), is off by 38 mm under 1 m cells.
    let gentle = format!(
        "{}hill = [\n  {{ x_m = 3.0, y_m = 0.5, height_m = 0.3, spread_m2 = 4.0 }},\n]\n",
        &base[..at]
    );
    let gentle = crate::common::scratch_file("gentle.toml", &gentle);
    let gentle = gentle.to_string_lossy();
    for (cell, noted) in [("0.05", false), ("1.0", true)] {
        let args = [
            "parity",
            "--world",
            &gentle,
            "--launches",
            "1",
            "--cell-m",
            cell,
        ];
        let out = crate::common::fcps(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{err}");
        assert_eq!(
            err.contains("note: hill 0 (height 0.3 m, spread 4 m²)"),
            noted,
            "{cell}: {err}"
        );
    }
    // An experiment says it once, for all its worlds (here a generator of spikes only), before
    // any run (this one is then refused for its shard).
    let generator = include_str!("../worlds/paper.toml")
        .replacen("spread_m2 = [0.5, 8.0]", "spread_m2 = [0.001, 0.002]", 1)
        .replacen("height_m = [0.1, 0.5]", "height_m = [10.0, 20.0]", 1);
    let g = crate::common::scratch_file("spiky-generator.toml", &generator);
    let file = crate::common::scratch_file(
        "spiky-experiment.toml",
        &format!("world = {:?}\nworlds = 2\n", g.to_string_lossy()),
    );
    let out = crate::common::fcps(&[
        "experiment",
        "--file",
        &file.to_string_lossy(),
        "--shard",
        "3/4",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("worlds with a hill the heightfield cannot follow: 2 of 2 checked (the experiment has 2)")
            && err.contains("selects no world"),
        "{err}"
    );
    let worst = |w: &World| w.terrain.worst_resolved_hill().map_or(0.0, |(_, e)| e);
    for seed in 1..=50 {
        let w = world("random", seed);
        assert!(worst(&w) < 0.1 * w.ball_radius_m, "paper seed {seed}");
    }
    for name in ["paper", "flat", "fixed-hills", "powder"] {
        let w = world(name, 1);
        assert!(worst(&w) < 0.1 * w.ball_radius_m, "{name}");
    }
}
