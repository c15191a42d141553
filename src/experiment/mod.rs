//! The experiment: the episode loop ([`episode`]), the evaluation protocol ([`protocol`]), the
//! hooks into the loop ([`observer`]), the oracle, the run's result files, and the many-world
//! experiment ([`runner`], [`file`]). The methods themselves come from the learner registry
//! ([`crate::learner::registry`]).

pub mod cpu;
pub mod episode;
pub mod file;
pub mod limits;
pub mod observer;
pub mod oracle;
pub mod policy;
pub mod protocol;
pub mod results;
pub mod runner;
pub mod seeds;
pub mod stored;

pub use episode::{EpisodeRecord, PhaseSecs, RunConfig, RunError, RunResult, run};
pub use observer::{NoObserver, Observer, Proposal, Tee};
pub use oracle::{oracle_for, oracle_for_contexts};
pub use protocol::{Checkpoint, evaluate, score};
