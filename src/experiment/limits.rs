//! The ranges the command line and experiment files accept, in one place: both check a value
//! against the same [`Limit`] and name it the way their user wrote it.

/// An inclusive range of a count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limit {
    /// Smallest allowed.
    pub min: u64,
    /// Largest allowed.
    pub max: u64,
}

/// A value outside its [`Limit`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{name} {value} is out of range: allowed {min} to {max}")]
pub struct OutOfRange {
    /// How the user wrote it (`--episodes`, `episodes =`).
    pub name: String,
    /// The value given.
    pub value: u64,
    /// Smallest allowed.
    pub min: u64,
    /// Largest allowed.
    pub max: u64,
}

impl Limit {
    /// The same limit from `min`.
    pub const fn with_min(self, min: u64) -> Limit {
        Limit { min, ..self }
    }

    /// `value` if it is within the limit; otherwise an error naming it as `name`.
    pub fn check<T: Copy + TryInto<u64>>(&self, name: &str, value: T) -> Result<T, OutOfRange> {
        let v = value.try_into().unwrap_or(u64::MAX);
        if (self.min..=self.max).contains(&v) {
            Ok(value)
        } else {
            Err(OutOfRange {
                name: name.to_string(),
                value: v,
                min: self.min,
                max: self.max,
            })
        }
    }
}

/// Episodes of one main run (the 9 initial ones included).
pub const RUN_EPISODES: Limit = Limit {
    min: 1,
    max: 100_000,
};

/// Episodes per run of an experiment (at least one checkpoint of the protocol).
pub const EXPERIMENT_EPISODES: Limit = Limit {
    min: 10,
    max: 100_000,
};

/// Worlds of an experiment.
pub const WORLDS: Limit = Limit {
    min: 1,
    max: 10_000,
};

/// Repeats per (arm, world, point) of an experiment.
pub const REPEATS: Limit = Limit { min: 1, max: 1000 };

/// Runs of one experiment (worlds × sweep points × repeats × arms): each leaves a result file of a
/// few hundred kB at the paper's length.
pub const RUNS: Limit = Limit {
    min: 1,
    max: 1_000_000,
};

/// Worker threads of an experiment.
pub const THREADS: Limit = Limit { min: 1, max: 1024 };

/// Episodes between posterior images of a recording (0: none).
pub const POSTERIOR_EVERY: Limit = Limit {
    min: 0,
    max: 100_000,
};

/// Launches of `fcps parity`.
pub const PARITY_LAUNCHES: Limit = Limit {
    min: 1,
    max: 10_000_000,
};

#[cfg(test)]
mod tests {
    use super::{EXPERIMENT_EPISODES, RUN_EPISODES};

    #[test]
    fn messages_name_the_value_and_the_range() {
        assert_eq!(RUN_EPISODES.check("--episodes", 5usize), Ok(5));
        let e = EXPERIMENT_EPISODES.check("episodes =", 5usize);
        assert_eq!(
            e.map_err(|e| e.to_string()),
            Err("episodes = 5 is out of range: allowed 10 to 100000".into())
        );
        assert!(RUN_EPISODES.check("--episodes", 0usize).is_err());
        assert!(RUN_EPISODES.check("--episodes", 100_001usize).is_err());
    }
}
