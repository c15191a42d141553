//! The rapier3d backend: the terrain is a rapier heightfield collider, the projectile a rapier
//! dynamic rigid body integrated by rapier's pipeline; the impact comes from rapier's scene queries.
//!
//! Frames: the world is Z-up with (x, y) on the ground; rapier is Y-up. The one conversion is here:
//! world (x, y, z) ↔ rapier (x, z, −y), a proper rotation.
//!
//! How the three known traits of rapier 0.36 are handled:
//! - **Integrator bias.** rapier's symplectic Euler (velocity first, then position, per substep h)
//!   puts a body under constant gravity ½·g·h·t below the true parabola, so shots land short. We
//!   launch with the velocity offset by +½·g·h upward (a half-step stagger: the stored velocity is
//!   then the mid-substep velocity), which makes the integrated positions lie *on* the parabola at
//!   every step, up to f32 round-off (measured: 3e-5 m after 6 s). Substeps default to 1: the ball
//!   has no constraints to solve, and each extra substep only adds round-off.
//! - **Speculative contacts.** `CollisionEvent::Started` fires when a contact is *predicted*, up to a
//!   few cm before the touch, and the solver would then bend the path. The ball's rigid body
//!   therefore has no collider (it carries the ball collider's mass properties instead, so gravity
//!   integrates alike): no contact response, which the shot, ending at first contact, would never
//!   use, and neither events nor manifolds decide the impact. Bodies without colliders cannot
//!   meet, so many flights share one physics world ([`RapierBallistics::flights`]), each the same
//!   bit for bit as alone, and rapier's fixed cost of a step is paid once for all of them.
//! - **Tunnelling.** The impact is found by sweeping the ball along each step's path with the query
//!   pipeline's shape cast against the heightfield collider — continuous, so no step can pass
//!   through a slope. The path between two steps is the parabola through both positions (gravity is
//!   known); it is swept as chords, enough of them that a chord strays < 10 µm from the arc.
//!
//! The cast brackets the touch; the contact is then solved on the exact ball–heightfield distance
//! ([`refine_contact`]) and the impact point is the heightfield point closest to the ball centre then:
//! exact for the heightfield, whose piecewise-linear surface differs from the smooth terrain by
//! ≤ cell²·curvature/8 in height.

use rapier3d::parry::query::ShapeCastOptions;
use rapier3d::parry::shape::Ball;
use rapier3d::prelude::{
    Array2, ColliderBuilder, PhysicsWorld, Pose, QueryFilter, RigidBodyBuilder, RigidBodyHandle,
    SharedShape, Vector,
};

mod blocks;
mod contact;
#[cfg(test)]
mod tests;

use self::blocks::HeightBlocks;
use self::contact::{check_landing, gap, refine_contact, signed_distance, touching_after};
use super::{
    Ballistics, Flight, Outcome, Record, SimError, TrajectorySample, check_flyable, incidence,
};
use crate::task::Launch;
use crate::world::{MAX_SPEED_MPS, RapierParams, Terrain, World};

/// Most a sweep chord may stray from the true arc, metres.
const CHORD_SAG_M: f64 = 1e-5;

/// World (Z up) → rapier (Y up).
pub fn to_rapier(p: [f64; 3]) -> Vector {
    Vector::new(p[0] as f32, p[2] as f32, -p[1] as f32)
}

/// rapier (Y up) → world (Z up).
pub fn from_rapier(v: Vector) -> [f64; 3] {
    [f64::from(v.x), -f64::from(v.z), f64::from(v.y)]
}

