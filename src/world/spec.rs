//! The world file's shape (serde, from `worlds/*.toml`) and its one-time check into a [`World`].
//!
//! A world file is either a generator (`[hills] kind = "random"`, drawn with a seed) or concrete
//! (`kind = "fixed"`, a list of hills). Checking turns a spec plus a seed into a [`World`]; a world
//! turns back into a concrete spec ([`World::to_spec`]) that loads to the identical terrain.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::World;
use super::error::WorldError;

/// The fastest launch a world may ask for, m/s: rapier 0.36 caps a body's linear speed at 400 m/s
/// (measured: flight times at 401–900 m/s all equal the one at 400 m/s while the positions are
/// right), so the rapier backend refuses a faster realised launch rather than mistime it.
pub const MAX_SPEED_MPS: f64 = 400.0;
use super::terrain::{Hill, Terrain};
use crate::task::{Interval, LaunchBounds, LaunchNoise, RewardWeights};

/// A world file, as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// A short name, shown in results.
    pub name: String,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Gravitational acceleration, m/s², > 0 (paper: 0.981, a tenth of Earth's, so that speeds up
    /// to 5 m/s reach the whole target square).
    pub gravity_mps2: f64,
    /// The box of commanded launches.
    pub launch: LaunchBounds,
    /// The square targets are drawn from.
    pub targets: TargetBox,
    /// Gaussian launch noise of training shots.
    pub noise: LaunchNoise,
    /// Reward weights.
    pub reward: RewardWeights,
    /// The projectile.
    #[serde(default)]
    pub ball: BallSpec,
    /// The terrain's extent and heightfield resolution.
    #[serde(default)]
    pub terrain: TerrainSpec,
    /// Flight limits.
    #[serde(default)]
    pub flight: FlightSpec,
    /// rapier's integration settings.
    #[serde(default)]
    pub rapier: RapierParams,
    /// The hills: a generator or a list.
    pub hills: HillsSpec,
    /// Where a concrete world came from, if it was drawn (written by `fcps world`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drawn_from: Option<DrawnFrom>,
    /// An environment-type context (none in the paper's cannon).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub environment: Option<super::Environment>,
}

/// The target square, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetBox {
    /// Target x range, metres (paper: [−11, 11]).
    pub x_m: Interval,
    /// Target y range, metres (paper: [−11, 11]).
    pub y_m: Interval,
}

/// The projectile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BallSpec {
    /// Ball radius, metres (default 0.02). Its centre starts one radius above the terrain at the
    /// origin; the impact point is its first contact with the ground.
    pub radius_m: f64,
}

impl Default for BallSpec {
    fn default() -> Self {
        Self { radius_m: 0.02 }
    }
}

/// The terrain's square and its heightfield resolution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainSpec {
    /// Half the side of the square, metres (default 30: the flat range reaches 25.5 m). A shot whose
    /// ball centre leaves the square before landing ends as `left_terrain`.
    pub half_extent_m: f64,
    /// Heightfield cell size, metres (default 0.05; must divide `half_extent_m`). Measured on the
    /// paper's worlds (README, "Parity and the choice of resolution"): rapier's impact gap to the
    /// smooth surface for landings at incidence ≥ 0.1 rad is 0.03 mm median, 0.55 mm max at
    /// 0.05 m, and grows about as cell² (0.11–0.14 mm median, 10.8 mm max at 0.2 m).
    pub cell_m: f64,
}

impl Default for TerrainSpec {
    fn default() -> Self {
        Self {
            half_extent_m: 30.0,
            cell_m: 0.05,
        }
    }
}

/// Flight limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightSpec {
    /// A shot still in the air after this long ends as `timed_out`, seconds (default 60; the
    /// paper's longest flight is ~12 s).
    pub max_secs: f64,
}

impl Default for FlightSpec {
    fn default() -> Self {
        Self { max_secs: 60.0 }
    }
}

/// The most rapier substeps one flight may take to its time limit (flight.max_secs / rapier.dt_secs
/// × rapier.substeps).
pub const MAX_SUBSTEPS_A_FLIGHT: f64 = 1e7;

/// The hills of a world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum HillsSpec {
    /// Drawn with a seed from the paper's generator.
    Random(RandomHills),
    /// Given one by one (`hill = []` for flat ground).
    Fixed {
        /// The hills.
        #[serde(default)]
        hill: Vec<Hill>,
    },
}

