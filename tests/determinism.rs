//! Contract: the same world, launch and noise seed give bit-identical impact points — across
//! repeated calls, across separately built backends and across threads; a generator world drawn
//! twice with one seed is identical; `fcps world` prints a concrete world that loads back to the
//! identical terrain and the identical shots.

use fcps::sim::{Ballistics, Physics, Record, Shot};
use fcps::task::Launch;
use fcps::world::{World, WorldSpec};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::common::{fcps, scratch_file, world};

const LAUNCH: Launch = Launch {
    elevation_rad: 0.6,
    azimuth_rad: 2.2,
    speed_mps: 3.7,
};

fn bits(shot: &Shot) -> Vec<u64> {
    let f = &shot.flight;
    let mut v: Vec<u64> = f.impact_in_world.iter().map(|x| x.to_bits()).collect();
    v.push(f.flight_secs.to_bits());
    v.push(shot.realised.elevation_rad.to_bits());
    v
}

fn noisy_shot(backend: &dyn Ballistics, w: &World, noise_seed: u64) -> Shot {
    let mut rng = ChaCha8Rng::seed_from_u64(noise_seed);
    match backend.shoot(&LAUNCH, &w.noise, &mut rng, Record::ImpactOnly) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn same_seed_same_bits_for_every_backend() {
    let w = world("random", 4);
    for physics in [Physics::Rapier, Physics::Analytic, Physics::Authors] {
        let a = physics.backend(&w);
        let b = physics.backend(&world("random", 4));
        let first = bits(&noisy_shot(a.as_ref(), &w, 11));
        assert_eq!(
            first,
            bits(&noisy_shot(a.as_ref(), &w, 11)),
            "{physics:?} repeat"
        );
        assert_eq!(
            first,
            bits(&noisy_shot(b.as_ref(), &w, 11)),
            "{physics:?} rebuilt"
        );
        let other = bits(&noisy_shot(a.as_ref(), &w, 12));
        assert_ne!(
            first, other,
            "{physics:?}: a different noise seed must change the shot"
        );
        let shared: &dyn Ballistics = a.as_ref();
        let from_thread =
            std::thread::scope(|s| s.spawn(|| bits(&noisy_shot(shared, &w, 11))).join());
        assert_eq!(Ok(first), from_thread.map_err(|_| ()), "{physics:?} thread");
    }
}

#[test]
fn noise_is_realised_once_and_recorded() {
    let w = world("random", 2);
    let backend = Physics::Analytic.backend(&w);
    let shot = noisy_shot(backend.as_ref(), &w, 5);
    assert_eq!(shot.commanded, LAUNCH);
    assert_ne!(shot.realised.elevation_rad, LAUNCH.elevation_rad);
    assert_eq!(
        shot.realised.azimuth_rad, LAUNCH.azimuth_rad,
        "paper: no azimuth noise"
    );
    let flown = match backend.impact(&shot.realised) {
        Ok(f) => f,
        Err(e) => panic!("{e}"),
    };
    assert_eq!(
        flown.impact_in_world, shot.flight.impact_in_world,
        "the realised launch is what flies"
    );
}

#[test]
fn generator_is_deterministic_and_seeds_differ() {
    let a = world("random", 3);
    let b = world("random", 3);
    let c = world("random", 4);
    assert_eq!(a.terrain.hills(), b.terrain.hills());
    assert_ne!(a.terrain.hills(), c.terrain.hills());
    assert_eq!(a.terrain.hills().len(), 10);
    for (k, h) in a.terrain.hills().iter().enumerate() {
        let dist = h.x_m.hypot(h.y_m);
        assert!((2.0..=10.0).contains(&dist), "hill {k} at {dist} m");
        assert!((0.1..=0.5).contains(&h.height_m) && (0.5..=8.0).contains(&h.spread_m2));
        let az = h
            .y_m
            .atan2(h.x_m)
            .rem_euclid(std::f64::consts::TAU)
            .to_degrees();
        let expected = (k as f64 * 36.0) % 360.0;
        let diff = (az - expected).abs();
        assert!(
            diff < 1e-9 || (360.0 - diff) < 1e-9,
            "hill {k} at {az} degrees"
        );
    }
}

#[test]
fn printed_world_loads_back_identical() {
    let out = fcps(&["world", "--world", "random", "--seed", "3"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let path = scratch_file("world-seed-3.toml", &text);
    let loaded = match World::from_file(&path, 999) {
        Ok(w) => w,
        Err(e) => panic!("{e}\n{text}"),
    };
    let original = world("random", 3);
    assert_eq!(
        loaded.terrain.hills(),
        original.terrain.hills(),
        "hills bit-identical"
    );
    assert_eq!(loaded, original, "every field identical");
    let spec = match WorldSpec::from_toml(&text, "printed") {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    assert!(!spec.is_generator(), "the printed world is concrete");
    for physics in [Physics::Rapier, Physics::Analytic] {
        let a = physics
            .backend(&loaded)
            .impact(&LAUNCH)
            .map(|f| f.impact_in_world);
        let b = physics
            .backend(&original)
            .impact(&LAUNCH)
            .map(|f| f.impact_in_world);
        assert_eq!(a, b, "{physics:?}");
    }
}
