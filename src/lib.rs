//! # fcps — Factored Contextual Policy Search with Bayesian Optimization, on a physics-grounded cannon
//!
//! A simulation study of Karkus, Kupcsik, Hsu & Lee (2016). The data flow of one episode reads as
//! the module list: a [`world`] (terrain and settings, from `worlds/*.toml`) → the simulator
//! ([`sim`]: rapier3d, analytic and the authors' backends) → the [`task`]'s reward → the
//! [`learner`]s (on the [`gp`] core) → the [`experiment`] loop, whose observers are the progress
//! bar, the experiment runner and the Rerun [`viewer`]; [`report`] turns results into tables and plots.
#![warn(missing_docs)]

pub mod cli;
pub mod experiment;
pub mod gp;
pub mod input;
pub mod learner;
pub mod report;
pub mod sim;
pub mod task;
pub mod temporaries;
pub mod viewer;
pub mod world;
