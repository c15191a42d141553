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

/// Resident memory of a run beyond its GP matrices (the world, the binary, buffers), bytes: a
/// whole 20-episode run peaked at 9–41 MB (analytic physics without the oracle, rapier with the
/// oracle and the recording), and this leaves room (README, "Memory") — for FCPS-BO's
/// checkpoint kernel columns too (at most 16 MiB a run).
pub const RUN_BASE_BYTES: f64 = 64e6;

/// Peak resident memory of one run of `episodes` episodes, bytes, for a method whose matrices
/// take `bytes_per_point2` · n² at n training points (its registry entry; every method keeps at
/// least the factor L and W = L⁻¹ of an n × n kernel matrix, with spare capacity, and a refit
/// builds more of them for a moment).
pub fn run_memory_bytes(bytes_per_point2: f64, episodes: usize) -> f64 {
    let n = episodes as f64;
    RUN_BASE_BYTES + bytes_per_point2 * n * n
}

/// Largest `--memory-gb`.
pub const MAX_MEMORY_GB: f64 = 1e6;

/// The memory runs may use together, and where that figure comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MemoryBudget {
    /// Given with `--memory-gb`, bytes.
    Given(f64),
    /// What the system reports available (Linux: `MemAvailable` of /proc/meminfo), bytes.
    Available(f64),
    /// Nothing to check against: the system reports no figure.
    Unknown,
}

impl MemoryBudget {
    /// `--memory-gb` if given, else what the system reports available.
    pub fn from_flag(memory_gb: Option<f64>) -> Self {
        match memory_gb {
            Some(gb) => MemoryBudget::Given(gb * 1e9),
            None => std::fs::read_to_string("/proc/meminfo")
                .ok()
                .and_then(|s| mem_available(&s))
                .map_or(MemoryBudget::Unknown, MemoryBudget::Available),
        }
    }

    fn bytes(self) -> Option<f64> {
        match self {
            MemoryBudget::Given(b) | MemoryBudget::Available(b) => Some(b),
            MemoryBudget::Unknown => None,
        }
    }
}

/// `MemAvailable` of a /proc/meminfo text, bytes.
fn mem_available(meminfo: &str) -> Option<f64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut words = line.split_whitespace().skip(1);
    let kb: f64 = words.next()?.parse().ok()?;
    (words.next() == Some("kB") && kb.is_finite()).then_some(kb * 1024.0)
}

/// Runs that would need more memory than the budget, refused before any work.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{episodes} episodes ({given_by}) need about {} per run of {method} (its GP matrices grow as the square of the episodes){}; {}. {}{}",
    gb(*need_each),
    if *at_once > 1 { format!(", {at_once} runs at once: {}", gb(need_each * *at_once as f64)) } else { String::new() },
    match budget {
        MemoryBudget::Given(b) => format!("--memory-gb allows {}", gb(*b)),
        MemoryBudget::Available(b) => format!("this machine has {} available (set another budget with --memory-gb)", gb(*b)),
        MemoryBudget::Unknown => String::new(),
    },
    if *max_episodes >= *min_episodes { format!("Allowed within it: at most {max_episodes} episodes") } else if *min_episodes > 1 { format!("Not one run of {min_episodes} episodes or more fits within it") } else { "Not one run fits within it".to_string() },
    if *at_once > 1 { " (or fewer --threads)" } else { "" }
)]
pub struct TooMuchMemory {
    /// Where the episodes were given (`--episodes`, a file, a preset).
    pub given_by: String,
    /// Episodes per run.
    pub episodes: usize,
    /// The method that needs the most.
    pub method: String,
    /// Bytes per run.
    pub need_each: f64,
    /// Runs in flight at once.
    pub at_once: usize,
    /// The budget.
    pub budget: MemoryBudget,
    /// Most episodes that fit.
    pub max_episodes: usize,
    /// Fewest episodes a run may have here.
    pub min_episodes: usize,
}

/// Bytes as MB below a GB, as GB with one decimal above.
fn gb(bytes: f64) -> String {
    if bytes < 1e9 {
        format!("{:.0} MB", bytes / 1e6)
    } else {
        format!("{:.1} GB", bytes / 1e9)
    }
}

