//! The registry of methods: one entry per learner, and everything that lists methods reads it —
//! `--method` and `--settings`, the experiment's arms and presets, the report's paired comparisons.
//!
//! Adding a method takes one file and one line: the learner in `src/learner/NAME.rs` with its
//! `pub const ENTRY: MethodEntry` ([`super::method`]: name, settings, the baseline the report pairs it with, whether it
//! chooses contexts, how to build it), and that entry in [`BUILTIN`]. A program (or a test) can
//! also register a method of its own on a [`Registry`] value: [`Registry::with`].

use super::method::{LearnerOverrides, MethodEntry, MethodId, Setup};
use super::{Learner, LearnerError, Settings};
use crate::world::World;

/// The methods this build ships, in the order arms are listed and run.
pub const BUILTIN: [MethodEntry; 5] = [
    super::fcps::ENTRY,
    super::bocps::ENTRY,
    super::outcome::ENTRY,
    super::fcps_active::ENTRY,
    super::aces::ENTRY,
];

/// Why a method or an arm was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistryError {
    /// No method of this name.
    #[error("unknown method `{name}`; allowed: {known}")]
    UnknownMethod {
        /// Asked for.
        name: String,
        /// The registered ones, comma-separated.
        known: String,
    },
    /// The method does not support these settings.
    #[error("method `{method}` has no `{settings}` settings; allowed: {supported}")]
    UnsupportedSettings {
        /// The method.
        method: String,
        /// Asked for.
        settings: String,
        /// Its settings, comma-separated.
        supported: String,
    },
    /// An arm is not `method:settings` of a registered method.
    #[error("unknown arm `{name}`; allowed: {known}")]
    UnknownArm {
        /// Asked for.
        name: String,
        /// Every arm, comma-separated.
        known: String,
    },
    /// An arm named twice in one list.
    #[error("arm `{0}` is listed twice; each arm runs once per world (--repeats runs it again)")]
    RepeatedArm(String),
    /// An entry that cannot be registered.
    #[error("method `{name}` cannot be registered: {why}")]
    BadEntry {
        /// Its name.
        name: String,
        /// What is wrong.
        why: &'static str,
    },
    /// The learner could not be built.
    #[error(transparent)]
    Learner(#[from] LearnerError),
    /// A `learner.*` parameter the method does not take.
    #[error(transparent)]
    Override(#[from] super::method::OverrideError),
}

/// The methods a program knows.
#[derive(Debug, Clone)]
pub struct Registry {
    entries: Vec<MethodEntry>,
}

impl Default for Registry {
    fn default() -> Self {
        Self::builtin()
    }
}

impl Registry {
    /// The methods this build ships ([`BUILTIN`]).
    pub fn builtin() -> Self {
        Self {
            entries: BUILTIN.to_vec(),
        }
    }

    /// This registry and one more method (listed last). Refused: a taken or malformed name, no
    /// settings, a default outside them, a baseline that is not registered, a memory figure that
    /// is not a finite number > 0.
    pub fn with(mut self, entry: MethodEntry) -> Result<Self, RegistryError> {
        let bad = |why| RegistryError::BadEntry {
            name: entry.name.to_string(),
            why,
        };
        let name_ok = !entry.name.is_empty()
            && entry
                .name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-');
        if !name_ok {
            return Err(bad("a name is lower case letters, digits and `-`"));
        }
        if self.entries.iter().any(|e| e.name == entry.name) {
            return Err(bad("the name is taken"));
        }
        if !entry.settings.contains(&entry.default_settings) {
            return Err(bad("its default settings are not among its settings"));
        }
        if let Some(b) = entry.baseline
            && !self.entries.iter().any(|e| e.name == b)
        {
            return Err(bad("its baseline is not registered"));
        }
        if !(entry.bytes_per_point2.is_finite() && entry.bytes_per_point2 > 0.0) {
            return Err(bad("its memory per n² is not a finite number > 0"));
        }
        self.entries.push(entry);
        Ok(self)
    }

    /// Every entry, in order.
    pub fn entries(&self) -> &[MethodEntry] {
        &self.entries
    }

    /// The entry named `name`.
    pub fn get(&self, name: &str) -> Result<&MethodEntry, RegistryError> {
        self.entries
            .iter()
            .find(|e| e.name == name)
            .ok_or_else(|| RegistryError::UnknownMethod {
                name: name.to_string(),
                known: self.names().join(", "),
            })
    }

    /// Every method's name, in order.
    pub fn names(&self) -> Vec<&'static str> {
        self.entries.iter().map(|e| e.name).collect()
    }

    /// `settings` checked against what `method` supports (`None`: its default).
    pub fn settings_for(
        &self,
        method: &str,
        settings: Option<Settings>,
    ) -> Result<Settings, RegistryError> {
        let e = self.get(method)?;
        let s = settings.unwrap_or(e.default_settings);
        if e.settings.contains(&s) {
            Ok(s)
        } else {
            Err(RegistryError::UnsupportedSettings {
                method: method.to_string(),
                settings: s.name().to_string(),
                supported: e
                    .settings
                    .iter()
                    .map(|s| s.name())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
        }
    }

    /// Every (method, settings) it supports: the arms an experiment runs by default, in order.
    pub fn arms(&self) -> Vec<(MethodId, Settings)> {
        self.entries
            .iter()
            .flat_map(|e| e.settings.iter().map(|s| (MethodId::new(e.name), *s)))
            .collect()
    }

    /// The arm named `method:settings`.
    pub fn arm(&self, label: &str) -> Result<(MethodId, Settings), RegistryError> {
        let label = label.trim();
        self.arms()
            .into_iter()
            .find(|(m, s)| format!("{m}:{}", s.name()) == label)
            .ok_or_else(|| RegistryError::UnknownArm {
                name: label.to_string(),
                known: self
                    .arms()
                    .iter()
                    .map(|(m, s)| format!("{m}:{}", s.name()))
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// A fresh learner of `method` under `settings` for `world`.
    pub fn build(
        &self,
        method: &str,
        settings: Settings,
        world: &World,
        overrides: &LearnerOverrides,
    ) -> Result<Box<dyn Learner>, RegistryError> {
        let settings = self.settings_for(method, Some(settings))?;
        let e = self.get(method)?;
        overrides.check_for(e)?;
        Ok((e.build)(&Setup {
            settings,
            world,
            overrides,
        })?)
    }

    /// True when the report compares arm `a` with arm `b`: `a`'s method against its baseline
    /// under the same settings, or one method's settings against their baseline (tuned against
    /// the authors').
    pub fn paired(&self, a: (&str, Settings), b: (&str, Settings)) -> bool {
        let against_baseline = a.1 == b.1 && self.get(a.0).is_ok_and(|e| e.baseline == Some(b.0));
        let against_settings = a.0 == b.0 && a.1.baseline() == Some(b.1);
        against_baseline || against_settings
    }
}

#[cfg(test)]
mod tests {
    use super::{Registry, RegistryError};
    use crate::learner::Settings;

    #[test]
    fn builtin_arms_and_pairs() {
        let r = Registry::builtin();
        let labels: Vec<String> = r
            .arms()
            .iter()
            .map(|(m, s)| format!("{m}:{}", s.name()))
            .collect();
        assert_eq!(
            labels,
            [
                "fcps:authors",
                "fcps:tuned",
                "bocps:authors",
                "bocps:tuned",
                "outcome:tuned",
                "outcome:fixed",
                "fcps-active:authors",
                "fcps-active:tuned",
                "aces:authors",
                "aces:tuned"
            ]
        );
        assert!(r.paired(
            ("fcps-active", Settings::Authors),
            ("fcps", Settings::Authors)
        ));
        assert!(r.paired(("aces", Settings::Tuned), ("bocps", Settings::Tuned)));
        assert!(!r.paired(("aces", Settings::Tuned), ("fcps", Settings::Tuned)));
        assert!(r.paired(("outcome", Settings::Tuned), ("fcps", Settings::Tuned)));
        assert!(r.paired(("outcome", Settings::Fixed), ("outcome", Settings::Tuned)));
        assert!(!r.paired(("outcome", Settings::Fixed), ("fcps", Settings::Tuned)));
        assert!(matches!(
            r.settings_for("outcome", Some(Settings::Authors)),
            Err(RegistryError::UnsupportedSettings { supported, .. }) if supported == "tuned, fixed"
        ));
        assert!(r.paired(("fcps", Settings::Tuned), ("bocps", Settings::Tuned)));
        assert!(!r.paired(("fcps", Settings::Tuned), ("bocps", Settings::Authors)));
        assert!(r.paired(("bocps", Settings::Tuned), ("bocps", Settings::Authors)));
        assert!(!r.paired(("bocps", Settings::Authors), ("fcps", Settings::Authors)));
        assert!(matches!(
            r.arm("fcps:fast"),
            Err(RegistryError::UnknownArm { known, .. }) if known.contains("bocps:tuned")
        ));
    }

    #[test]
    fn bad_entries_are_refused() {
        let r = Registry::builtin();
        let mut e = crate::learner::fcps::ENTRY;
        assert!(r.clone().with(e).is_err(), "a taken name");
        e.name = "Bad Name";
        assert!(r.clone().with(e).is_err());
        e.name = "new";
        e.baseline = Some("nothing");
        assert!(r.clone().with(e).is_err());
        e.baseline = None;
        e.settings = &[Settings::Tuned];
        assert!(r.clone().with(e).is_err(), "default outside its settings");
        e.default_settings = Settings::Tuned;
        for bytes in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            e.bytes_per_point2 = bytes;
            assert!(r.clone().with(e).is_err(), "memory per n² {bytes}");
        }
        e.bytes_per_point2 = 1.0;
        assert!(r.with(e).is_ok());
    }
}
