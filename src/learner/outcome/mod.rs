//! The outcome learner: models the impact point, not the reward (composite Bayesian optimisation,
//! Astudillo & Frazier 2019). It stores exactly what FCPS-BO stores — environment context,
//! commanded θ, impact point, the paper's f(τ) — and conditions one GP over (s^e, θ) with two
//! output columns sharing one factor and one set of hyperparameters: the impact point along and
//! across the commanded azimuth ([`ImpactFrame::Azimuth`], the default; `learner.frame = "world"`
//! models the world's x and y instead). The reward is a known quadratic of the impact point, so
//! for a Gaussian predictive impact its mean and variance are closed-form ([`reward_moments`])
//! for any target and reward weights.
//!
//! Nothing of the ballistics is assumed: the prior mean is the mean of each column, the kernel
//! stationary (azimuth periodic), the bearing free to differ from the azimuth (wind, azimuth
//! noise) — the across column is learned, not set to zero. The frame is a rotation by a known
//! function of θ: in world coordinates x ≈ r(θ) cos(azimuth) turns with the azimuth even on flat
//! ground, which a stationary kernel learns shot by shot; along the azimuth only the hills make
//! the range depend on it (measured on 100 paper worlds: mean regret at episode 30 0.047 against
//! 0.18 in world coordinates, README "The outcome model along the azimuth").
//!
//! - Every outcome enters as what the episode was scored with: a `blocked` shot at the point under
//!   the muzzle, a `left_terrain` or `timed_out` one at the point it was stopped — the reward of the
//!   task is computed from that point, so the model predicts that point.
//! - Launch noise: one fitted noise sd for both coordinates. The elevation noise's effect on the
//!   impact grows with range (∂range/∂elevation); a homoscedastic noise averages it, so the
//!   posterior is over-smoothed near the cannon and over-confident far from it. The greedy launch
//!   uses the latent outcome (the evaluation shot is noise-free).
//! - Greedy: argmax over θ of E[R] of the latent outcome. The prediction does not depend on the
//!   target, so all targets of one environment share one batched prediction at one candidate set;
//!   each target's best candidates are then polished with gradients.
//! - Training: UCB on the reward's distribution, E[R] + κ·sd[R] (latent), κ = 1.

use nalgebra::DMatrix;
use rand::Rng;

pub mod frame;
mod ridge;
mod search;

pub use frame::ImpactFrame;

use super::acquisition::{Acquisition, AcquisitionSpec, Sigma};
use super::fcps::StoredShot;
use super::method::{Chooses, MethodEntry, Setup};
use super::optimise::{Objective, Search, SearchBox, to_array};
use super::{
    Choice, Context, Inspection, Learner, LearnerError, Scale, Settings, SurfaceSpec, check_env,
    prefixed, search_box,
};
use crate::gp::{
    FitSpec, Gp, GpSpec, Hyperparameters, InputScaling, LogNormalPrior, PointPrediction, PriorMean,
    Profile, RefitSchedule, Stationary,
};
use crate::sim::Shot;
use crate::task::{Launch, LaunchBounds, RewardWeights, TargetContext};

/// The outcome learner's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct OutcomeConfig {
    /// The GP over (s^e, θ); its two output columns are the impact's x and y, metres.
    pub gp: GpSpec,
    /// Dimension of the environment context.
    pub env_dim: usize,
    /// Training acquisition (UCB's κ on the reward's distribution) and the searches.
    pub acquisition: AcquisitionSpec,
    /// Fitted on a schedule (`tuned`) or held (`fixed`).
    pub hyper: Hyperparameters,
    /// The coordinates the GP's two output columns hold the impact point in.
    pub frame: ImpactFrame,
}

/// Starting hyperparameters, raw units: length scales of elevation (rad), azimuth (rad,
/// periodic), speed (m/s); signal sd and noise sd of the impact coordinates (m).
const START_LENGTH_SCALES: [f64; 3] = [0.4, 1.0, 1.5];
const START_SIGNAL_SD: f64 = 8.0;
const START_NOISE_SD: f64 = 0.2;

