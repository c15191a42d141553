//! The commands on one world's physics: `fcps shoot` (one shot), `fcps world` (the world as
//! concrete TOML) and `fcps parity` (two backends on the same random launches).

use std::io::Write;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::args::{ParityArgs, ShootArgs, WorldArgs};
use super::load;
use crate::experiment::limits;
use crate::sim::parity::{compare, random_launches, summarise};
use crate::sim::{Flight, Physics, Record};
use crate::task::{Launch, LaunchNoise, TargetContext};
use crate::world::{World, WorldSpec};

/// What `fcps shoot --json` prints.
#[derive(Serialize)]
struct ShootReport<'a> {
    world: &'a str,
    seed: Option<u64>,
    physics: Physics,
    commanded: Launch,
    realised: Launch,
    flight: Flight,
    target: Option<TargetContext>,
    reward: Option<f64>,
}

pub(super) fn shoot(a: &ShootArgs) -> Result<ExitCode> {
    let world = load(&a.world)?;
    let commanded = Launch {
        elevation_rad: a.elevation_rad,
        azimuth_rad: a.azimuth_rad,
        speed_mps: a.speed_mps,
    };
    world
        .launch
        .check(&commanded)
        .map_err(|e| anyhow::anyhow!("--{}: {e}", e.field.name().replace('_', "-")))?;
    let backend = a.physics.backend(&world);
    let realised = match a.noise_seed {
        Some(seed) => world
            .noise
            .realise(&commanded, &mut ChaCha8Rng::seed_from_u64(seed)),
        None => LaunchNoise::NONE.realise(&commanded, &mut ChaCha8Rng::seed_from_u64(0)),
    };
    let record = if a.trajectory {
        Record::Trajectory
    } else {
        Record::ImpactOnly
    };
    let flight = backend.fly(&realised, record)?;
    let target = a.target.map(|[x_m, y_m]| TargetContext { x_m, y_m });
    let reward = target.map(|t| world.reward.reward(&t, flight.impact_xy(), &commanded));
    let report = ShootReport {
        world: &world.name,
        seed: world.drawn_from.as_ref().map(|d| d.seed),
        physics: a.physics,
        commanded,
        realised,
        flight,
        target,
        reward,
    };
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer_pretty(&mut out, &report)?;
        writeln!(out)?;
    } else {
        let f = &report.flight;
        let seed = report
            .seed
            .map(|s| format!(" (seed {s})"))
            .unwrap_or_default();
        writeln!(
            out,
            "world {}{seed}, physics {}",
            report.world,
            a.physics.name()
        )?;
        writeln!(
            out,
            "commanded: elevation {:.6} rad, azimuth {:.6} rad, speed {:.6} m/s",
            commanded.elevation_rad, commanded.azimuth_rad, commanded.speed_mps
        )?;
        if realised != commanded {
            writeln!(
                out,
                "realised:  elevation {:.6} rad, azimuth {:.6} rad, speed {:.6} m/s",
                realised.elevation_rad, realised.azimuth_rad, realised.speed_mps
            )?;
        }
        let [x, y, z] = f.impact_in_world;
        writeln!(
            out,
            "{:?}: x = {x:.4} m, y = {y:.4} m, z = {z:.4} m after {:.4} s",
            f.outcome, f.flight_secs
        )?;
        if let (Some(t), Some(r)) = (target, reward) {
            writeln!(out, "reward for target ({}, {}): {r:.6}", t.x_m, t.y_m)?;
        }
    }
    Ok(ExitCode::SUCCESS)
}

