//! A method as the registry knows it: its id, what it chooses, how it is built ([`MethodEntry`]),
//! and the `learner.*` parameters a sweep may replace ([`LearnerOverrides`]). Each learner file
//! declares its own entry; [`super::registry`] lists them.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::acquisition::AcquisitionSpec;
use super::outcome::frame::ImpactFrame;
use super::{Learner, LearnerError, Settings};
use crate::gp::{GpSpec, Hyperparameters};
use crate::world::World;

/// A method's name as written in flags, file names and result files (e.g. `fcps`).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct MethodId(String);

impl MethodId {
    /// The id of a registered method's name.
    pub fn new(name: &str) -> Self {
        Self(name.to_string())
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for MethodId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// What part of a training episode's context a method chooses itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Chooses {
    /// Nothing: it trains in the drawn context (passive).
    Nothing,
    /// The environment-type part (active FCPS-BO: the target is irrelevant when rewards are
    /// re-scored).
    Environment,
    /// The whole context, target and environment (ACES).
    Context,
}

/// What a method's constructor gets.
pub struct Setup<'a> {
    /// The settings to build.
    pub settings: Settings,
    /// The world (launch box, target square, reward, environment); never its hills.
    pub world: &'a World,
    /// Sweep-point replacements of learner parameters.
    pub overrides: &'a LearnerOverrides,
}

/// One method.
#[derive(Debug, Clone, Copy)]
pub struct MethodEntry {
    /// Name in flags and files: lower case letters, digits and `-`.
    pub name: &'static str,
    /// One line for help texts.
    pub about: &'static str,
    /// The settings it supports (at least one).
    pub settings: &'static [Settings],
    /// The settings used when none is asked for (one of `settings`).
    pub default_settings: Settings,
    /// The method the report compares it with (paired per world, same settings), if any.
    pub baseline: Option<&'static str>,
    /// What it chooses of its training contexts.
    pub chooses: Chooses,
    /// A fresh learner.
    pub build: fn(&Setup<'_>) -> Result<Box<dyn Learner>, LearnerError>,
    /// Its peak resident memory beyond [`crate::experiment::limits::RUN_BASE_BYTES`], bytes per
    /// n² at n episodes, under the settings that take the most: what the episode limits check
    /// before a run starts (measured, README "Memory").
    pub bytes_per_point2: f64,
    /// The `learner.*` parameters of its own it takes beyond the common [`LEARNER_PARAMS`]
    /// (e.g. `frame`); any other method refuses them.
    pub own_params: &'static [&'static str],
}

/// Learner settings a sweep may replace (`learner.kappa`, `learner.noise_sd`, `learner.signal_sd`,
/// `learner.length_scale_scale` — a factor on every length scale — and the outcome model's
/// `learner.frame`, `"azimuth"` or `"world"`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LearnerOverrides {
    /// UCB κ.
    pub kappa: Option<f64>,
    /// GP noise sd.
    pub noise_sd: Option<f64>,
    /// GP signal sd.
    pub signal_sd: Option<f64>,
    /// Factor on every length scale.
    pub length_scale_scale: Option<f64>,
    /// The coordinates the outcome model holds the impact point in.
    pub frame: Option<ImpactFrame>,
}

/// The learner parameters a sweep accepts for every method.
pub const LEARNER_PARAMS: [&str; 4] = ["kappa", "noise_sd", "signal_sd", "length_scale_scale"];

/// Every method's own parameters, as the unknown-parameter error lists them.
const OWN_PARAMS: &str = "frame (outcome)";

/// A `learner.*` sweep parameter that is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OverrideError {
    /// Not a finite number > 0.
    #[error("`{key}` = {value}: allowed a finite number > 0")]
    NotPositive {
        /// The parameter.
        key: String,
        /// Its value as written.
        value: String,
    },
    /// No such parameter.
    #[error("unknown learner parameter `{key}`; allowed: learner.{}, learner.{OWN_PARAMS}", LEARNER_PARAMS.join(", learner."))]
    Unknown {
        /// The parameter.
        key: String,
    },
    /// `learner.frame` not one of its names.
    #[error("`learner.frame` = {value}: allowed \"azimuth\" or \"world\"")]
    NotFrame {
        /// Its value as written.
        value: String,
    },
    /// A method's own parameter given for a method that does not take it.
    #[error("`learner.{key}` applies to {owners} only, not to method `{method}`")]
    NotFor {
        /// The parameter.
        key: &'static str,
        /// The method that does not take it.
        method: String,
        /// The methods that do.
        owners: &'static str,
    },
}