/// The rapier heightfield of `terrain` (its exact heights at every grid node, spanning the square),
/// its highest vertex, metres, and its [`HeightBlocks`] for a ball of radius `radius_m`.
fn heightfield_and_blocks(terrain: &Terrain, radius_m: f64) -> (SharedShape, f64, HeightBlocks) {
    let grid = terrain.grid();
    let n = grid.nx;
    let heights: Vec<f32> = grid.heights_m.iter().map(|&h| h as f32).collect();
    // rapier's heightfield: rows along its Z (= −y), columns along X, column-major; row i is at
    // Z = −E + i·cell, i.e. world y = E − i·cell, grid row n − 1 − i.
    let mut data = vec![0.0_f32; n * n];
    for j in 0..n {
        for i in 0..n {
            data[i + j * n] = heights[(n - 1 - i) * n + j];
        }
    }
    // Piecewise linear: the highest point is the highest vertex.
    let top_m = data.iter().copied().fold(f32::MIN, f32::max);
    let half = terrain.half_extent_m();
    let side = (2.0 * half) as f32;
    let shape = SharedShape::heightfield(Array2::new(n, n, data), Vector::new(side, 1.0, side));
    let blocks = HeightBlocks::new(
        &heights,
        n,
        [grid.x_min_m, grid.y_min_m],
        grid.cell_m,
        radius_m,
    );
    (shape, f64::from(top_m), blocks)
}

/// The rapier-backed simulator of one world; cheap to share across threads (the heightfield and
/// its blocks are reference-counted, and each flight, or batch of flights, builds its own small
/// physics world).
#[derive(Clone)]
pub struct RapierBallistics {
    terrain: Terrain,
    shape: SharedShape,
    top_m: f64,
    gravity_mps2: f64,
    radius_m: f64,
    start: [f64; 3],
    max_secs: f64,
    params: RapierParams,
    /// √(1 + max slope²) of the smooth terrain.
    slope_factor: f64,
    /// Where the ball is surely above the heightfield.
    blocks: std::sync::Arc<HeightBlocks>,
}

impl std::fmt::Debug for RapierBallistics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RapierBallistics")
            .field("params", &self.params)
            .field("top_m", &self.top_m)
            .finish_non_exhaustive()
    }
}

impl RapierBallistics {
    /// Builds the heightfield collider of `world` (the costly part, once per world).
    pub fn new(world: &World) -> Self {
        let (shape, top_m, blocks) = heightfield_and_blocks(&world.terrain, world.ball_radius_m);
        Self {
            terrain: world.terrain.clone(),
            shape,
            top_m,
            gravity_mps2: world.gravity_mps2,
            radius_m: world.ball_radius_m,
            start: world.ball_start_in_world(),
            max_secs: world.flight_max_secs,
            params: world.rapier,
            slope_factor: (1.0 + world.terrain.max_slope().powi(2)).sqrt(),
            blocks: std::sync::Arc::new(blocks),
        }
    }

    /// The settings in use.
    pub fn params(&self) -> RapierParams {
        self.params
    }

    /// True when a ball centred at `c` is certainly clear of the heightfield, by the smooth
    /// terrain: its height above the surface, over √(1 + max slope²), bounds the distance below
    /// (1 mm of margin covers the heightfield's departure from the smooth surface). Spares the
    /// exact distance query far from the ground.
    fn surely_clear(&self, c: [f64; 3]) -> bool {
        (c[2] - self.terrain.height(c[0], c[1])) / self.slope_factor > self.radius_m + 1e-3
    }

    /// True when a ball moving along the straight chord from `a` to `b` (rapier frame) is above
    /// every heightfield block within its radius of the chord, by 1 mm (far more than the
    /// exact distance's f32 round-off): no shape cast along the chord, nor the exact distance at
    /// its end, can then find a touch, so neither is asked.
    fn chord_surely_clear(&self, a: Vector, b: Vector) -> bool {
        let (a, b) = (from_rapier(a), from_rapier(b));
        let r = self.radius_m;
        let top = self.blocks.top_over(
            a[0].min(b[0]) - r,
            a[0].max(b[0]) + r,
            a[1].min(b[1]) - r,
            a[1].max(b[1]) + r,
        );
        a[2].min(b[2]) - r > top + 1e-3
    }

    fn ground_below(&self, x: f64, y: f64) -> [f64; 3] {
        [x, y, self.terrain.height(x, y)]
    }
}

/// Most flights one physics world carries at once ([`RapierBallistics::flights`]): enough that
/// rapier's fixed cost of a step is shared thinly, few enough that a batch stays small.
pub const BATCH_FLIGHTS: usize = 128;