/// Refuses `at_once` runs of `episodes` episodes (given by `source`, at least `limit.min`) of a
/// method that takes `bytes_per_point2` · n² (`method` names it) when together they need more
/// than `budget`.
pub fn check_memory(
    source: &str,
    episodes: usize,
    limit: Limit,
    method: &str,
    bytes_per_point2: f64,
    at_once: usize,
    budget: MemoryBudget,
) -> Result<(), TooMuchMemory> {
    let Some(bytes) = budget.bytes() else {
        return Ok(());
    };
    let at_once = at_once.max(1);
    let need_each = run_memory_bytes(bytes_per_point2, episodes);
    if need_each * at_once as f64 <= bytes {
        return Ok(());
    }
    let per_run = bytes / at_once as f64 - RUN_BASE_BYTES;
    let max_episodes = if per_run > 0.0 {
        (per_run / bytes_per_point2).sqrt().floor() as usize
    } else {
        0
    };
    Err(TooMuchMemory {
        given_by: source.to_string(),
        episodes,
        method: method.to_string(),
        need_each,
        at_once,
        budget,
        max_episodes: max_episodes.min(episodes.saturating_sub(1)),
        min_episodes: limit.min as usize,
    })
}

#[cfg(test)]
mod tests {
    use super::{
        EXPERIMENT_EPISODES, MemoryBudget, RUN_EPISODES, check_memory, mem_available,
        run_memory_bytes,
    };

    #[test]
    fn memory_is_checked_against_the_budget_for_the_runs_at_once() {
        // 10,000 episodes at 100 B per point²: 10 GB + the fixed part.
        let need = run_memory_bytes(100.0, 10_000);
        assert!((need - 1.0064e10).abs() < 1.0, "{need}");
        let fits = MemoryBudget::Given(need);
        assert_eq!(
            check_memory("--episodes", 10_000, RUN_EPISODES, "m", 100.0, 1, fits),
            Ok(())
        );
        let e = check_memory("--episodes", 10_000, RUN_EPISODES, "m", 100.0, 2, fits).unwrap_err();
        // Half the budget each: (need/2 − base)/100 = 4.968e7 → √ = 7,048 episodes.
        assert_eq!(e.max_episodes, 7048);
        assert!(run_memory_bytes(100.0, 7048) * 2.0 <= need);
        assert!(run_memory_bytes(100.0, 7049) * 2.0 > need);
        assert_eq!(
            e.to_string(),
            "10000 episodes (--episodes) need about 10.1 GB per run of m (its GP matrices grow as the square \
             of the episodes), 2 runs at once: 20.1 GB; --memory-gb allows 10.1 GB. Allowed \
             within it: at most 7048 episodes (or fewer --threads)"
        );
        let small = MemoryBudget::Available(1e6);
        let e =
            check_memory("exp.toml", 20, EXPERIMENT_EPISODES, "m", 100.0, 1, small).unwrap_err();
        assert_eq!(e.max_episodes, 0);
        assert!(
            e.to_string()
                .ends_with("this machine has 1 MB available (set another budget with --memory-gb). Not one run of 10 episodes or more fits within it"),
            "{e}"
        );
        // Room for 9 episodes is no room for an experiment, which needs 10.
        let nine = MemoryBudget::Given(run_memory_bytes(100.0, 9));
        let e = check_memory("exp.toml", 20, EXPERIMENT_EPISODES, "m", 100.0, 1, nine).unwrap_err();
        assert_eq!(e.max_episodes, 9);
        assert!(
            e.to_string().contains("Not one run of 10 episodes or more"),
            "{e}"
        );
        let e = check_memory("--episodes", 20, RUN_EPISODES, "m", 100.0, 1, nine).unwrap_err();
        assert!(e.to_string().ends_with("at most 9 episodes"), "{e}");
        assert_eq!(
            check_memory(
                "--episodes",
                100_000,
                RUN_EPISODES,
                "m",
                100.0,
                64,
                MemoryBudget::Unknown
            ),
            Ok(())
        );
    }

    #[test]
    fn available_memory_is_read_from_meminfo() {
        let text = "MemTotal:       24683520 kB\nMemFree:        22735360 kB\nMemAvailable:   23772160 kB\n";
        assert_eq!(mem_available(text), Some(23772160.0 * 1024.0));
        assert_eq!(mem_available("MemTotal: 1 kB\n"), None);
        assert_eq!(mem_available("MemAvailable: lots\n"), None);
        assert_eq!(mem_available("MemAvailable: 12 MB\n"), None);
    }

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
