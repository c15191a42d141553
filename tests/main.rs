//! Integration tests, one binary (saves link time on two cores). Each module opens with the
//! contract it checks.

// Determinism is checked bit for bit: exact float comparison is the point there.
#![allow(clippy::float_cmp)]

mod common;

/// rapier and the analytic model land together; on flat ground both match the textbook.
mod parity;

/// Same inputs, bit-identical outputs; worlds round-trip through `fcps world`.
mod determinism;

/// Bad world files and flags give errors that name the file, the field and what is allowed.
mod bad_input;

/// A reader that goes away (a closed pipe) changes no status and costs no work.
mod pipes;

/// The authors' marching, the outcomes that are not landings, and the CLI's documented shot.
mod backends;

/// The Gaussian-process core against dense references.
mod gp;

/// Every kernel's conformance list: gradients, Gram matrix, symmetry, periodicity.
mod gp_kernels;

/// The GP's fast paths that must equal the plain ones bit for bit: K(X, X) kept with the
/// training set, products with few rows.
mod gp_exact;

/// The dense steps and the exponentials that must equal nalgebra's and libm's bit for bit.
mod gp_dense;

/// BO-CPS and FCPS-BO: re-scoring, the shared factor, the optimiser, learning.
mod learners;

/// The outcome learner: closed-form reward moments, the impact model, greedy search, learning.
mod outcome;

/// Entropy search against brute force and the conditioned GP; the active learners' choices.
mod active;

/// DIRECT against the published evaluation counts; the `authors` searches on a fixed posterior.
mod direct;

/// The polish's memo: kept work changes no number.
mod polish;

/// The oracle against brute force and against every learner.
mod oracle;

/// The experiment runner: resume, shards, threads, bad files; the quick preset end to end.
mod experiment;

/// Repeats per world: re-seeded, paired across arms, repeat 0 the plain run; bad counts refused.
mod experiment_repeats;

/// The method registry: a method registered in this test binary runs through the main run, the
/// experiment and the report.
mod registry;

/// A run's learner saved and loaded back: the same greedy launches, bit for bit, for every
/// method; `fcps policy` and its errors.
mod policy;

/// Rerun recordings: the file holds the scene, the episodes and the learner's posterior; the
/// sinks never fail a run.
#[cfg(feature = "viewer")]
mod viewer;

/// The recording's sinks: spawn, connect and save fall back, time out or refuse, and the run's
/// results are kept.
#[cfg(feature = "viewer")]
mod viewer_sinks;

/// A run stopped by a signal removes what it had not finished and keeps what it had (the
/// recording's `.partial` is the long-lived unfinished file the tests can catch).
#[cfg(feature = "viewer")]
mod interrupt;

/// A build without the viewer refuses the recording flags clearly.
#[cfg(not(feature = "viewer"))]
mod no_viewer;
