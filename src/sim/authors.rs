//! The authors' backend: their point-mass marching, for an exact comparison with their results.
//!
//! As in their simulator: the point starts at the ground height at the cannon; it marches in
//! horizontal steps of 0.1 m along the azimuth, evaluating the closed-form height at each step, and
//! the first step whose height is below the terrain is the landing point (a quantised impact); a
//! shot whose step passes |x| or |y| = 24 m (twice their 12 m bound) stops there as
//! [`Outcome::LeftTerrain`]. No ball radius, no time limit beyond the world's.

use super::{Ballistics, Flight, Outcome, Record, SimError, TrajectorySample, check_flyable};
use crate::task::Launch;
use crate::world::{Terrain, World};

/// The authors' horizontal step, metres.
pub const STEP_M: f64 = 0.1;

/// The authors' stopping bound on |x| and |y|, metres.
pub const BOUND_M: f64 = 24.0;

/// The authors' marching simulator.
#[derive(Debug, Clone)]
pub struct AuthorsBallistics {
    terrain: Terrain,
    gravity_mps2: f64,
    cannon_m: f64,
    max_secs: f64,
}

impl AuthorsBallistics {
    /// The backend for `world`.
    pub fn new(world: &World) -> Self {
        Self {
            terrain: world.terrain.clone(),
            gravity_mps2: world.gravity_mps2,
            cannon_m: world.cannon_ground_m(),
            max_secs: world.flight_max_secs,
        }
    }
}

impl AuthorsBallistics {
    /// A launch with no horizontal speed (speed 0, or elevation ±π/2), which the marching cannot
    /// step: the point rises and falls back at the cannon after 2·v_z/g, is still in the air at
    /// the world's time limit, or (v_z ≤ 0) never leaves: [`Outcome::Blocked`].
    fn vertical(&self, realised: &Launch, record: Record) -> Flight {
        let vz = realised.speed_mps * realised.elevation_rad.sin();
        let t_down = (2.0 * vz / self.gravity_mps2).max(0.0);
        let (outcome, t) = if t_down > self.max_secs {
            (Outcome::TimedOut, self.max_secs)
        } else if t_down == 0.0 {
            (Outcome::Blocked, 0.0)
        } else {
            (Outcome::Landed, t_down)
        };
        let cannon = [0.0, 0.0, self.cannon_m];
        let z = |t: f64| self.cannon_m + vz * t - 0.5 * self.gravity_mps2 * t * t;
        Flight {
            outcome,
            impact_in_world: cannon,
            flight_secs: t,
            incidence_rad: None,
            trajectory: (record == Record::Trajectory).then(|| {
                [0.0, 0.5 * t, t]
                    .into_iter()
                    .map(|t_secs| TrajectorySample {
                        t_secs,
                        centre_in_world: [0.0, 0.0, z(t_secs)],
                    })
                    .collect()
            }),
        }
    }
}

impl Ballistics for AuthorsBallistics {
    fn fly(&self, realised: &Launch, record: Record) -> Result<Flight, SimError> {
        check_flyable(realised)?;
        let (sa, ca) = realised.azimuth_rad.sin_cos();
        let horizontal_mps = realised.speed_mps * realised.elevation_rad.cos();
        let tan_e = realised.elevation_rad.tan();
        // Height along the path at horizontal distance d: z0 + d·tan θ − g·d² / (2 (v cos θ)²).
        let curvature = -0.5 * self.gravity_mps2 / (horizontal_mps * horizontal_mps);
        let mut samples = Vec::new();
        if horizontal_mps < 1e-9 {
            return Ok(self.vertical(realised, record));
        }
        let at = |d: f64| -> (f64, [f64; 3]) {
            let t = if horizontal_mps > 0.0 {
                d / horizontal_mps
            } else {
                f64::INFINITY
            };
            (
                t,
                [
                    d * ca,
                    d * sa,
                    self.cannon_m + d * tan_e + d * d * curvature,
                ],
            )
        };
        if record == Record::Trajectory {
            samples.push(TrajectorySample {
                t_secs: 0.0,
                centre_in_world: [0.0, 0.0, self.cannon_m],
            });
        }
        let mut k = 1_u64;
        loop {
            let d = k as f64 * STEP_M;
            let (t, p) = at(d);
            if record == Record::Trajectory {
                samples.push(TrajectorySample {
                    t_secs: t,
                    centre_in_world: p,
                });
            }
            let ground = self.terrain.height(p[0], p[1]);
            // The time limit first: a step reached after it was never flown.
            let outcome = if t > self.max_secs {
                Some(Outcome::TimedOut)
            } else if p[2] < ground {
                Some(Outcome::Landed)
            } else if p[0].abs() > BOUND_M || p[1].abs() > BOUND_M {
                Some(Outcome::LeftTerrain)
            } else {
                None
            };
            if let Some(outcome) = outcome {
                return Ok(Flight {
                    outcome,
                    impact_in_world: [p[0], p[1], ground],
                    flight_secs: t,
                    incidence_rad: None,
                    trajectory: (record == Record::Trajectory).then_some(samples),
                });
            }
            k += 1;
        }
    }
}