impl OutcomeConfig {
    /// `tuned` (fitted) or `fixed` (held at the starting values), in the azimuth's frame;
    /// environment contexts with these length scales (empty: none). `authors` has no meaning
    /// here (the authors never built this learner; the registry refuses it) and is built as
    /// `tuned`.
    pub fn new(settings: Settings, env_length_scales: &[f64]) -> Self {
        let env_dim = env_length_scales.len();
        let length_scales: Vec<f64> = env_length_scales
            .iter()
            .copied()
            .chain(START_LENGTH_SCALES)
            .collect();
        let start_log: Vec<f64> = length_scales
            .iter()
            .chain(&[START_SIGNAL_SD, START_NOISE_SD])
            .map(|v| v.ln())
            .collect();
        // Squared exponential: measured better than Matérn-5/2 at episodes 20–50 (20 paper worlds).
        let kernel = Stationary::new(Profile::SquaredExp, length_scales, START_SIGNAL_SD)
            .with_period(env_dim + 1, std::f64::consts::TAU);
        let gp = GpSpec {
            kernel,
            noise_sd: START_NOISE_SD,
            mean: PriorMean::OutputMean,
            scaling: InputScaling::identity(env_dim + 3),
        };
        // Greedy: one polish a target, from the best of its scored starts (a second, spread-out
        // start moved the 50 paper worlds' mean regret at episodes 40–100 by 0.0007 on average).
        // Training: two (with one, the mean regret at episodes 40–100 was 0.0046 higher), of 15
        // L-BFGS iterations. The greedy polish stops at 8: with the ridge's three steps, the 50
        // paper worlds' mean regret moved by −0.0006 to +0.0001 at episodes 20, 30, 50 and 100
        // (paired per world, every 95 % interval within ±0.0026 and holding 0) and +0.0053 at 10
        // ([−0.0007, +0.0113]), for 0.6–0.75 of the 64 greedy searches' time.
        let search = |polish, iters| Search::Polished {
            candidates: 512,
            polish,
            iters,
        };
        let acquisition = AcquisitionSpec {
            training: Acquisition::Ucb {
                kappa: 0.5,
                sigma: Sigma::Latent,
            },
            training_search: search(2, 15),
            greedy_search: search(1, 8),
            wrap_azimuth: true,
        };
        let hyper = match settings {
            Settings::Fixed => Hyperparameters::Fixed,
            Settings::Tuned | Settings::Authors => Hyperparameters::Fit {
                fit: outcome_fit(&start_log, 29),
                schedule: RefitSchedule { first: 10 },
            },
        };
        Self {
            gp,
            env_dim,
            acquisition,
            hyper,
            frame: ImpactFrame::Azimuth,
        }
    }

    /// κ of the training UCB.
    fn kappa(&self) -> f64 {
        match self.acquisition.training {
            Acquisition::Ucb { kappa, .. } => kappa,
            Acquisition::Mean => 0.0,
        }
    }
}

/// The fit of the outcome GP: each log-parameter within ±2.3 (a factor of 10) of its start, the
/// noise sd within [5 mm, 2 m], log-normal priors of sd 1 at the start (MAP), the warm start plus
/// one seeded start, 30 L-BFGS iterations.
fn outcome_fit(start_log: &[f64], seed: u64) -> FitSpec {
    let n = start_log.len();
    let mut log_bounds: Vec<[f64; 2]> = start_log.iter().map(|&p| [p - 2.3, p + 2.3]).collect();
    log_bounds[n - 1] = [0.005_f64.ln(), 2.0_f64.ln()];
    FitSpec {
        log_bounds,
        priors: start_log
            .iter()
            .map(|&mu| Some(LogNormalPrior { mu, sd: 1.0 }))
            .collect(),
        starts: 1,
        max_iters: 30,
        seed,
    }
}