/// The authors' hill generator: hill k (k = 0..count) at azimuth k·azimuth_step_deg, at a distance,
/// height and spread drawn uniformly, in that order, from a ChaCha8 stream seeded with the seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomHills {
    /// Number of hills (paper: 10).
    pub count: usize,
    /// Angle between successive hills' directions, degrees (paper: 36).
    pub azimuth_step_deg: f64,
    /// Distance of a hill centre from the cannon, metres (paper: U[2, 10]).
    pub distance_m: Interval,
    /// Hill height, metres (paper: U[0.1, 0.5]).
    pub height_m: Interval,
    /// Hill spread, m² (paper: U[0.5, 8]).
    pub spread_m2: Interval,
}

/// Provenance of a drawn world.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrawnFrom {
    /// Name of the generator world.
    pub generator: String,
    /// Seed it was drawn with.
    pub seed: u64,
}

impl RandomHills {
    /// Draws the hills for `seed`.
    pub fn draw(&self, seed: u64) -> Vec<Hill> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut uniform = |iv: Interval| {
            if iv.width() > 0.0 {
                rng.random_range(iv.min..iv.max)
            } else {
                iv.min
            }
        };
        (0..self.count)
            .map(|k| {
                let dist = uniform(self.distance_m);
                let height_m = uniform(self.height_m);
                let spread_m2 = uniform(self.spread_m2);
                let az = (k as f64 * self.azimuth_step_deg).to_radians();
                Hill {
                    x_m: dist * az.cos(),
                    y_m: dist * az.sin(),
                    height_m,
                    spread_m2,
                }
            })
            .collect()
    }
}

/// Collects the first failed check.
struct Checker<'a> {
    source_name: &'a str,
}

impl Checker<'_> {
    fn fail(&self, field: &str, value: impl std::fmt::Display, allowed: &str) -> WorldError {
        let value = value.to_string();
        let value = match value.parse::<f64>() {
            Ok(x) => crate::task::compact(x),
            Err(_) => value,
        };
        WorldError::Invalid {
            source_name: self.source_name.to_string(),
            field: field.to_string(),
            value,
            allowed: allowed.to_string(),
        }
    }

    fn finite(&self, field: &str, x: f64) -> Result<f64, WorldError> {
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.fail(field, x, "a finite number"))
        }
    }

    fn positive(&self, field: &str, x: f64) -> Result<f64, WorldError> {
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(self.fail(field, x, "a finite number > 0"))
        }
    }

    fn non_negative(&self, field: &str, x: f64) -> Result<f64, WorldError> {
        if x.is_finite() && x >= 0.0 {
            Ok(x)
        } else {
            Err(self.fail(field, x, "a finite number >= 0"))
        }
    }

    fn range(&self, field: &str, x: f64, lo: f64, hi: f64) -> Result<f64, WorldError> {
        if x.is_finite() && x >= lo && x <= hi {
            Ok(x)
        } else {
            Err(self.fail(field, x, &format!("a finite number in [{lo}, {hi}]")))
        }
    }

    fn interval(&self, field: &str, iv: Interval) -> Result<Interval, WorldError> {
        self.finite(&format!("{field}[0]"), iv.min)?;
        self.finite(&format!("{field}[1]"), iv.max)?;
        if iv.min > iv.max {
            return Err(self.fail(
                field,
                format!("[{}, {}]", iv.min, iv.max),
                "[min, max] with min <= max",
            ));
        }
        Ok(iv)
    }

    fn interval_within(
        &self,
        field: &str,
        iv: Interval,
        lo: f64,
        hi: f64,
    ) -> Result<Interval, WorldError> {
        let iv = self.interval(field, iv)?;
        if iv.min < lo || iv.max > hi {
            return Err(self.fail(
                field,
                format!("[{}, {}]", iv.min, iv.max),
                &format!("[min, max] within [{lo}, {hi}]"),
            ));
        }
        Ok(iv)
    }
}

/// Most heightfield samples per side accepted (16 M samples in all, ~64 MB as f32).
pub const MAX_GRID_SIDE: usize = 4001;