impl LearnerOverrides {
    /// From the `learner.*` entries of a sweep point; an unknown name or a value that is not a
    /// finite positive number is an error naming it.
    pub fn from_overrides(o: &BTreeMap<String, toml::Value>) -> Result<Self, OverrideError> {
        let mut out = Self::default();
        for (k, v) in o {
            let Some(name) = k.strip_prefix("learner.") else {
                continue;
            };
            if name == "frame" {
                out.frame = Some(match v.as_str() {
                    Some("azimuth") => ImpactFrame::Azimuth,
                    Some("world") => ImpactFrame::World,
                    _ => {
                        return Err(OverrideError::NotFrame {
                            value: v.to_string(),
                        });
                    }
                });
                continue;
            }
            let x = v
                .as_float()
                .or_else(|| v.as_integer().map(|i| i as f64))
                .filter(|x| x.is_finite() && *x > 0.0)
                .ok_or_else(|| OverrideError::NotPositive {
                    key: k.clone(),
                    value: v.to_string(),
                })?;
            match name {
                "kappa" => out.kappa = Some(x),
                "noise_sd" => out.noise_sd = Some(x),
                "signal_sd" => out.signal_sd = Some(x),
                "length_scale_scale" => out.length_scale_scale = Some(x),
                _ => return Err(OverrideError::Unknown { key: k.clone() }),
            }
        }
        Ok(out)
    }

    /// Refuses a parameter that `entry`'s method does not take (its own parameters are
    /// [`MethodEntry::own_params`]).
    pub fn check_for(&self, entry: &MethodEntry) -> Result<(), OverrideError> {
        if self.frame.is_some() && !entry.own_params.contains(&"frame") {
            return Err(OverrideError::NotFor {
                key: "frame",
                method: entry.name.to_string(),
                owners: "the outcome model",
            });
        }
        Ok(())
    }

    /// Replaces the configured values by the overridden ones. A fitted learner's fit moves with
    /// its new starting point: its box and its priors' centres shift by the same factors.
    pub fn apply(
        &self,
        acquisition: &mut AcquisitionSpec,
        gp: &mut GpSpec,
        hyper: &mut Hyperparameters,
    ) {
        let before = crate::gp::fit::spec_log_params(gp);
        if let Some(k) = self.kappa {
            acquisition.set_kappa(k);
        }
        if let Some(n) = self.noise_sd {
            gp.noise_sd = n;
        }
        if let Some(sd) = self.signal_sd {
            gp.kernel.signal_sd = sd;
        }
        if let Some(f) = self.length_scale_scale {
            for l in &mut gp.kernel.length_scales {
                *l *= f;
            }
        }
        if let Hyperparameters::Fit { fit, .. } = hyper {
            let after = crate::gp::fit::spec_log_params(gp);
            let delta: Vec<f64> = after.iter().zip(&before).map(|(a, b)| a - b).collect();
            fit.shift(&delta);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learner::fcps::FcpsConfig;

    /// `learner.frame` takes the outcome model's two frames by name, nothing else, and only the
    /// outcome model takes it.
    #[test]
    fn the_frame_is_the_outcome_models_own() {
        let parse = |v: toml::Value| {
            LearnerOverrides::from_overrides(&BTreeMap::from([("learner.frame".to_string(), v)]))
        };
        let s = |t: &str| toml::Value::String(t.to_string());
        assert_eq!(
            parse(s("world")).map(|o| o.frame),
            Ok(Some(ImpactFrame::World))
        );
        let azimuth = parse(s("azimuth")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(azimuth.frame, Some(ImpactFrame::Azimuth));
        for bad in [s("polar"), s("World"), toml::Value::Integer(1)] {
            assert!(matches!(parse(bad), Err(OverrideError::NotFrame { .. })));
        }
        assert_eq!(azimuth.check_for(&crate::learner::outcome::ENTRY), Ok(()));
        for e in [crate::learner::fcps::ENTRY, crate::learner::bocps::ENTRY] {
            assert!(matches!(
                azimuth.check_for(&e),
                Err(OverrideError::NotFor { key: "frame", .. })
            ));
            assert_eq!(LearnerOverrides::default().check_for(&e), Ok(()));
        }
    }

    /// A sweep's new starting point carries the tuned fit's box and priors with it (they once
    /// stayed at the authors' values while only the start moved).
    #[test]
    fn overrides_move_the_fit_with_the_start() {
        let mut c = FcpsConfig::new(Settings::Tuned, &[]);
        let Hyperparameters::Fit { fit: before, .. } = c.hyper.clone() else {
            panic!("tuned fits");
        };
        let o = LearnerOverrides {
            length_scale_scale: Some(2.0),
            noise_sd: Some(0.1),
            ..Default::default()
        };
        o.apply(&mut c.acquisition, &mut c.gp, &mut c.hyper);
        let Hyperparameters::Fit { fit: after, .. } = &c.hyper else {
            panic!("tuned fits");
        };
        let n = before.log_bounds.len();
        let noise_shift = (0.1_f64 / 0.0548).ln();
        for k in 0..n {
            let shift = match k {
                k if k == n - 1 => noise_shift,
                k if k < n - 2 => 2.0_f64.ln(),
                _ => 0.0, // the signal sd
            };
            let (b, a) = (&before, after);
            assert!(
                (a.log_bounds[k][0] - b.log_bounds[k][0] - shift).abs() < 1e-12,
                "{k}"
            );
            assert!(
                (a.log_bounds[k][1] - b.log_bounds[k][1] - shift).abs() < 1e-12,
                "{k}"
            );
            let (pb, pa) = (
                b.priors[k].unwrap_or_else(|| panic!("prior")),
                a.priors[k].unwrap_or_else(|| panic!("prior")),
            );
            assert!((pa.mu - pb.mu - shift).abs() < 1e-12, "{k}");
            assert!((pa.sd - pb.sd).abs() < 1e-15);
        }
    }
}
