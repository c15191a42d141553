//! The landing search's exact distances: the ball–heightfield gap along a step's arc, the touch
//! confirmed after a shape cast, the contact solved on a bracket, and the landing's invariants.

use rapier3d::prelude::{PhysicsWorld, QueryFilter, Vector};

use crate::sim::{SimError, along_flight_m};
use crate::task::Launch;

/// Distance from a point to the heightfield, metres (negative below it).
pub(super) fn signed_distance(
    pw: &PhysicsWorld,
    p: Vector,
    filter: QueryFilter<'_>,
) -> Option<(f64, Vector)> {
    pw.project_point(p, f32::MAX, true, filter)
        .map(|(_, proj)| {
            let d = f64::from((p - proj.point).length());
            (if proj.is_inside { -d } else { d }, proj.point)
        })
}

/// The gap F(u) = dist(arc(u), heightfield) − r at step fraction `u`, and the foot point.
pub(super) fn gap(
    pw: &PhysicsWorld,
    filter: QueryFilter<'_>,
    arc: &dyn Fn(f32) -> Vector,
    u: f32,
    r: f64,
) -> Option<(f64, Vector)> {
    signed_distance(pw, arc(u), filter).map(|(d, foot)| (d - r, foot))
}

/// Path length between two samples of the scan that looks for the touch after a shape cast's
/// hit, metres (well under the cast's ~0.4 mm tolerance).
const SCAN_M: f64 = 2e-4;

/// The first step fraction in `[u0, hi]` where the ball touches (F ≤ 0), scanned every
/// [`SCAN_M`] of path: a shape cast's hit at `u0` may be a near miss within its tolerance, so the
/// touch is confirmed on the exact distance.
pub(super) fn touching_after(
    pw: &PhysicsWorld,
    filter: QueryFilter<'_>,
    arc: &dyn Fn(f32) -> Vector,
    u0: f32,
    hi: f32,
    r: f64,
) -> Option<f32> {
    let len_per_u = f64::from((arc(hi) - arc(u0)).length()) / f64::from(hi - u0).max(1e-9);
    let du = ((SCAN_M / len_per_u.max(1e-9)) as f32).max(1e-6);
    let mut u = u0;
    loop {
        if gap(pw, filter, arc, u, r)?.0 <= 0.0 {
            return Some(u);
        }
        if u >= hi {
            return None;
        }
        u = (u + du).min(hi);
    }
}

/// Solves the contact F(u) = 0 on a bracket `[lo, hi]` of step fractions with F(lo) > 0 ≥ F(hi)
/// (see [`gap`]): parry's cast stops within its own tolerance of the touch (measured: up to
/// ~0.4 mm early, the witness up to ~1.5 mm off along the path), so the contact is solved again
/// on the exact ball–heightfield distance. Safeguarded Newton (F'(u) = n·arc'(u)): a Newton step
/// that would leave the bracket bisects instead, and every evaluation shrinks the bracket by its
/// sign, so the contact cannot leave the chord that holds it — an unguarded Newton step from a
/// grazing start can run to a root of the step's parabola extended back before the launch.
/// Returns (u, centre, foot) of the touching end, within 1e-7 m or 1e-7 of a step of the touch.
pub(super) fn refine_contact(
    pw: &PhysicsWorld,
    filter: QueryFilter<'_>,
    arc: &dyn Fn(f32) -> Vector,
    lo: f32,
    hi: f32,
    r: f64,
) -> Option<(f32, Vector, Vector)> {
    let (mut lo, mut hi) = (lo, hi);
    let (f_hi, foot_hi) = gap(pw, filter, arc, hi, r)?;
    let mut best = (hi, arc(hi), foot_hi);
    let (mut u, mut fu, mut foot) = (hi, f_hi, foot_hi);
    for _ in 0..80 {
        if fu.abs() < 1e-7 || hi - lo < 1e-7 {
            break;
        }
        let c = arc(u);
        let n = (c - foot).normalize_or_zero();
        let du = 1e-4_f32.min(0.25 * (hi - lo));
        let slope = f64::from(n.dot(arc(u + du) - arc(u - du)) / (2.0 * du));
        let newton = (f64::from(u) - fu / slope) as f32;
        u = if slope.is_finite() && slope.abs() > 1e-12 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        (fu, foot) = gap(pw, filter, arc, u, r)?;
        if fu > 0.0 {
            lo = u;
            if fu < 1e-7 {
                best = (u, arc(u), foot);
            }
        } else {
            hi = u;
            best = (u, arc(u), foot);
        }
    }
    Some(best)
}

/// Checks what every landing must satisfy: inside the step that found it, at a positive time,
/// and ahead of the muzzle along the launch's horizontal direction (for a launch that has one).
pub(super) fn check_landing(
    u: f32,
    t_secs: f64,
    start: [f64; 3],
    centre: [f64; 3],
    launch: &Launch,
) -> Result<(), SimError> {
    let horizontal = launch.speed_mps * launch.elevation_rad.cos();
    let along_m = along_flight_m(start, centre, launch);
    let ahead = horizontal.abs() < 1e-9 || along_m * horizontal.signum() > -1e-6;
    let ok = (0.0..=1.0).contains(&u) && t_secs > 0.0 && ahead;
    debug_assert!(
        ok,
        "impossible landing: step fraction {u}, t {t_secs} s, {along_m} m along the flight"
    );
    if ok {
        Ok(())
    } else {
        Err(SimError::ImpossibleLanding {
            t_secs,
            along_m,
            launch: *launch,
        })
    }
}
