//! The simulator: one [`Ballistics`] trait, three backends.
//!
//! - [`rapier::RapierBallistics`] — the physics-grounded one: the terrain is a rapier3d heightfield
//!   collider, the projectile a rapier rigid body;
//! - [`analytic::AnalyticBallistics`] — the closed-form parabola intersected with the smooth true
//!   surface, to a stated tolerance;
//! - [`authors::AuthorsBallistics`] — the authors' 0.1 m marching, to pin a difference from their
//!   results on physics or on the learner.
//!
//! Fed by a [`World`] and a realised [`Launch`] (noise is drawn by the caller, once, from an RNG it
//! owns); feeds the learners a [`Shot`]: commanded and realised launch and the [`Flight`].
//!
//! One impact point for all backends: the ball (radius from the world) starts with its centre one
//! radius above the ground at the origin, and the impact point is the ground point it first touches
//! after leaving the muzzle (the authors' backend: their point mass's first sample below ground).

pub mod analytic;
pub mod authors;
pub mod parity;
pub mod rapier;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::task::{EnvContext, Launch, LaunchNoise};
use crate::world::World;

/// How a flight ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The ball touched the ground; the point is the contact point.
    Landed,
    /// The ball's centre left the terrain square before touching down; the point is where it left
    /// (on the square's edge, at ground level there). Scored like any other point: it is ≥ 19 m from
    /// every paper target, so its reward is very low but finite and smooth in θ.
    LeftTerrain,
    /// Still in the air at the world's time limit; the point is below the ball then.
    TimedOut,
    /// The ground blocks the launch at the muzzle (it points into the ground there, or has no
    /// speed to leave it): no flight. The point is the ground under the muzzle, the time 0 —
    /// kept apart from [`Outcome::Landed`], whose time is always positive.
    Blocked,
}

impl Outcome {
    /// The name used in files (as serialised).
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Landed => "landed",
            Outcome::LeftTerrain => "left_terrain",
            Outcome::TimedOut => "timed_out",
            Outcome::Blocked => "blocked",
        }
    }
}

/// One sample of a flight: time and ball centre, world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectorySample {
    /// Seconds since launch.
    pub t_secs: f64,
    /// Ball centre (authors: the point mass), metres, world frame (Z up).
    pub centre_in_world: [f64; 3],
}

/// What a backend returns for one launch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Flight {
    /// How it ended.
    pub outcome: Outcome,
    /// The impact point (or the leaving / time-limit point), metres, world frame.
    pub impact_in_world: [f64; 3],
    /// Seconds from launch to the impact point.
    pub flight_secs: f64,
    /// For a landing, the angle between the ball's velocity and the ground's tangent plane at the
    /// contact, radians (π/2 = straight down). A surface error δz moves the impact point by about
    /// δz / tan(incidence): grazing landings are where backends may disagree most.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub incidence_rad: Option<f64>,
    /// The sampled trajectory, when asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<Vec<TrajectorySample>>,
}

impl Flight {
    /// The impact point on the ground plane (x, y), metres — the paper's f(τ).
    pub fn impact_xy(&self) -> [f64; 2] {
        [self.impact_in_world[0], self.impact_in_world[1]]
    }
}

/// A shot: what was commanded, what happened at the muzzle, and the flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Shot {
    /// The commanded launch (enters the reward's penalties).
    pub commanded: Launch,
    /// The realised launch after noise (what was flown).
    pub realised: Launch,
    /// The flight of the realised launch.
    pub flight: Flight,
}

/// Whether to keep the trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Record {
    /// Only the impact.
    ImpactOnly,
    /// Also the sampled trajectory.
    Trajectory,
}

/// A launch the simulator cannot fly.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A field is NaN or infinite.
    #[error(
        "launch is not finite: elevation {elevation_rad} rad, azimuth {azimuth_rad} rad, speed {speed_mps} m/s"
    )]
    NonFinite {
        /// Elevation given.
        elevation_rad: f64,
        /// Azimuth given.
        azimuth_rad: f64,
        /// Speed given.
        speed_mps: f64,
    },
    /// A backend found a landing that cannot be: outside the step that found it, at a time ≤ 0,
    /// behind the muzzle along the flight, or (analytic) with the ball not touching the ground. A
    /// bug of the backend, reported instead of a shot.
    #[error(
        "impossible landing after {t_secs} s, {along_m} m along the flight, for launch elevation {} rad, azimuth {} rad, speed {} m/s (a simulator bug: please report it)",
        launch.elevation_rad,
        launch.azimuth_rad,
        launch.speed_mps
    )]
    ImpossibleLanding {
        /// The time it reported.
        t_secs: f64,
        /// How far ahead of the muzzle the ball centre was, along the launch's horizontal
        /// direction, metres.
        along_m: f64,
        /// The realised launch.
        launch: Launch,
    },
    /// Faster than the backend flies correctly.
    #[error(
        "launch speed {speed_mps} m/s is more than the {backend} backend flies correctly; allowed: <= {max_mps} m/s"
    )]
    TooFast {
        /// Speed given.
        speed_mps: f64,
        /// The backend's limit.
        max_mps: f64,
        /// Which backend.
        backend: &'static str,
    },
    /// A negative speed.
    #[error("launch speed {speed_mps} m/s is negative; allowed: >= 0")]
    NegativeSpeed {
        /// Speed given.
        speed_mps: f64,
    },
}

