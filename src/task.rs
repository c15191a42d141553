//! The task the learner faces: launch parameters and their bounds, the two kinds of context, and the
//! reward as a pure function of (target, impact point, commanded launch).
//!
//! Fed by the world file (bounds, weights); feeds the simulator (a [`Launch`] to fly) and, later,
//! the learners (which see contexts and rewards, never the hills). The reward is kept apart from the
//! simulator, as the authors keep `r_func` apart from `sim_func`: a stored impact point can be
//! re-scored for any target without flying again.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// The launch parameters θ: what the cannon is commanded to do (or, after noise, what it did).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Launch {
    /// Vertical angle above the horizontal plane, radians.
    pub elevation_rad: f64,
    /// Horizontal orientation, radians, counter-clockwise from the world +x axis (periodic, 2π).
    pub azimuth_rad: f64,
    /// Muzzle speed, metres per second.
    pub speed_mps: f64,
}

impl Launch {
    /// The launch velocity in the world frame (Z up), m/s.
    pub fn velocity_in_world(&self) -> [f64; 3] {
        let (se, ce) = self.elevation_rad.sin_cos();
        let (sa, ca) = self.azimuth_rad.sin_cos();
        [
            self.speed_mps * ce * ca,
            self.speed_mps * ce * sa,
            self.speed_mps * se,
        ]
    }

    /// True when every field is a finite number.
    pub fn is_finite(&self) -> bool {
        self.elevation_rad.is_finite() && self.azimuth_rad.is_finite() && self.speed_mps.is_finite()
    }
}

/// Gaussian launch noise, standard deviation per parameter (0 = none).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchNoise {
    /// Elevation noise sd, radians (paper: 1° = 0.01745).
    pub elevation_sd_rad: f64,
    /// Azimuth noise sd, radians (paper: 0).
    #[serde(default)]
    pub azimuth_sd_rad: f64,
    /// Speed noise sd, m/s (paper: 0).
    #[serde(default)]
    pub speed_sd_mps: f64,
}

impl LaunchNoise {
    /// No noise (evaluation shots).
    pub const NONE: LaunchNoise = LaunchNoise {
        elevation_sd_rad: 0.0,
        azimuth_sd_rad: 0.0,
        speed_sd_mps: 0.0,
    };

    /// The launch that actually happens when `commanded` is asked for. Always draws three standard
    /// normals (elevation, azimuth, speed, in that order) so a stream stays aligned whatever the sds;
    /// the realised launch is not clamped to the bounds (noise is physical).
    pub fn realise<R: Rng + ?Sized>(&self, commanded: &Launch, rng: &mut R) -> Launch {
        let mut z = || -> f64 { StandardNormal.sample(rng) };
        let (ze, za, zv) = (z(), z(), z());
        Launch {
            elevation_rad: commanded.elevation_rad + self.elevation_sd_rad * ze,
            azimuth_rad: commanded.azimuth_rad + self.azimuth_sd_rad * za,
            speed_mps: commanded.speed_mps + self.speed_sd_mps * zv,
        }
    }
}

/// A target-type context s^t: where the ball should land, on the ground (x, y) in metres.
///
/// It changes only how a shot is scored, never what happens — the fact FCPS exploits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TargetContext {
    /// Target x in the world frame, metres.
    pub x_m: f64,
    /// Target y in the world frame, metres.
    pub y_m: f64,
}

/// An environment-type context s^e: something that changes what happens (wind, initial state).
///
/// The paper's cannon has none (an empty vector); the type exists so that learners keep the two
/// kinds apart and a world with, say, wind can be added without changing them.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EnvContext(pub Vec<f64>);

/// The full context of one episode: where to land (target-type) and what the world is like
/// (environment-type; empty for the paper's cannon).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Context {
    /// Target-type context.
    pub target: TargetContext,
    /// Environment-type context.
    pub env: EnvContext,
}