/// What every flight of one world shares: the step, the sweep and its chords.
struct Sweep {
    dt: f64,
    r: f64,
    g_vec: Vector,
    ball: Ball,
    cast_options: ShapeCastOptions,
    /// Chords per step so that each strays < CHORD_SAG_M from the arc (sag = g·(h/k)²/8).
    chords: usize,
}

/// One ball in flight: its body and what the landing search carries from step to step.
struct InFlight {
    /// Index of its launch in the physics world's share of the batch.
    index: usize,
    launch: Launch,
    body: RigidBodyHandle,
    record: Record,
    samples: Vec<TrajectorySample>,
    prev: Vector,
    cleared: bool,
    prev_distance: f64,
}

impl InFlight {
    fn push(&mut self, t_secs: f64, c: [f64; 3]) {
        if self.record == Record::Trajectory {
            self.samples.push(TrajectorySample {
                t_secs,
                centre_in_world: c,
            });
        }
    }

    fn finish(
        &mut self,
        outcome: Outcome,
        t: f64,
        point: [f64; 3],
        incidence_rad: Option<f64>,
    ) -> Flight {
        Flight {
            outcome,
            impact_in_world: point,
            flight_secs: t,
            incidence_rad,
            trajectory: (self.record == Record::Trajectory)
                .then(|| std::mem::take(&mut self.samples)),
        }
    }
}

impl RapierBallistics {
    /// Refuses what rapier cannot fly.
    fn check(realised: &Launch) -> Result<(), SimError> {
        check_flyable(realised)?;
        if realised.speed_mps > MAX_SPEED_MPS {
            // rapier 0.36 caps a body's linear speed (world::MAX_SPEED_MPS): refused, not mistimed.
            return Err(SimError::TooFast {
                speed_mps: realised.speed_mps,
                max_mps: MAX_SPEED_MPS,
                backend: "rapier",
            });
        }
        Ok(())
    }

    /// Flies the launches of `batch` together, up to [`BATCH_FLIGHTS`] in one physics world, each
    /// ball its own rapier rigid body, and returns their flights in order. The bodies carry the ball's mass properties but no
    /// collider (the landing is found by sweeping the ball's shape against the heightfield, and
    /// the shot ends at first contact, so a collider would only be broad-phase work): they cannot
    /// meet each other, and each integrates exactly as it would alone — a flight is the same bit
    /// for bit in any batch (`tests/backends.rs` holds it), and the step's fixed cost is paid once
    /// for them all.
    pub fn flights(&self, batch: &[(Launch, Record)]) -> Vec<Result<Flight, SimError>> {
        let mut out: Vec<Option<Result<Flight, SimError>>> = vec![None; batch.len()];
        for (chunk, out) in batch
            .chunks(BATCH_FLIGHTS)
            .zip(out.chunks_mut(BATCH_FLIGHTS))
        {
            self.fly_chunk(chunk, out);
        }
        out.into_iter()
            .map(|f| f.expect("every launch of the batch ends"))
            .collect()
    }