/// How far ahead of the muzzle `start` the ball's centre is, along `launch`'s horizontal
/// direction, metres (what [`SimError::ImpossibleLanding`] reports).
pub(crate) fn along_flight_m(start: [f64; 3], centre: [f64; 3], launch: &Launch) -> f64 {
    let (sa, ca) = launch.azimuth_rad.sin_cos();
    (centre[0] - start[0]) * ca + (centre[1] - start[1]) * sa
}

/// Checks what every backend needs of a launch.
pub(crate) fn check_flyable(launch: &Launch) -> Result<(), SimError> {
    if !launch.is_finite() {
        return Err(SimError::NonFinite {
            elevation_rad: launch.elevation_rad,
            azimuth_rad: launch.azimuth_rad,
            speed_mps: launch.speed_mps,
        });
    }
    if launch.speed_mps < 0.0 {
        return Err(SimError::NegativeSpeed {
            speed_mps: launch.speed_mps,
        });
    }
    Ok(())
}

/// A ballistics backend: flies a realised launch in its world.
pub trait Ballistics: Send + Sync {
    /// Flies `realised` and reports how it ended; with [`Record::Trajectory`] also the path.
    fn fly(&self, realised: &Launch, record: Record) -> Result<Flight, SimError>;

    /// The flight of `realised`, impact only.
    fn impact(&self, realised: &Launch) -> Result<Flight, SimError> {
        self.fly(realised, Record::ImpactOnly)
    }

    /// The flights of many launches, impact only, in order: each exactly what [`Self::impact`]
    /// gives for it (a backend that can fly them together, for speed, still does).
    fn impacts(&self, realised: &[Launch]) -> Vec<Result<Flight, SimError>> {
        realised.iter().map(|l| self.impact(l)).collect()
    }

    /// A lower bound on the horizontal distance from `point_xy` to the impact point [`Self::impact`]
    /// gives for `realised`, whatever the flight's outcome, where the backend can give one for far
    /// less than a flight; `None` otherwise (the default). A search may skip the flight of a launch
    /// that this bound already rules out.
    fn impact_distance_bound(&self, realised: &Launch, point_xy: [f64; 2]) -> Option<f64> {
        let _ = (realised, point_xy);
        None
    }

    /// A shot: `commanded` with noise realised from `rng`, flown.
    fn shoot(
        &self,
        commanded: &Launch,
        noise: &LaunchNoise,
        rng: &mut dyn Rng,
        record: Record,
    ) -> Result<Shot, SimError> {
        let realised = noise.realise(commanded, rng);
        Ok(Shot {
            commanded: *commanded,
            realised,
            flight: self.fly(&realised, record)?,
        })
    }

    /// A shot without launch noise: `commanded` as `world` flies it in `env` (its environment
    /// acts, if it has one), impact only.
    fn shoot_noise_free(
        &self,
        world: &World,
        commanded: &Launch,
        env: &EnvContext,
    ) -> Result<Shot, SimError> {
        let realised = world.flown(commanded, env);
        Ok(Shot {
            commanded: *commanded,
            realised,
            flight: self.impact(&realised)?,
        })
    }
}

/// Which backend to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Physics {
    /// rapier3d rigid body over a heightfield collider.
    Rapier,
    /// Closed-form parabola against the smooth surface.
    Analytic,
    /// The authors' 0.1 m marching.
    Authors,
}

impl Physics {
    /// The backend for `world`.
    pub fn backend(self, world: &World) -> Box<dyn Ballistics> {
        match self {
            Physics::Rapier => Box::new(rapier::RapierBallistics::new(world)),
            Physics::Analytic => Box::new(analytic::AnalyticBallistics::new(world)),
            Physics::Authors => Box::new(authors::AuthorsBallistics::new(world)),
        }
    }

    /// Every backend.
    pub const ALL: [Physics; 3] = [Physics::Rapier, Physics::Analytic, Physics::Authors];

    /// The name used in flags and files.
    pub fn name(self) -> &'static str {
        match self {
            Physics::Rapier => "rapier",
            Physics::Analytic => "analytic",
            Physics::Authors => "authors",
        }
    }

    /// One line for help texts.
    pub fn about(self) -> &'static str {
        match self {
            Physics::Rapier => "rapier3d rigid body over a heightfield collider",
            Physics::Analytic => "closed-form parabola against the smooth surface",
            Physics::Authors => "the authors' 0.1 m marching",
        }
    }
}

/// The incidence angle of velocity `v` on a surface with unit normal `n`, radians.
pub(crate) fn incidence(n: [f64; 3], v: [f64; 3]) -> Option<f64> {
    let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (speed > 0.0).then(|| {
        (-(n[0] * v[0] + n[1] * v[1] + n[2] * v[2]) / speed)
            .clamp(-1.0, 1.0)
            .asin()
    })
}

/// Where a ball centre moving in a straight horizontal line from `(x, y)` with velocity `(vx, vy)`
/// first leaves the square |x|, |y| ≤ half, as a time ≥ 0 (infinity if never).
pub(crate) fn exit_time(x: f64, y: f64, vx: f64, vy: f64, half: f64) -> f64 {
    let axis = |p: f64, v: f64| {
        if v > 0.0 {
            (half - p) / v
        } else if v < 0.0 {
            (-half - p) / v
        } else {
            f64::INFINITY
        }
    };
    axis(x, vx).min(axis(y, vy)).max(0.0)
}
