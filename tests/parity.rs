//! Contract: over 200 random launches from the paper's launch box on `flat`, `fixed-hills` and five
//! random paper worlds, rapier (heightfield collider, rigid body, default 1/60 s step, 0.05 m cells)
//! and the analytic model (smooth surface, exact to 1e-9 m) agree:
//! - every launch has the same outcome in both (measured: 0 mismatches in 2,000);
//! - over landings both make at an incidence ≥ 0.1 rad, the impact points are within 1 mm (measured
//!   max 0.68 mm, p95 ≤ 0.15 mm, median 0.03 mm: f32 round-off plus the heightfield's sag);
//! - the median over all landings is within 0.1 mm;
//! - at most 15 % of the landings are grazing (< 0.1 rad; measured 7–8 %). There a surface
//!   difference δz moves the impact by δz / tan(incidence), and a graze one surface touches and the
//!   other clears by microns sends the ball on: no tolerance is claimed there.
//!
//! On `flat`, both match the textbook range v² sin 2θ / g and flight time 2 v sin θ / g: analytic to
//! 1e-6 m and 1e-9 s, rapier to 0.5 mm and 5e-5 s (measured 0.12 mm and 1.4e-5 s).

use fcps::sim::parity::{compare, random_launches, summarise};
use fcps::sim::{Outcome, Physics};

use crate::common::world;

const LAUNCHES: usize = 200;
const STEEP_RAD: f64 = 0.1;

fn check_world(name: &str, seed: u64) {
    let w = world(name, seed);
    let launches = random_launches(&w.launch, LAUNCHES, 1000 + seed);
    let rapier = Physics::Rapier.backend(&w);
    let analytic = Physics::Analytic.backend(&w);
    let cases = match compare(rapier.as_ref(), analytic.as_ref(), &launches) {
        Ok(c) => c,
        Err(e) => panic!("{name}: {e}"),
    };
    let stats = summarise(&cases, STEEP_RAD);
    let label = format!("{name} seed {seed}: {stats:?}");
    assert_eq!(stats.outcome_mismatches, 0, "{label}");
    assert!(stats.steep.max_m <= 1e-3, "{label}");
    assert!(stats.landed.median_m <= 1e-4, "{label}");
    let grazing = stats.landed.count - stats.steep.count;
    assert!(
        grazing as f64 <= 0.15 * stats.landed.count as f64,
        "{label}"
    );
    assert!(stats.steep.count >= LAUNCHES / 2, "{label}");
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
