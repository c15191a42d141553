//! Acquisition functions, apart from the models and from their optimiser ([`super::optimise`]):
//! what a learner maximises over θ in training and at evaluation, as a function of a GP
//! posterior's mean and variance at a point (and their gradients, for the polish).
//!
//! Fed by the learners' posteriors; feeds the optimiser an objective. One configuration
//! ([`AcquisitionSpec`]) serves every learner: the training acquisition, its search, and the
//! greedy search (always of the posterior mean — the paper's evaluation protocol).

use serde::{Deserialize, Serialize};

use super::direct::DirectOptions;
use super::optimise::Search;

/// Which σ an upper confidence bound adds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sigma {
    /// The latent function's posterior sd.
    Latent,
    /// The sd of a new observation: latent variance plus the noise variance (the authors').
    WithNoise,
}

/// An acquisition function of a posterior (mean μ, latent variance σ²) at one point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Acquisition {
    /// Upper confidence bound μ + κσ (Srinivas et al. 2010; BO-CPS and FCPS-BO train with it).
    Ucb {
        /// Exploration weight κ (> 0).
        kappa: f64,
        /// Which σ.
        sigma: Sigma,
    },
    /// The posterior mean alone (the greedy launch of the evaluation protocol).
    Mean,
}

impl Acquisition {
    /// UCB with the authors' σ (noise included).
    pub const fn ucb(kappa: f64) -> Self {
        Acquisition::Ucb {
            kappa,
            sigma: Sigma::WithNoise,
        }
    }

    /// False when the value depends on the mean alone (a cheaper, mean-only prediction serves).
    pub fn needs_variance(&self) -> bool {
        !matches!(self, Acquisition::Mean)
    }

    /// The variance added to the latent one, for a GP whose noise variance is `noise_var`.
    fn extra_var(&self, noise_var: f64) -> f64 {
        match self {
            Acquisition::Ucb {
                sigma: Sigma::WithNoise,
                ..
            } => noise_var,
            _ => 0.0,
        }
    }

    /// The value at a point with posterior mean `mean` and latent variance `var_latent`.
    pub fn value(&self, mean: f64, var_latent: f64, noise_var: f64) -> f64 {
        match *self {
            Acquisition::Ucb { kappa, .. } => {
                mean + kappa * (var_latent + self.extra_var(noise_var)).sqrt()
            }
            Acquisition::Mean => mean,
        }
    }

    /// The value and its gradient from the gradients of the mean and the latent variance:
    /// for UCB, ∇ = ∇μ + κ∇σ²/(2σ).
    pub fn value_grad(
        &self,
        mean: f64,
        mean_grad: &[f64],
        var_latent: f64,
        var_grad: &[f64],
        noise_var: f64,
    ) -> (f64, Vec<f64>) {
        let mut g = mean_grad.to_vec();
        match *self {
            Acquisition::Ucb { kappa, .. } => {
                let sd = (var_latent + self.extra_var(noise_var)).sqrt();
                if kappa != 0.0 && sd > 0.0 {
                    for (gk, vk) in g.iter_mut().zip(var_grad) {
                        *gk += kappa * vk / (2.0 * sd);
                    }
                }
                (mean + kappa * sd, g)
            }
            Acquisition::Mean => (mean, g),
        }
    }
}

/// How a learner acquires: the training acquisition and its search, and the greedy search of the
/// posterior mean.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AcquisitionSpec {
    /// Maximised over θ to choose a training launch.
    pub training: Acquisition,
    /// How it is maximised.
    pub training_search: Search,
    /// How the posterior mean is maximised for a greedy launch.
    pub greedy_search: Search,
    /// Whether the searches wrap the azimuth (a periodic coordinate) or keep it a plain box
    /// coordinate (the authors', matching their non-periodic kernel).
    pub wrap_azimuth: bool,
}

impl AcquisitionSpec {
    /// The authors' acquisition: UCB with κ = 1 (σ including the noise), the training launch by
    /// DIRECT (10 iterations / 100 evaluations) then DIRECT again in a ±10 % box (the same budget),
    /// the greedy launch by DIRECT (15 / 200) then a quasi-Newton polish; the azimuth a plain
    /// box coordinate.
    pub const AUTHORS: AcquisitionSpec = AcquisitionSpec {
        training: Acquisition::ucb(1.0),
        training_search: Search::DirectTwice {
            first: DirectOptions::budget(100, 10),
            second: DirectOptions::budget(100, 10),
            half: 0.1,
        },
        greedy_search: Search::DirectPolished {
            direct: DirectOptions::budget(200, 15),
            iters: 100,
        },
        wrap_azimuth: false,
    };

    /// The tuned acquisition of every passive method: UCB with κ = 1, 512 random candidates and
    /// L-BFGS polish of the best 3 for both searches, the azimuth periodic.
    pub const TUNED: AcquisitionSpec = {
        const POLISHED: Search = Search::Polished {
            candidates: 512,
            polish: 3,
            iters: 20,
        };
        AcquisitionSpec {
            training: Acquisition::ucb(1.0),
            training_search: POLISHED,
            greedy_search: POLISHED,
            wrap_azimuth: true,
        }
    };
}

impl AcquisitionSpec {
    /// Replaces UCB's κ (a sweep's `learner.kappa`); other acquisitions have none.
    pub fn set_kappa(&mut self, k: f64) {
        if let Acquisition::Ucb { kappa, .. } = &mut self.training {
            *kappa = k;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Acquisition, Sigma};

    /// The gradient against central differences of the value, along a line in (μ, σ²).
    #[test]
    fn ucb_gradient_matches_differences() {
        for acq in [
            Acquisition::ucb(1.5),
            Acquisition::Ucb {
                kappa: 0.7,
                sigma: Sigma::Latent,
            },
            Acquisition::Mean,
        ] {
            // μ(t) = 2t, σ²(t) = 0.3 + t²: the gradient in t is 2 + κ·2t / (2σ).
            let at = |t: f64| acq.value(2.0 * t, 0.3 + t * t, 0.01);
            let t = 0.4;
            let (v, g) = acq.value_grad(2.0 * t, &[2.0], 0.3 + t * t, &[2.0 * t], 0.01);
            assert!((v - at(t)).abs() < 1e-12);
            let fd = (at(t + 1e-6) - at(t - 1e-6)) / 2e-6;
            assert!((g[0] - fd).abs() < 1e-6, "{acq:?}: {} vs {fd}", g[0]);
        }
    }

    #[test]
    fn sigma_with_noise_adds_the_noise() {
        let with = Acquisition::ucb(1.0).value(0.0, 0.0, 0.25);
        let latent = Acquisition::Ucb {
            kappa: 1.0,
            sigma: Sigma::Latent,
        }
        .value(0.0, 0.0, 0.25);
        assert!((with - 0.5).abs() < 1e-15 && latent.abs() < 1e-15);
        assert!(!Acquisition::Mean.needs_variance() && Acquisition::ucb(1.0).needs_variance());
    }
}