/// A closed interval `[min, max]`, in the unit its field name states.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Vec<f64>", into = "[f64; 2]")]
pub struct Interval {
    /// Lower end.
    pub min: f64,
    /// Upper end.
    pub max: f64,
}

/// An interval written with other than two values.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("expected an interval [min, max] of 2 numbers, got {got} value(s)")]
pub struct IntervalLength {
    /// How many values were given.
    pub got: usize,
}

impl TryFrom<Vec<f64>> for Interval {
    type Error = IntervalLength;
    fn try_from(v: Vec<f64>) -> Result<Self, IntervalLength> {
        match v.as_slice() {
            &[min, max] => Ok(Self { min, max }),
            _ => Err(IntervalLength { got: v.len() }),
        }
    }
}

impl From<[f64; 2]> for Interval {
    fn from([min, max]: [f64; 2]) -> Self {
        Self { min, max }
    }
}

impl From<Interval> for [f64; 2] {
    fn from(i: Interval) -> Self {
        [i.min, i.max]
    }
}

impl Interval {
    /// True when `min <= x <= max` (false for NaN).
    pub fn contains(&self, x: f64) -> bool {
        x >= self.min && x <= self.max
    }

    /// `max - min`.
    pub fn width(&self) -> f64 {
        self.max - self.min
    }
}

/// The box θ lives in. The azimuth is periodic: its interval is one turn, `[0, 2π)` in the paper.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchBounds {
    /// Elevation bounds, radians (paper: [0.01, π/2 − 0.2]).
    pub elevation_rad: Interval,
    /// Azimuth bounds, radians (paper: [0, 2π]).
    pub azimuth_rad: Interval,
    /// Speed bounds, m/s (paper: [0.1, 5]).
    pub speed_mps: Interval,
}

/// Which launch parameter an error or a noise setting speaks of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LaunchField {
    /// `elevation_rad`.
    Elevation,
    /// `azimuth_rad`.
    Azimuth,
    /// `speed_mps`.
    Speed,
}

impl LaunchField {
    /// The field's name as it is written in files and flags.
    pub fn name(self) -> &'static str {
        match self {
            LaunchField::Elevation => "elevation_rad",
            LaunchField::Azimuth => "azimuth_rad",
            LaunchField::Speed => "speed_mps",
        }
    }
}

/// `x` for a message: as Rust writes it, or in scientific notation when that would take more than
/// 16 characters (`1e300`, not 301 digits).
pub fn compact(x: f64) -> String {
    let plain = x.to_string();
    if plain.len() > 16 && x.is_finite() {
        format!("{x:e}")
    } else {
        plain
    }
}

/// A commanded launch outside its bounds (or not a number).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("launch {field} = {value} is outside the allowed range [{min}, {max}]", field = .field.name(), value = compact(*.value))]
pub struct LaunchOutOfBounds {
    /// Which parameter.
    pub field: LaunchField,
    /// The value given.
    pub value: f64,
    /// Lower bound allowed.
    pub min: f64,
    /// Upper bound allowed.
    pub max: f64,
}

impl LaunchBounds {
    /// Checks a commanded launch against the box (NaN is always outside).
    pub fn check(&self, launch: &Launch) -> Result<(), LaunchOutOfBounds> {
        let fields = [
            (
                LaunchField::Elevation,
                launch.elevation_rad,
                self.elevation_rad,
            ),
            (LaunchField::Azimuth, launch.azimuth_rad, self.azimuth_rad),
            (LaunchField::Speed, launch.speed_mps, self.speed_mps),
        ];
        for (field, value, iv) in fields {
            if !iv.contains(value) {
                return Err(LaunchOutOfBounds {
                    field,
                    value,
                    min: iv.min,
                    max: iv.max,
                });
            }
        }
        Ok(())
    }
}

