//! Typed errors of the Gaussian-process core.

/// Why a GP operation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpError {
    /// The covariance matrix was not positive definite even after adding `jitter` to its diagonal.
    #[error(
        "covariance of {n} points is not positive definite even with jitter {jitter:e} on the diagonal; \
         try a larger noise sd or fewer duplicate inputs"
    )]
    NotPositiveDefinite {
        /// Matrix size.
        n: usize,
        /// Largest jitter tried.
        jitter: f64,
    },
    /// An input or output had the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    Shape {
        /// Which argument.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// An input, output or hyperparameter was NaN or infinite.
    #[error("{what} is not finite")]
    NonFinite {
        /// Which argument.
        what: &'static str,
    },
    /// A hyperparameter setting is outside what is allowed.
    #[error("hyperparameter {what}: {message}")]
    BadHyperparameter {
        /// Which one.
        what: String,
        /// What is wrong and what is allowed.
        message: String,
    },
}
