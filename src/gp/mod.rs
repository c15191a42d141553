//! Gaussian processes written for the speed FCPS needs.
//!
//! FCPS keeps the GP's inputs fixed and swaps the outputs (one reward vector per query target), so
//! the model separates what depends on the inputs — the factor L of K + σ²I and its inverse
//! W = L⁻¹ ([`factor`]) — from the outputs (any number of columns). Appending a shot is O(n²);
//! every target's posterior is one more right-hand side; predicting many candidates is matrix–matrix
//! work. Fed by the learners (inputs θ, outputs rewards or impact coordinates); feeds them
//! posterior means, variances, their gradients, covariances and joint samples.

pub mod dense;
mod error;
pub mod exp;
pub mod factor;
pub mod fit;
pub mod fused;
pub mod kernel;
pub mod model;
pub mod product;
pub mod simd;

pub use error::GpError;
pub use fit::{FitOutcome, FitSpec, Hyperparameters, LogNormalPrior, RefitSchedule};
pub use kernel::{Kernel, Profile, Stationary};
pub use model::{
    CrossCache, Gp, GpSpec, InputScaling, MeanGrad, Outputs, PointPrediction, Prediction,
    PriorMean, Whitened,
};