/// The reward's weights: R = −scale·[distance_sq·‖hit − target‖² + speed·v + elevation_sq·θ_elev²].
///
/// The authors' values are scale 0.05, distance_sq 1, speed 0.1, elevation_sq 3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardWeights {
    /// Overall factor (authors: 0.05). Must be > 0.
    pub scale: f64,
    /// Weight of the squared miss distance, per m² (authors: 1).
    pub distance_sq: f64,
    /// Weight of the commanded speed, per m/s (authors: 0.1; linear in v).
    pub speed: f64,
    /// Weight of the squared commanded elevation, per rad² (authors: 3).
    pub elevation_sq: f64,
}

impl RewardWeights {
    /// The authors' weights.
    pub const AUTHORS: RewardWeights = RewardWeights {
        scale: 0.05,
        distance_sq: 1.0,
        speed: 0.1,
        elevation_sq: 3.0,
    };

    /// The reward of landing at `impact_xy` when aiming at `target` with the *commanded* launch.
    ///
    /// Higher is better; the best possible value is 0 only for a zero-speed, zero-elevation shot that
    /// lands on the target. The commanded (not the realised) launch enters the penalties, so a stored
    /// shot re-scored for another target gives exactly what the same shot would have scored there.
    pub fn reward(&self, target: &TargetContext, impact_xy: [f64; 2], commanded: &Launch) -> f64 {
        let dx = impact_xy[0] - target.x_m;
        let dy = impact_xy[1] - target.y_m;
        self.of_squared_miss(dx * dx + dy * dy, commanded)
    }

    /// The reward of a squared miss distance (m²) with the commanded launch.
    fn of_squared_miss(&self, miss2: f64, commanded: &Launch) -> f64 {
        -self.scale
            * (self.distance_sq * miss2
                + self.speed * commanded.speed_mps
                + self.elevation_sq * commanded.elevation_rad * commanded.elevation_rad)
    }

    /// An upper bound on [`Self::reward`] for `commanded` over every impact at least `miss_m` from
    /// the target: the same expression with `miss_m²` for the squared distance. Floating-point
    /// rounding is monotone and the weights are checked non-negative (the scale positive), so the
    /// computed reward of an impact whose computed squared distance is at least `miss_m²` is no
    /// more than this.
    pub fn reward_bound(&self, miss_m: f64, commanded: &Launch) -> f64 {
        self.of_squared_miss(miss_m * miss_m, commanded)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER: LaunchBounds = LaunchBounds {
        elevation_rad: Interval {
            min: 0.01,
            max: 1.3708,
        },
        azimuth_rad: Interval {
            min: 0.0,
            max: std::f64::consts::TAU,
        },
        speed_mps: Interval { min: 0.1, max: 5.0 },
    };

    #[test]
    fn reward_matches_the_authors_formula() {
        let launch = Launch {
            elevation_rad: 0.5,
            azimuth_rad: 1.0,
            speed_mps: 3.0,
        };
        let target = TargetContext {
            x_m: 1.0,
            y_m: -2.0,
        };
        let r = RewardWeights::AUTHORS.reward(&target, [4.0, 2.0], &launch);
        let expected = -0.05 * (9.0 + 16.0 + 0.1 * 3.0 + 3.0 * 0.25);
        assert!((r - expected).abs() < 1e-12, "{r} vs {expected}");
    }

    #[test]
    fn bounds_reject_nan_and_name_the_field() {
        let nan = Launch {
            elevation_rad: 0.5,
            azimuth_rad: 1.0,
            speed_mps: f64::NAN,
        };
        let err = PAPER.check(&nan).unwrap_err();
        assert_eq!(err.field, LaunchField::Speed);
        assert!(err.to_string().contains("speed_mps"), "{err}");
        let low = Launch {
            elevation_rad: 0.0,
            azimuth_rad: 1.0,
            speed_mps: 1.0,
        };
        assert_eq!(PAPER.check(&low).unwrap_err().field, LaunchField::Elevation);
        let ok = Launch {
            elevation_rad: 0.7,
            azimuth_rad: 6.0,
            speed_mps: 5.0,
        };
        assert!(PAPER.check(&ok).is_ok());
    }
}
