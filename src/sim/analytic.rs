//! The analytic backend: the closed-form flight c(t) = c₀ + v₀t − ½g t² ẑ intersected with the
//! smooth true surface.
//!
//! The impact is the first time after the ball has cleared the muzzle at which the distance from
//! its centre to the surface equals its radius: F(t) = dist(c(t), surface) − r = 0. Three stages,
//! all in f64:
//! 1. skip, in closed form, the part of the flight where the ball is above the highest terrain;
//! 2. conservative advancement elsewhere: with the vertical gap γ of the centre and the terrain's
//!    slope bound M, dist ≥ γ/√(1+M²), and the ball moves at most (|v| + gΔ)Δ in Δ, so a step of
//!    that size cannot skip a contact;
//! 3. once within 1 mm, the exact distance (Newton projection on the surface, [`Terrain::project`])
//!    with Newton steps in t, a root bracketed as soon as F changes sign and closed by the Illinois
//!    method to |F| ≤ [`DISTANCE_TOL_M`].
//!
//! Newton steps alone could step over a graze (F dips below zero and back within one step); a step
//! that starts closing in and ends moving away brackets a local minimum of F, which is located by
//! bisection on the sign of the approach speed and checked, so grazes of any depth are caught.

use super::{
    Ballistics, Flight, Outcome, Record, SimError, TrajectorySample, along_flight_m, check_flyable,
    exit_time, incidence,
};
use crate::task::Launch;
use crate::world::{Terrain, World};

/// Distance tolerance of the contact solve, metres.
pub const DISTANCE_TOL_M: f64 = 1e-9;

/// Below this lower bound on the clearance, switch to exact distances, metres.
const NEAR_M: f64 = 1e-3;

/// Longest Newton step, in conservative steps (≈ 1 / sin 3°).
const MAX_NEWTON_RATIO: f64 = 20.0;

/// A step Δ in which a ball at distance `clearance` beyond contact, moving at `speed` under
/// gravity `g`, cannot reach contact: (speed + gΔ)·Δ ≤ clearance.
fn conservative_step(clearance: f64, speed: f64, g: f64) -> f64 {
    let first = clearance / speed.max(1e-12);
    (clearance / (speed + g * first)).max(1e-12)
}

/// A landing's ball centre is within this of one radius from the surface (the contact solve's
/// [`DISTANCE_TOL_M`], with room for its last bracket), or the landing is reported as impossible:
/// what [`AnalyticBallistics::impact_distance_bound`] rests on, metres.
pub const LANDED_TOL_M: f64 = 1e-6;

/// Sampling interval of recorded trajectories, seconds.
const SAMPLE_SECS: f64 = 1.0 / 60.0;

/// Closed-form ballistics against the smooth surface.
#[derive(Debug, Clone)]
pub struct AnalyticBallistics {
    terrain: Terrain,
    gravity_mps2: f64,
    radius_m: f64,
    start: [f64; 3],
    max_secs: f64,
    /// Where a blocked launch reports its impact: the foot of the muzzle's centre on the surface,
    /// the same for every launch.
    blocked_xy: [f64; 2],
}

/// The ball's state along the parabola.
struct Parabola {
    c0: [f64; 3],
    v0: [f64; 3],
    g: f64,
}

impl Parabola {
    fn at(&self, t: f64) -> [f64; 3] {
        [
            self.c0[0] + self.v0[0] * t,
            self.c0[1] + self.v0[1] * t,
            self.c0[2] + self.v0[2] * t - 0.5 * self.g * t * t,
        ]
    }

    fn velocity(&self, t: f64) -> [f64; 3] {
        [self.v0[0], self.v0[1], self.v0[2] - self.g * t]
    }