    fn fly_chunk(&self, batch: &[(Launch, Record)], out: &mut [Option<Result<Flight, SimError>>]) {
        let dt = self.params.dt_secs;
        let h_sub = dt / self.params.substeps as f64;
        let g = self.gravity_mps2;
        let r = self.radius_m;
        let sweep = Sweep {
            dt,
            r,
            g_vec: Vector::new(0.0, -(g as f32), 0.0),
            ball: Ball::new(r as f32),
            cast_options: ShapeCastOptions {
                max_time_of_impact: 1.0,
                target_distance: 0.0,
                stop_at_penetration: true,
                compute_impact_geometry_on_penetration: true,
            },
            chords: ((g * dt * dt / 8.0 / CHORD_SAG_M).sqrt().ceil() as usize).max(1),
        };

        let mut pw = PhysicsWorld::new();
        pw.gravity = Vector::new(0.0, -(g as f32), 0.0);
        pw.integration_parameters.dt = dt as f32;
        pw.integration_parameters.num_solver_iterations = self.params.substeps;
        pw.insert_collider(ColliderBuilder::new(self.shape.clone()), None);
        // The ball's own mass properties (rapier's, for its ball collider's shape and density),
        // so that gravity integrates as it would with the collider attached.
        let mass = ColliderBuilder::ball(r as f32).build().mass_properties();
        let mut flying = Vec::with_capacity(batch.len());
        for (i, (realised, record)) in batch.iter().enumerate() {
            if let Err(e) = Self::check(realised) {
                out[i] = Some(Err(e));
                continue;
            }
            let v = realised.velocity_in_world();
            // Half-substep stagger against the symplectic bias (module doc).
            let v_launch = [v[0], v[1], v[2] + 0.5 * g * h_sub];
            let body = pw.insert_body(
                RigidBodyBuilder::dynamic()
                    .translation(to_rapier(self.start))
                    .linvel(to_rapier(v_launch))
                    .additional_mass_properties(mass)
                    .can_sleep(false),
            );
            let mut ball = InFlight {
                index: i,
                launch: *realised,
                body,
                record: *record,
                samples: Vec::new(),
                prev: to_rapier(self.start),
                cleared: false,
                prev_distance: f64::INFINITY,
            };
            ball.push(0.0, self.start);
            flying.push(ball);
        }

        let max_steps = (self.max_secs / dt).ceil() as u64 + 1;
        for k in 1..=max_steps {
            if flying.is_empty() {
                return;
            }
            pw.step();
            let mut landed = Vec::new();
            flying.retain_mut(|ball| match self.after_step(&pw, &sweep, ball, k) {
                Some(flight) => {
                    out[ball.index] = Some(flight);
                    landed.push(ball.body);
                    false
                }
                None => true,
            });
            for body in landed {
                pw.remove_body(body);
            }
        }
        // Unreachable in practice: the time limit ends every flight above.
        for mut ball in flying {
            let c = from_rapier(ball.prev);
            let f = ball.finish(
                Outcome::TimedOut,
                self.max_secs,
                self.ground_below(c[0], c[1]),
                None,
            );
            out[ball.index] = Some(Ok(f));
        }
    }

