//! Notes on worlds whose hills rapier's heightfield cannot follow within the ball's radius
//! ([`crate::world::Terrain::worst_resolved_hill`]): for one world, and once for an experiment's.

use crate::world::World;

/// [`under_resolved`] for an experiment's worlds (every seed and sweep point): one note, for the
/// first such world, with how many there are. A world that fails its check is left to the run,
/// which names the problem.
pub(super) fn note_under_resolved(spec: &crate::experiment::runner::ExperimentSpec) {
    let empty = std::collections::BTreeMap::new();
    let points = if spec.points.is_empty() {
        std::slice::from_ref(&empty)
    } else {
        &spec.points[..]
    };
    let mut found = Vec::new();
    let mut checked = 0;
    for p in points {
        let overrides = crate::experiment::episode::world_overrides(p);
        let Ok((world_spec, name)) = World::spec_with(&spec.world, &overrides) else {
            continue;
        };
        // About 0.4 ms a world: the first NOTE_CHECKS say enough.
        for &seed in spec.seeds.iter().take(NOTE_CHECKS.saturating_sub(checked)) {
            checked += 1;
            if let Some(note) = world_spec
                .check(&name, seed)
                .ok()
                .as_ref()
                .and_then(under_resolved)
            {
                found.push((seed, note));
            }
        }
    }
    if let Some((seed, note)) = found.first() {
        say!(
            "note: worlds with a hill the heightfield cannot follow: {} of {checked} checked (the experiment has {}); world seed {seed}: {note}",
            found.len(),
            spec.seeds.len() * points.len()
        );
    }
}

/// Worlds of an experiment checked for hills the heightfield cannot follow.
const NOTE_CHECKS: usize = 1000;

/// What to tell a user whose world has a hill the heightfield cannot follow within the ball's
/// radius ([`crate::world::Terrain::worst_resolved_hill`]): rapier and the analytic model will
/// disagree near it.
pub(super) fn under_resolved(world: &World) -> Option<String> {
    let t = &world.terrain;
    let (k, err) = t.worst_resolved_hill()?;
    (err > world.ball_radius_m).then(|| {
        let h = &t.hills()[k];
        // Four decimals, trailing zeros dropped: 50, 0.001, 0.166.
        let short = |x: f64| {
            let s = format!("{x:.4}");
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        };
        format!(
            "hill {k} (height {} m, spread {} m²) is too narrow for the heightfield's {} m cells: rapier's ground can be up to {:.3} m off it (the smaller of |height| and |height|·cell²/(2·spread); more than the ball's radius {} m), so rapier and the analytic model disagree near it; a smaller terrain.cell_m or a wider hill resolves it",
            short(h.height_m),
            short(h.spread_m2),
            crate::task::compact(t.cell_m()),
            err,
            crate::task::compact(world.ball_radius_m),
        )
    })
}