    /// The interval during which the centre is above `z`, if the apex is.
    fn above(&self, z: f64) -> Option<(f64, f64)> {
        let [_, _, vz] = self.v0;
        let disc = vz * vz + 2.0 * self.g * (self.c0[2] - z);
        (disc > 0.0).then(|| {
            let s = disc.sqrt();
            ((vz - s) / self.g, (vz + s) / self.g)
        })
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

impl AnalyticBallistics {
    /// The backend for `world`.
    pub fn new(world: &World) -> Self {
        let start = world.ball_start_in_world();
        let foot = world.terrain.project(start).foot_in_world;
        Self {
            terrain: world.terrain.clone(),
            gravity_mps2: world.gravity_mps2,
            radius_m: world.ball_radius_m,
            start,
            max_secs: world.flight_max_secs,
            blocked_xy: [foot[0], foot[1]],
        }
    }

    /// What every landing must satisfy: a positive time, and the ball touching the ground (its
    /// centre `signed_distance_m` from the surface, within [`LANDED_TOL_M`] of one radius). The
    /// parabola's centre is always ahead of the muzzle at a positive time.
    fn check_landing(
        &self,
        t_secs: f64,
        centre: [f64; 3],
        signed_distance_m: f64,
        launch: &Launch,
    ) -> Result<(), SimError> {
        let touching = (signed_distance_m - self.radius_m).abs() <= LANDED_TOL_M;
        let ok = t_secs > 0.0 && touching;
        debug_assert!(
            ok,
            "impossible landing: t {t_secs} s, centre {signed_distance_m} m from the surface"
        );
        if ok {
            return Ok(());
        }
        Err(SimError::ImpossibleLanding {
            t_secs,
            along_m: along_flight_m(self.start, centre, launch),
            launch: *launch,
        })
    }

    /// F(t) = dist(c(t), surface) − r, and the surface normal at the foot.
    fn clearance(&self, p: &Parabola, t: f64) -> (f64, [f64; 3]) {
        let proj = self.terrain.project(p.at(t));
        (proj.signed_distance_m - self.radius_m, proj.normal)
    }

    /// The first time ≥ 0 at which the ball has left the muzzle contact (F > 0), or `None` when the
    /// launch points into the ground.
    fn clear_time(&self, p: &Parabola) -> Option<f64> {
        let (f0, n) = self.clearance(p, 0.0);
        if f0 > 0.0 {
            return Some(0.0);
        }
        let rate = dot(n, p.velocity(0.0));
        if rate <= 0.0 {
            return None;
        }
        let mut t = (-f0 / rate).max(1e-12);
        for _ in 0..60 {
            if self.clearance(p, t).0 > 0.0 {
                return Some(t);
            }
            t *= 2.0;
        }
        None
    }

    /// The first contact time in [t_start, t_end], if any.
    fn first_contact(&self, p: &Parabola, t_start: f64, t_end: f64) -> Option<f64> {
        let r = self.radius_m;
        let g = self.gravity_mps2;
        let slope_factor = (1.0 + self.terrain.max_slope().powi(2)).sqrt();
        let skip = p.above(self.terrain.max_height_m() + r);
        let mut t = t_start;
        // The last time known to have F > 0 (a bracket's left end).
        let mut t_safe = t_start;
        // The last exact-distance sample: its time and approach speed −n·v.
        let mut last_exact: Option<(f64, f64)> = None;
        for _ in 0..10_000 {
            if let Some((lo, hi)) = skip
                && t > lo
                && t < hi
            {
                t = hi;
                t_safe = hi;
            }
            if t > t_end {
                return None;
            }
            let c = p.at(t);
            let v = p.velocity(t);
            let speed = norm(v);
            if last_exact.is_none() {
                let gap = c[2] - self.terrain.height(c[0], c[1]);
                let lower = gap / slope_factor - r;
                if lower > NEAR_M {
                    // Conservative step: the ball cannot close `lower` in less than Δ.
                    t_safe = t;
                    t += conservative_step(lower, speed, g);
                    continue;
                }
            }
            let (f, n) = self.clearance(p, t);
            if f.abs() <= DISTANCE_TOL_M {
                return Some(t);
            }
            if f < 0.0 {
                return Some(self.illinois(p, t_safe, t));
            }
            let approach = -dot(n, v);
            // The previous step started closing in and this one ends moving away: F had a local
            // minimum in between, which may dip below zero (a graze). Find it and check.
            if let Some((t_prev, approach_prev)) = last_exact
                && approach_prev > 0.0
                && approach <= 0.0
                && let Some(t_dip) = self.dip_below(p, t_prev, t)
            {
                return Some(self.illinois(p, t_prev, t_dip));
            }
            t_safe = t;
            if f > NEAR_M {
                last_exact = None;
                t += conservative_step(f, speed, g);
                continue;
            }
            last_exact = Some((t, approach));
            // Newton in t, but at most MAX_NEWTON_RATIO conservative steps long, so that one step
            // never spans more than a graze.
            let safe = f / speed.max(1e-12);
            // F'' is bounded by K = g + 2|v|²κ (the ball's acceleration plus the ground's
            // curvature seen at speed), so F(t + s) ≥ F + F's − ½Ks², which stays positive up to
            // s* = (F' + √(F'² + 2KF)) / K: moving away after a near-touch, that step is safe and
            // far longer than F/|v| (which would crawl along a tangency).
            let k = g + 2.0 * speed * speed * self.terrain.max_curvature();
            let fp = -approach;
            let curved = if k > 0.0 {
                (fp + (fp * fp + 2.0 * k * f).sqrt()) / k
            } else {
                f64::INFINITY
            };
            let dt = if approach > 0.0 {
                (f / approach)
                    .min(MAX_NEWTON_RATIO * safe)
                    .max(curved.min(f / approach))
            } else {
                curved.max(safe)
            };
            t += dt.max(1e-15);
        }
        Some(t)
    }

    /// Given approach(a) > 0 ≥ approach(b), the minimum of F on [a, b] by bisection on the sign of
    /// the approach speed; the time of that minimum if F < 0 there.
    fn dip_below(&self, p: &Parabola, mut a: f64, mut b: f64) -> Option<f64> {
        for _ in 0..60 {
            let m = 0.5 * (a + b);
            let (f, n) = self.clearance(p, m);
            if f < 0.0 {
                return Some(m);
            }
            if -dot(n, p.velocity(m)) > 0.0 {
                a = m;
            } else {
                b = m;
            }
            if b - a < 1e-13 {
                break;
            }
        }
        None
    }

    /// Closes a bracket [a, b] with F(a) > 0 > F(b) by the Illinois (modified regula falsi) method.
    fn illinois(&self, p: &Parabola, mut a: f64, mut b: f64) -> f64 {
        let mut fa = self.clearance(p, a).0;
        let mut fb = self.clearance(p, b).0;
        let mut side = 0;
        for _ in 0..100 {
            let c = (a * fb - b * fa) / (fb - fa);
            let fc = self.clearance(p, c).0;
            if fc.abs() <= DISTANCE_TOL_M || (b - a).abs() < 1e-15 {
                return c;
            }
            if fc > 0.0 {
                a = c;
                fa = fc;
                if side == 1 {
                    fb *= 0.5;
                }
                side = 1;
            } else {
                b = c;
                fb = fc;
                if side == -1 {
                    fa *= 0.5;
                }
                side = -1;
            }
        }
        0.5 * (a + b)
    }

    fn ground_below(&self, c: [f64; 3]) -> [f64; 3] {
        [c[0], c[1], self.terrain.height(c[0], c[1])]
    }
}

/// The distance from `q` to the segment c₀ + v t, t ∈ [a, b], in the plane.
fn segment_distance(c0: [f64; 2], v: [f64; 2], (a, b): (f64, f64), q: [f64; 2]) -> f64 {
    let vv = v[0] * v[0] + v[1] * v[1];
    let t = if vv > 0.0 {
        (((q[0] - c0[0]) * v[0] + (q[1] - c0[1]) * v[1]) / vv).clamp(a, b)
    } else {
        a
    };
    (c0[0] + v[0] * t - q[0]).hypot(c0[1] + v[1] * t - q[1])
}

impl Ballistics for AnalyticBallistics {
    /// Where the impact can be, from the parabola and the terrain's height bounds alone. A
    /// landing's centre is within ρ = r + [`LANDED_TOL_M`] of a surface point ([`Self::check_landing`]
    /// refuses any other), so its height is within [min height − ρ, max height + ρ] and the foot
    /// within ρ of it horizontally (a projection's foot is no farther than the centre's distance):
    /// the impact is within ρ of the centre's track while it is in that band — from the muzzle
    /// until it first rises above the band, and from its descent into the band until it sinks
    /// below it. The other outcomes are the point below the centre at the square's edge or the
    /// time limit, and a blocked launch's foot of the muzzle.
    fn impact_distance_bound(&self, realised: &Launch, q: [f64; 2]) -> Option<f64> {
        check_flyable(realised).ok()?;
        if self.gravity_mps2 <= 0.0 {
            return None;
        }
        let p = Parabola {
            c0: self.start,
            v0: realised.velocity_in_world(),
            g: self.gravity_mps2,
        };
        let rho = self.radius_m + LANDED_TOL_M;
        let (_, t_sunk) = p.above(self.terrain.min_height_m() - rho)?;
        let c0 = [p.c0[0], p.c0[1]];
        let v = [p.v0[0], p.v0[1]];
        let track = match p.above(self.terrain.max_height_m() + rho) {
            // Up through the band, above it, and down into it again.
            Some((t_up, t_down)) if t_up > 0.0 => segment_distance(c0, v, (0.0, t_up), q)
                .min(segment_distance(c0, v, (t_down, t_sunk), q)),
            // Above the band from the muzzle on (the ball starts above every hill).
            Some((_, t_down)) => segment_distance(c0, v, (t_down.max(0.0), t_sunk), q),
            // Never above it.
            None => segment_distance(c0, v, (0.0, t_sunk), q),
        };
        let t_exit = exit_time(
            p.c0[0],
            p.c0[1],
            p.v0[0],
            p.v0[1],
            self.terrain.half_extent_m(),
        );
        let stop = p.at(if t_exit <= self.max_secs {
            t_exit
        } else {
            self.max_secs
        });
        let stop = (stop[0] - q[0])
            .hypot(stop[1] - q[1])
            .min((self.blocked_xy[0] - q[0]).hypot(self.blocked_xy[1] - q[1]));
        // Rounding of the track's points and of the projection, with room to spare: the world's
        // size (metres) times 1e-12, and a nanometre.
        let scale = c0[0].abs()
            + c0[1].abs()
            + q[0].abs()
            + q[1].abs()
            + v[0].abs().max(v[1].abs()) * t_sunk;
        let margin = 1e-9 + 1e-12 * scale;
        Some(((track - rho).min(stop) - margin).max(0.0))
    }

    fn fly(&self, realised: &Launch, record: Record) -> Result<Flight, SimError> {
        check_flyable(realised)?;
        let p = Parabola {
            c0: self.start,
            v0: realised.velocity_in_world(),
            g: self.gravity_mps2,
        };
        let half = self.terrain.half_extent_m();
        let t_exit = exit_time(p.c0[0], p.c0[1], p.v0[0], p.v0[1], half);
        let t_end = t_exit.min(self.max_secs);
        let landed = |t: f64| {
            let centre = p.at(t);
            let proj = self.terrain.project(centre);
            self.check_landing(t, centre, proj.signed_distance_m, realised)?;
            Ok::<_, SimError>((
                Outcome::Landed,
                t,
                proj.foot_in_world,
                incidence(proj.normal, p.velocity(t)),
            ))
        };
        let (outcome, t, point, incidence_rad) = match self.clear_time(&p) {
            None => {
                let proj = self.terrain.project(p.at(0.0));
                (Outcome::Blocked, 0.0, proj.foot_in_world, None)
            }
            Some(t_clear) => match self.first_contact(&p, t_clear, t_end) {
                Some(t) => landed(t)?,
                None if t_exit <= self.max_secs => (
                    Outcome::LeftTerrain,
                    t_exit,
                    self.ground_below(p.at(t_exit)),
                    None,
                ),
                None => (
                    Outcome::TimedOut,
                    self.max_secs,
                    self.ground_below(p.at(self.max_secs)),
                    None,
                ),
            },
        };
        let trajectory = (record == Record::Trajectory).then(|| {
            let n = (t / SAMPLE_SECS).floor() as usize;
            (0..=n)
                .map(|k| k as f64 * SAMPLE_SECS)
                .chain((t > n as f64 * SAMPLE_SECS).then_some(t))
                .map(|t_secs| TrajectorySample {
                    t_secs,
                    centre_in_world: p.at(t_secs),
                })
                .collect()
        });
        Ok(Flight {
            outcome,
            impact_in_world: point,
            flight_secs: t,
            incidence_rad,
            trajectory,
        })
    }
}