/// The outcome learner in the registry: paired with FCPS-BO (same settings) in the report.
pub const ENTRY: MethodEntry = MethodEntry {
    name: "outcome",
    about: "outcome model: GP of the impact point over (s^e, θ), reward's mean and sd in closed form",
    settings: &[Settings::Tuned, Settings::Fixed],
    default_settings: Settings::Tuned,
    baseline: Some("fcps"),
    chooses: Chooses::Nothing,
    build,
    // Peak RSS over 1,500 episodes (paper world, analytic physics) less a 20-episode run: 89
    // (fixed) and 92 (tuned) bytes per n² (the factor, the kept K(X, X) regrown per shot);
    // half again for the capacity step.
    bytes_per_point2: 140.0,
    own_params: &["frame"],
};

fn build(s: &Setup<'_>) -> Result<Box<dyn Learner>, LearnerError> {
    let mut c = OutcomeConfig::new(s.settings, &s.world.env_length_scales());
    s.overrides
        .apply(&mut c.acquisition, &mut c.gp, &mut c.hyper);
    if let Some(frame) = s.overrides.frame {
        c.frame = frame;
    }
    Ok(Box::new(OutcomeLearner::new(
        c,
        s.world.launch,
        s.world.reward,
    )?))
}

/// The mean and variance of the reward for an impact distributed N(μ, σ² I₂) at commanded θ
/// (elevation, azimuth, speed): with d = μ − s and c = scale · distance_sq,
/// E[R] = −c (|d|² + 2σ²) − penalties(θ) and Var[R] = c² (4σ⁴ + 4σ²|d|²)
/// (each coordinate's (X − s)² has variance 2σ⁴ + 4 d² σ²; the coordinates are independent).
pub fn reward_moments(
    w: &RewardWeights,
    target: &TargetContext,
    mu: [f64; 2],
    var: f64,
    theta: &[f64],
) -> (f64, f64) {
    let (dx, dy) = (mu[0] - target.x_m, mu[1] - target.y_m);
    let d2 = dx * dx + dy * dy;
    let c = w.scale * w.distance_sq;
    let penalty = w.scale * (w.speed * theta[2] + w.elevation_sq * theta[0] * theta[0]);
    (
        -c * (d2 + 2.0 * var) - penalty,
        c * c * 4.0 * var * (var + d2),
    )
}

/// The objective of one target: E[R] + κ·sd[R] of the latent outcome over θ (κ = 0: the greedy
/// E[R]), the environment context pinned.
pub struct RewardObjective<'a> {
    gp: &'a Gp,
    env: &'a [f64],
    target: TargetContext,
    weights: &'a RewardWeights,
    kappa: f64,
    frame: ImpactFrame,
}

impl RewardObjective<'_> {
    /// E[R] + κ·sd[R] at point `j` of a prediction, launched at `theta`.
    fn value_at(&self, p: &crate::gp::Prediction, j: usize, theta: &[f64]) -> f64 {
        let mu = [p.mean[(0, j)], p.mean[(1, j)]];
        let (m, v) = reward_moments(self.weights, &self.target, mu, p.var_latent[j], theta);
        self.combine(m, v)
    }

    fn combine(&self, mean: f64, var: f64) -> f64 {
        if self.kappa != 0.0 {
            mean + self.kappa * var.sqrt()
        } else {
            mean
        }
    }
}

impl Objective for RewardObjective<'_> {
    fn values(&self, thetas: &[f64]) -> Vec<f64> {
        match self.gp.predict(&prefixed(self.env, thetas, 3)) {
            Ok(mut p) => {
                self.frame.means_to_world(&mut p.mean, thetas);
                thetas
                    .chunks_exact(3)
                    .enumerate()
                    .map(|(j, th)| self.value_at(&p, j, th))
                    .collect()
            }
            Err(_) => vec![f64::NEG_INFINITY; thetas.len() / 3],
        }
    }

    fn value_grad(&self, theta: &[f64]) -> (f64, Vec<f64>) {
        match self.gp.predict_with_grad(&prefixed(self.env, theta, 3)) {
            Ok(p) => self.scored(&p, theta),
            Err(_) => (f64::NEG_INFINITY, vec![0.0; 3]),
        }
    }

    fn value_kept(&self, theta: &[f64]) -> (f64, Option<Vec<f64>>) {
        let x = prefixed(self.env, theta, 3);
        match self.gp.predict_kept_for(self.gp.outputs_ref(), &x) {
            Ok((mut p, kept)) => {
                self.frame.means_to_world(&mut p.mean, theta);
                (self.value_at(&p, 0, theta), Some(kept))
            }
            Err(_) => (f64::NEG_INFINITY, None),
        }
    }

    fn grad_after(&self, theta: &[f64], kept: &[f64]) -> Vec<f64> {
        let x = prefixed(self.env, theta, 3);
        match self.gp.predict_grad_with(self.gp.outputs_ref(), &x, kept) {
            Ok(p) => self.scored(&p, theta).1,
            Err(_) => vec![0.0; 3],
        }
    }
}