    /// Looks for the end of `ball`'s flight in step `k` (just taken): the landing, leaving the
    /// terrain or the time limit; `None` while it flies on.
    fn after_step(
        &self,
        pw: &PhysicsWorld,
        sw: &Sweep,
        ball: &mut InFlight,
        k: u64,
    ) -> Option<Result<Flight, SimError>> {
        let (dt, r) = (sw.dt, sw.r);
        let half = self.terrain.half_extent_m();
        let cur = pw.bodies[ball.body].translation();
        let prev = ball.prev;
        let t0 = (k - 1) as f64 * dt;
        let filter = QueryFilter::default();
        // The arc through prev and cur under known gravity: p(τ) = prev + (cur−prev)τ + ½g h² τ(τ−1).
        let arc = |tau: f32| {
            let h = dt as f32;
            prev + (cur - prev) * tau + sw.g_vec * (0.5 * h * h * tau * (tau - 1.0))
        };
        let n_chords = if ball.cleared {
            sw.chords
        } else {
            sw.chords.max(16)
        };
        let low = prev.y.min(cur.y) as f64 - r;
        if !ball.cleared || low <= self.top_m + 1e-3 {
            for s in 0..n_chords {
                let (ta, tb) = (s as f32 / n_chords as f32, (s + 1) as f32 / n_chords as f32);
                let (a, b) = (arc(ta), arc(tb));
                if !ball.cleared {
                    // Still touching the ground at the muzzle: wait until the ball is clear, or
                    // stop if it is being driven into the ground.
                    let Some((d, foot)) = signed_distance(pw, b, filter) else {
                        continue;
                    };
                    if d > r {
                        ball.cleared = true;
                    } else if d < ball.prev_distance - 1e-7 && ball.prev_distance.is_finite() {
                        let start_foot = signed_distance(pw, to_rapier(self.start), filter)
                            .map_or(foot, |(_, f)| f);
                        return Some(Ok(ball.finish(
                            Outcome::Blocked,
                            0.0,
                            from_rapier(start_foot),
                            None,
                        )));
                    }
                    ball.prev_distance = d;
                    continue;
                }
                if self.chord_surely_clear(a, b) {
                    continue;
                }
                // A touch in this chord: its end is in the ground, or the sweep meets the
                // surface on the way (a ridge passed within the chord) and the exact distance
                // confirms it. The chord's start is clear (the previous chord's end was).
                let end_gap = if self.surely_clear(from_rapier(b)) {
                    None
                } else {
                    gap(pw, filter, &arc, tb, r)
                };
                let bracket = match end_gap {
                    Some((f_b, _)) if f_b <= 0.0 => Some((ta, tb)),
                    _ => pw
                        .cast_shape(
                            &Pose::from_translation(a),
                            b - a,
                            &sw.ball,
                            sw.cast_options,
                            filter,
                        )
                        .and_then(|(_, hit)| {
                            let u0 = ta + hit.time_of_impact / n_chords as f32;
                            touching_after(pw, filter, &arc, u0.clamp(ta, tb), tb, r)
                                .map(|hi| (ta, hi))
                        }),
                };
                let Some((lo, hi)) = bracket else {
                    continue;
                };
                let Some((u, centre, foot)) = refine_contact(pw, filter, &arc, lo, hi, r) else {
                    continue;
                };
                let du = 1e-3_f32;
                let velocity = from_rapier((arc(u + du) - arc(u - du)) / (2.0 * du * dt as f32));
                let normal = from_rapier((centre - foot).normalize_or_zero());
                let incidence_rad = incidence(normal, velocity);
                // A touch while moving away from the ground is the muzzle contact the ball
                // is still leaving (it starts touching), not a landing.
                if incidence_rad.is_none_or(|i| i <= 0.0) {
                    continue;
                }
                let t = t0 + f64::from(u) * dt;
                if let Err(e) = check_landing(u, t, self.start, from_rapier(centre), &ball.launch) {
                    return Some(Err(e));
                }
                ball.push(t, from_rapier(centre));
                return Some(Ok(ball.finish(
                    Outcome::Landed,
                    t,
                    from_rapier(foot),
                    incidence_rad,
                )));
            }
        }
        let c = from_rapier(cur);
        let t1 = k as f64 * dt;
        if c[0].abs() > half || c[1].abs() > half {
            // Horizontal motion is linear: interpolate to the edge crossing.
            let p = from_rapier(prev);
            let frac = super::exit_time(p[0], p[1], c[0] - p[0], c[1] - p[1], half).min(1.0);
            let (x, y) = (p[0] + frac * (c[0] - p[0]), p[1] + frac * (c[1] - p[1]));
            let t = t0 + frac * dt;
            ball.push(t, [x, y, p[2] + frac * (c[2] - p[2])]);
            let point = self.ground_below(x, y);
            return Some(Ok(ball.finish(Outcome::LeftTerrain, t, point, None)));
        }
        if t1 >= self.max_secs {
            let p = from_rapier(prev);
            let frac = ((self.max_secs - t0) / dt).clamp(0.0, 1.0);
            let (x, y) = (p[0] + frac * (c[0] - p[0]), p[1] + frac * (c[1] - p[1]));
            ball.push(self.max_secs, [x, y, p[2] + frac * (c[2] - p[2])]);
            let point = self.ground_below(x, y);
            return Some(Ok(ball.finish(
                Outcome::TimedOut,
                self.max_secs,
                point,
                None,
            )));
        }
        ball.push(t1, c);
        ball.prev = cur;
        None
    }
}

impl Ballistics for RapierBallistics {
    fn fly(&self, realised: &Launch, record: Record) -> Result<Flight, SimError> {
        self.flights(&[(*realised, record)])
            .pop()
            .expect("one launch, one flight")
    }

    fn impacts(&self, realised: &[Launch]) -> Vec<Result<Flight, SimError>> {
        let batch: Vec<(Launch, Record)> =
            realised.iter().map(|l| (*l, Record::ImpactOnly)).collect();
        self.flights(&batch)
    }
}