impl WorldSpec {
    /// Parses TOML text; `source_name` (a path or a shipped name) goes into every error.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, WorldError> {
        toml::from_str(text).map_err(|e| WorldError::Parse {
            source_name: source_name.to_string(),
            message: e.to_string(),
        })
    }

    /// The spec as TOML text.
    pub fn to_toml(&self) -> String {
        // Serialising plain structs of numbers, strings and arrays cannot fail.
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# cannot serialise world: {e}\n"))
    }

    /// True when the hills must be drawn with a seed.
    pub fn is_generator(&self) -> bool {
        matches!(self.hills, HillsSpec::Random(_))
    }

    /// Checks every field and builds the world; `seed` draws a generator's hills (ignored for a
    /// concrete world).
    pub fn check(&self, source_name: &str, seed: u64) -> Result<World, WorldError> {
        let c = Checker { source_name };
        // Bounded: the rapier backend sweeps each step in chords whose number grows with √g.
        let gravity_mps2 = c.range("gravity_mps2", self.gravity_mps2, 1e-3, 1e3)?;
        let half_pi = std::f64::consts::FRAC_PI_2;
        let tau = std::f64::consts::TAU;
        let launch = LaunchBounds {
            elevation_rad: c.interval_within(
                "launch.elevation_rad",
                self.launch.elevation_rad,
                -half_pi,
                half_pi,
            )?,
            azimuth_rad: c.interval_within(
                "launch.azimuth_rad",
                self.launch.azimuth_rad,
                -tau,
                tau,
            )?,
            // Up to what every backend flies correctly (rapier caps a body's speed).
            speed_mps: c.interval_within(
                "launch.speed_mps",
                self.launch.speed_mps,
                0.0,
                MAX_SPEED_MPS,
            )?,
        };
        if launch.azimuth_rad.width() > tau + 1e-9 {
            return Err(c.fail(
                "launch.azimuth_rad",
                format!("[{}, {}]", launch.azimuth_rad.min, launch.azimuth_rad.max),
                "an interval at most one turn (2π) wide",
            ));
        }
        let targets = TargetBox {
            x_m: c.interval("targets.x_m", self.targets.x_m)?,
            y_m: c.interval("targets.y_m", self.targets.y_m)?,
        };
        let noise = LaunchNoise {
            elevation_sd_rad: c
                .non_negative("noise.elevation_sd_rad", self.noise.elevation_sd_rad)?,
            azimuth_sd_rad: c.non_negative("noise.azimuth_sd_rad", self.noise.azimuth_sd_rad)?,
            speed_sd_mps: c.non_negative("noise.speed_sd_mps", self.noise.speed_sd_mps)?,
        };
        let reward = RewardWeights {
            scale: c.positive("reward.scale", self.reward.scale)?,
            distance_sq: c.non_negative("reward.distance_sq", self.reward.distance_sq)?,
            speed: c.non_negative("reward.speed", self.reward.speed)?,
            elevation_sq: c.non_negative("reward.elevation_sq", self.reward.elevation_sq)?,
        };
        let ball_radius_m = c.range("ball.radius_m", self.ball.radius_m, 1e-4, 1.0)?;
        let half_extent_m = c.range(
            "terrain.half_extent_m",
            self.terrain.half_extent_m,
            1.0,
            1e4,
        )?;
        let cell_m = c.range("terrain.cell_m", self.terrain.cell_m, 1e-3, half_extent_m)?;
        let cells_per_half = half_extent_m / cell_m;
        if (cells_per_half - cells_per_half.round()).abs() > 1e-6 * cells_per_half.max(1.0) {
            return Err(c.fail(
                "terrain.cell_m",
                cell_m,
                &format!("a cell size that divides terrain.half_extent_m = {half_extent_m} into whole cells"),
            ));
        }
        let side = 2 * cells_per_half.round() as usize + 1;
        if side > MAX_GRID_SIDE {
            return Err(c.fail(
                "terrain.cell_m",
                cell_m,
                &format!(
                    "at most {MAX_GRID_SIDE} samples per side: cell_m >= {}",
                    2.0 * half_extent_m / (MAX_GRID_SIDE - 1) as f64
                ),
            ));
        }
        if !targets
            .x_m
            .min
            .abs()
            .max(targets.x_m.max.abs())
            .le(&half_extent_m)
            || !targets
                .y_m
                .min
                .abs()
                .max(targets.y_m.max.abs())
                .le(&half_extent_m)
        {
            return Err(c.fail(
                "targets",
                "outside the terrain",
                &format!("targets within the terrain square ±{half_extent_m} m"),
            ));
        }
        let flight_max_secs = c.range("flight.max_secs", self.flight.max_secs, 1e-3, 1e5)?;
        let rapier = RapierParams {
            dt_secs: c.range("rapier.dt_secs", self.rapier.dt_secs, 1e-5, 0.1)?,
            substeps: if (1..=64).contains(&self.rapier.substeps) {
                self.rapier.substeps
            } else {
                return Err(c.fail(
                    "rapier.substeps",
                    self.rapier.substeps,
                    "an integer in [1, 64]",
                ));
            },
        };
        // A flight that runs to its time limit in rapier takes max_secs / dt_secs steps of
        // `substeps` each (and a recorded one keeps every step): bounded so one shot costs at
        // most about half a minute of one core (~3 µs a substep).
        let substeps_a_flight = flight_max_secs / rapier.dt_secs * rapier.substeps as f64;
        if substeps_a_flight > MAX_SUBSTEPS_A_FLIGHT {
            return Err(c.fail(
                "rapier.dt_secs",
                rapier.dt_secs,
                &format!(
                    "with flight.max_secs = {} and rapier.substeps = {}, at most {} rapier substeps a flight (max_secs / dt_secs × substeps): dt_secs >= {}",
                    crate::task::compact(flight_max_secs),
                    rapier.substeps,
                    crate::task::compact(MAX_SUBSTEPS_A_FLIGHT),
                    crate::task::compact(
                        flight_max_secs * rapier.substeps as f64 / MAX_SUBSTEPS_A_FLIGHT
                    ),
                ),
            ));
        }
        let (hills, drawn_from) = match &self.hills {
            HillsSpec::Random(generator) => {
                self.check_generator(&c, generator)?;
                let drawn = DrawnFrom {
                    generator: self.name.clone(),
                    seed,
                };
                (generator.draw(seed), Some(drawn))
            }
            HillsSpec::Fixed { hill } => {
                for (k, h) in hill.iter().enumerate() {
                    c.finite(&format!("hills.hill[{k}].x_m"), h.x_m)?;
                    c.finite(&format!("hills.hill[{k}].y_m"), h.y_m)?;
                    c.range(
                        &format!("hills.hill[{k}].height_m"),
                        h.height_m,
                        -100.0,
                        100.0,
                    )?;
                    c.range(
                        &format!("hills.hill[{k}].spread_m2"),
                        h.spread_m2,
                        1e-3,
                        1e6,
                    )?;
                }
                if hill.len() > 10_000 {
                    return Err(c.fail("hills.hill", hill.len(), "at most 10000 hills"));
                }
                (hill.clone(), self.drawn_from.clone())
            }
        };
        let environment = match self.environment {
            None => None,
            Some(super::Environment::SpeedFactor { range }) => {
                let range = c.interval_within("environment.range", range, 1e-3, 10.0)?;
                Some(super::Environment::SpeedFactor { range })
            }
        };
        // What is flown, not only what is commanded, must stay within what the backends fly: the
        // fastest launch, its noise at 6 sd and the environment's largest speed factor.
        let factor = match environment {
            Some(super::Environment::SpeedFactor { range }) => range.max,
            None => 1.0,
        };
        let fastest = (launch.speed_mps.max + 6.0 * noise.speed_sd_mps) * factor;
        if fastest > MAX_SPEED_MPS {
            return Err(c.fail(
                "launch.speed_mps",
                launch.speed_mps.max,
                &format!(
                    "a maximum whose fastest flown launch, (max + 6 noise.speed_sd_mps) × the environment's largest speed factor, is at most {MAX_SPEED_MPS} m/s (here {})",
                    crate::task::compact(fastest)
                ),
            ));
        }
        Ok(World {
            environment,
            name: self.name.clone(),
            description: self.description.clone(),
            gravity_mps2,
            launch,
            targets,
            noise,
            reward,
            ball_radius_m,
            flight_max_secs,
            rapier,
            terrain: Terrain::new(hills, half_extent_m, cell_m),
            drawn_from,
        })
    }

    fn check_generator(&self, c: &Checker<'_>, generator: &RandomHills) -> Result<(), WorldError> {
        if generator.count > 10_000 {
            return Err(c.fail("hills.count", generator.count, "an integer in [0, 10000]"));
        }
        c.finite("hills.azimuth_step_deg", generator.azimuth_step_deg)?;
        c.interval_within("hills.distance_m", generator.distance_m, 0.0, 1e4)?;
        c.interval_within("hills.height_m", generator.height_m, -100.0, 100.0)?;
        c.interval_within("hills.spread_m2", generator.spread_m2, 1e-3, 1e6)?;
        Ok(())
    }
}

/// rapier's integration settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RapierParams {
    /// Step length, seconds (default 1/60, rapier's own default). The impact error it causes is
    /// sub-millimetre once the integrator bias is corrected; the heightfield dominates.
    pub dt_secs: f64,
    /// Solver substeps per step (default 1: the free ball has no constraints, and more substeps
    /// only add f32 round-off).
    pub substeps: usize,
}

impl Default for RapierParams {
    fn default() -> Self {
        Self {
            dt_secs: 1.0 / 60.0,
            substeps: 1,
        }
    }
}