impl RewardObjective<'_> {
    /// The value and θ-gradient of E[R] + κ·sd[R] from the impact's prediction at θ (means,
    /// latent variance and their gradients over (s^e, θ)).
    fn scored(&self, p: &PointPrediction, theta: &[f64]) -> (f64, Vec<f64>) {
        let e = self.env.len();
        let w = self.weights;
        let turned;
        let (means, mean_grad) = if self.frame == ImpactFrame::World {
            (&p.mean[..], &p.mean_grad)
        } else {
            let (mut m, mut g) = (p.mean.clone(), p.mean_grad.clone());
            self.frame.point_to_world(&mut m, &mut g, theta, e);
            turned = (m, g);
            (&turned.0[..], &turned.1)
        };
        let (dx, dy) = (means[0] - self.target.x_m, means[1] - self.target.y_m);
        let (d2, s2) = (dx * dx + dy * dy, p.var_latent);
        let c = w.scale * w.distance_sq;
        let (mean, var) = reward_moments(w, &self.target, [means[0], means[1]], s2, theta);
        let sd = var.sqrt();
        let grad = (0..3)
            .map(|k| {
                let (gx, gy, gv) = (
                    mean_grad[(0, e + k)],
                    mean_grad[(1, e + k)],
                    p.var_grad[e + k],
                );
                let dd2 = 2.0 * (dx * gx + dy * gy);
                let penalty = match k {
                    0 => 2.0 * w.scale * w.elevation_sq * theta[0],
                    2 => w.scale * w.speed,
                    _ => 0.0,
                };
                let dmean = -c * (dd2 + 2.0 * gv) - penalty;
                if self.kappa != 0.0 && sd > 0.0 {
                    let dvar = c * c * 4.0 * (gv * (2.0 * s2 + d2) + s2 * dd2);
                    dmean + self.kappa * dvar / (2.0 * sd)
                } else {
                    dmean
                }
            })
            .collect();
        (self.combine(mean, var), grad)
    }
}

/// The outcome learner.
#[derive(Clone)]
pub struct OutcomeLearner {
    config: OutcomeConfig,
    sbox: SearchBox,
    reward: RewardWeights,
    shots: Vec<StoredShot>,
    /// GP over (s^e, θ) of the impact (x, y).
    gp: Gp,
    /// Its hyperparameter refits.
    refits: super::Refits,
    /// K(X, X) of the GP's training inputs ([`Gp::grow_self_cross`]) and the spec it was computed
    /// under: the stored launches are candidates of every search, and their kernel columns are
    /// taken from it while the spec and the training set are the ones it was computed for.
    self_cross: Option<SelfCross>,
}

/// K(X, X) and the GP spec it holds for.
#[derive(Clone)]
struct SelfCross {
    k: DMatrix<f64>,
    spec: GpSpec,
}

impl SelfCross {
    /// Computed under `gp`'s spec, for no more training points than `gp` has (appends keep the
    /// earlier points, so it holds for the first of them).
    fn is_for(&self, gp: &Gp) -> bool {
        self.spec == *gp.spec() && self.k.nrows() <= gp.len()
    }
}