pub(super) fn print_world(a: &WorldArgs) -> Result<ExitCode> {
    let world = load(a)?;
    let spec: WorldSpec = world.to_spec();
    let text = spec.to_toml();
    let mut out = std::io::stdout().lock();
    write!(out, "{text}")?;
    if !text.ends_with('\n') {
        writeln!(out)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// One parity case as a line: the gap, the launch, both outcomes.
fn describe(c: &crate::sim::parity::ParityCase) -> String {
    format!(
        "gap {:.3} mm: elevation {} rad, azimuth {} rad, speed {} m/s ({:?} / {:?}, flight gap {:.2e} s, incidence {:?} rad)",
        c.impact_gap_m * 1e3,
        c.launch.elevation_rad,
        c.launch.azimuth_rad,
        c.launch.speed_mps,
        c.outcome_a,
        c.outcome_b,
        c.flight_gap_secs,
        c.incidence_rad
    )
}

pub(super) fn parity(a: &ParityArgs) -> Result<ExitCode> {
    // The note on hills the cells cannot follow is for the world flown, after --cell-m.
    let loaded = World::load(&a.world.world, a.world.seed)
        .with_context(|| format!("loading world `{}`", a.world.world))?;
    let mut spec = WorldSpec::from_toml(&loaded.to_spec().to_toml(), &a.world.world)?;
    if let Some(dt) = a.dt_secs {
        spec.rapier.dt_secs = dt;
    }
    if let Some(cell) = a.cell_m {
        spec.terrain.cell_m = cell;
    }
    let world = spec
        .check(&a.world.world, a.world.seed)
        .context("applying --dt-secs / --cell-m")?;
    if let Some(note) = super::notes::under_resolved(&world) {
        say!("note: {note}");
    }
    limits::PARITY_LAUNCHES.check("--launches", a.launches)?;
    let launches = random_launches(&world.launch, a.launches, a.launch_seed);
    let built = Instant::now();
    let rapier = Physics::Rapier.backend(&world);
    let build_secs = built.elapsed().as_secs_f64();
    let other = a.against.backend(&world);
    let started = Instant::now();
    let cases = compare(rapier.as_ref(), other.as_ref(), &launches)?;
    let secs = started.elapsed().as_secs_f64();
    let stats = summarise(&cases, a.steep_incidence_rad);
    let mut out = std::io::stdout().lock();
    if a.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&stats)?)?;
    } else {
        writeln!(
            out,
            "world {} (seed {}), rapier dt {:.6} s, cell {} m, vs {}: {} launches, {} outcome mismatches",
            world.name,
            a.world.seed,
            world.rapier.dt_secs,
            world.terrain.cell_m(),
            a.against.name(),
            stats.launches,
            stats.outcome_mismatches
        )?;
        for (label, g) in [
            ("landed by both".to_string(), &stats.landed),
            (
                format!("incidence >= {} rad", stats.steep_incidence_rad),
                &stats.steep,
            ),
        ] {
            writeln!(
                out,
                "  {label} ({}): impact gap median {:.4} mm, p95 {:.4} mm, max {:.4} mm; max flight-time gap {:.2e} s",
                g.count,
                g.median_m * 1e3,
                g.p95_m * 1e3,
                g.max_m * 1e3,
                g.max_flight_gap_secs
            )?;
        }
        // Every mismatch is a case the backends disagree on: listed (the first ten), whatever
        // its gap.
        let listed = 10;
        for c in stats.mismatched.iter().take(listed) {
            writeln!(out, "  mismatch: {}", describe(c))?;
        }
        if stats.outcome_mismatches > listed {
            writeln!(
                out,
                "  … and {} more mismatches (--json lists up to {})",
                stats.outcome_mismatches - listed,
                crate::sim::parity::LISTED_MISMATCHES
            )?;
        }
        let mut worst: Vec<_> = cases.iter().collect();
        worst.sort_by(|x, y| y.impact_gap_m.total_cmp(&x.impact_gap_m));
        for c in worst.iter().take(a.worst) {
            writeln!(out, "  {}", describe(c))?;
        }
        writeln!(
            out,
            "heightfield build {:.1} ms; {:.1} µs per launch pair",
            build_secs * 1e3,
            secs * 1e6 / stats.launches as f64
        )?;
    }
    Ok(ExitCode::SUCCESS)
}