impl OutcomeLearner {
    /// A learner with no shots.
    pub fn new(
        config: OutcomeConfig,
        bounds: LaunchBounds,
        reward: RewardWeights,
    ) -> Result<Self, LearnerError> {
        let gp = Gp::new(config.gp.clone(), &[], DMatrix::zeros(0, 2))?;
        Ok(Self {
            sbox: search_box(&bounds, &config.acquisition),
            config,
            reward,
            shots: Vec::new(),
            gp,
            refits: super::Refits::default(),
            self_cross: None,
        })
    }

    /// K(X, X) for the current GP, if the one kept holds for it: same spec, every training point.
    fn self_cross(&self) -> Option<&DMatrix<f64>> {
        self.self_cross
            .as_ref()
            .filter(|c| c.is_for(&self.gp) && c.k.nrows() == self.gp.len())
            .map(|c| &c.k)
    }

    /// Brings K(X, X) up to the GP's training set: the new points' columns alone while the spec
    /// is the one it was computed under (appends keep the earlier points), all of it after a
    /// refit changed the spec.
    fn keep_self_cross(&mut self) -> Result<(), LearnerError> {
        let known = match self.self_cross.take() {
            Some(c) if c.is_for(&self.gp) => c.k,
            _ => DMatrix::zeros(0, 0),
        };
        self.self_cross = Some(SelfCross {
            k: self.gp.grow_self_cross(&known)?,
            spec: self.gp.spec().clone(),
        });
        Ok(())
    }

    /// The stored shots.
    pub fn shots(&self) -> &[StoredShot] {
        &self.shots
    }

    /// The GP of the impact point.
    pub fn gp(&self) -> &Gp {
        &self.gp
    }

    /// Fits that failed so far.
    pub fn fit_failures(&self) -> usize {
        self.refits.failures()
    }

    /// The predicted latent impact (x, y) and its sd per coordinate at `launch` in `env`.
    pub fn predict_impact(
        &self,
        env: &[f64],
        launch: &Launch,
    ) -> Result<([f64; 2], f64), LearnerError> {
        let theta = to_array(launch);
        let p = self
            .gp
            .predict(&prefixed(env, &theta, 3))
            .map_err(LearnerError::Inspect)?;
        let mu = self
            .config
            .frame
            .to_world(&theta, [p.mean[(0, 0)], p.mean[(1, 0)]]);
        Ok((mu, p.var_latent[0].sqrt()))
    }

    /// The posterior of the latent impact at the launches `thetas` (row-major, 3 per point) in
    /// `env`: its means in world (x, y), whatever the frame it is modelled in.
    pub fn predict_many(
        &self,
        env: &[f64],
        thetas: &[f64],
    ) -> Result<crate::gp::Prediction, crate::gp::GpError> {
        let mut p = self.gp.predict(&prefixed(env, thetas, 3))?;
        self.config.frame.means_to_world(&mut p.mean, thetas);
        Ok(p)
    }

    /// The objective E[R] + κ·sd[R] over θ for `target` in `env` (κ = 0: what the greedy search
    /// maximises).
    pub fn objective<'a>(
        &'a self,
        env: &'a [f64],
        target: TargetContext,
        kappa: f64,
    ) -> RewardObjective<'a> {
        RewardObjective {
            gp: &self.gp,
            env,
            target,
            weights: &self.reward,
            kappa,
            frame: self.config.frame,
        }
    }

    /// Refits on the summed marginal likelihood of both coordinates, then refactors. A failed fit
    /// keeps the old hyperparameters.
    fn refit(&mut self, fit: &FitSpec) -> Result<(), LearnerError> {
        let y = self.gp.outputs().clone();
        self.refits.refit(&mut self.gp, &y, y.clone(), fit)?;
        self.config.gp = self.gp.spec().clone();
        Ok(())
    }
}

/// The outcome learner's surfaces: the reward's expected value, its sd and the training
/// acquisition for the context's target, and the predicted miss distance.
pub const OUTCOME_SURFACES: &[SurfaceSpec] = &[
    SurfaceSpec {
        name: "mean",
        title: "expected reward E[R] of the predicted impact (azimuth → , elevation ↑)",
        scale: Scale::Auto,
    },
    SurfaceSpec {
        name: "sd",
        title: "sd of the reward, from the impact's predictive sd",
        scale: Scale::Auto,
    },
    SurfaceSpec {
        name: "acquisition",
        title: "acquisition (UCB on the reward: E[R] + κ sd[R])",
        scale: Scale::Auto,
    },
    SurfaceSpec {
        name: "miss",
        title: "predicted miss distance |E[impact] − target|, m",
        scale: Scale::Auto,
    },
];

impl Learner for OutcomeLearner {
    fn name(&self) -> &'static str {
        "outcome"
    }

    fn choose(&mut self, drawn: &Context, rng: &mut dyn Rng) -> Result<Choice, LearnerError> {
        check_env(drawn, self.config.env_dim)?;
        let search = self.config.acquisition.training_search;
        let kappa = self.config.kappa();
        let targets = [drawn.target];
        let launch = self.best_in_env(&drawn.env.0, &targets, kappa, search, rng)[0];
        Ok(Choice {
            ctx: drawn.clone(),
            launch,
        })
    }

    fn observe(&mut self, ctx: &Context, shot: &Shot, _reward: f64) -> Result<(), LearnerError> {
        check_env(ctx, self.config.env_dim)?;
        let impact = shot.flight.impact_xy();
        let theta = to_array(&shot.commanded);
        let modelled = self.config.frame.from_world(&theta, impact);
        self.gp
            .append(&prefixed(&ctx.env.0, &theta, 3), &modelled)?;
        self.shots.push(StoredShot {
            env: ctx.env.0.clone(),
            commanded: shot.commanded,
            impact_xy: impact,
        });
        if let Some(fit) = self.config.hyper.due(self.shots.len()) {
            let fit = fit.clone();
            self.refit(&fit)?;
        }
        self.keep_self_cross()
    }

    fn greedy(&self, ctx: &Context, rng: &mut dyn Rng) -> Launch {
        self.greedy_many(std::slice::from_ref(ctx), rng)[0]
    }

    fn greedy_many(&self, ctxs: &[Context], rng: &mut dyn Rng) -> Vec<Launch> {
        let search = self.config.acquisition.greedy_search;
        super::by_environment(ctxs, |env, targets| {
            self.best_in_env(env, targets, 0.0, search, rng)
        })
    }

    fn surfaces(&self) -> &'static [SurfaceSpec] {
        OUTCOME_SURFACES
    }

    fn inspect(&self, ctx: &Context, thetas: &[f64]) -> Result<Inspection, LearnerError> {
        let p = self
            .predict_many(&ctx.env.0, thetas)
            .map_err(LearnerError::Inspect)?;
        let kappa = self.config.kappa();
        let t = ctx.target;
        let m = p.var_latent.len();
        let mut values: Vec<Vec<f64>> = (0..4).map(|_| Vec::with_capacity(m)).collect();
        for (j, th) in thetas.chunks_exact(3).enumerate() {
            let mu = [p.mean[(0, j)], p.mean[(1, j)]];
            let (mean, var) = reward_moments(&self.reward, &t, mu, p.var_latent[j], th);
            values[0].push(mean);
            values[1].push(var.sqrt());
            values[2].push(mean + kappa * var.sqrt());
            values[3].push((mu[0] - t.x_m).hypot(mu[1] - t.y_m));
        }
        Ok(Inspection { values })
    }

    fn predicted_impacts(&self, ctxs: &[Context], launches: &[Launch]) -> Option<Vec<[f64; 2]>> {
        ctxs.iter()
            .zip(launches)
            .map(|(c, l)| self.predict_impact(&c.env.0, l).ok().map(|p| p.0))
            .collect()
    }

    fn impact_prediction(&self, ctx: &Context, launch: &Launch) -> Option<([f64; 2], f64)> {
        self.predict_impact(&ctx.env.0, launch).ok()
    }

    fn models(&self) -> Vec<super::ModelState> {
        vec![super::ModelState::of(
            self.config.frame.model_name(),
            &self.gp,
        )]
    }

    fn n_observed(&self) -> usize {
        self.shots.len()
    }

    fn snapshot(&self) -> Box<dyn Learner> {
        Box::new(self.clone())
    }
}
