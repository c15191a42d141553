//! BO-CPS (Metzen, Fabisch & Hansen 2015): a GP of the reward over (target, θ), 5-D; propose is the
//! argmax over θ of UCB μ + κσ with the target pinned. Each shot teaches the model only about its
//! own target (and, through the kernel, nearby ones) — the baseline FCPS improves on.

use nalgebra::DMatrix;
use rand::Rng;

use super::acquisition::{Acquisition, AcquisitionSpec};
use super::method::{Chooses, MethodEntry, Setup};
use super::optimise::{
    Objective, Search, SearchBox, maximise, polish_best, to_array, to_launch, uniform_points,
};
use super::theta_acq::ThetaAcquisition;
use super::{
    Choice, Context, Inspection, Learner, LearnerError, REWARD_SURFACES, Settings, SurfaceSpec,
    check_env, search_box, tuned_fit,
};
use crate::gp::{
    Gp, GpSpec, Hyperparameters, InputScaling, PriorMean, Profile, RefitSchedule, Stationary,
};
use crate::sim::Shot;
use crate::task::{Launch, LaunchBounds, TargetContext};

/// BO-CPS's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct BocpsConfig {
    /// The GP over (s₁, s₂, s^e…, elevation, azimuth, speed).
    pub gp: GpSpec,
    /// Dimension of the environment context.
    pub env_dim: usize,
    /// The training acquisition (UCB, the authors' κ = 1 with σ including noise) and the searches.
    pub acquisition: AcquisitionSpec,
    /// Fixed hyperparameters (the spec's) or fitted on a schedule, warm-started.
    pub hyper: Hyperparameters,
}

impl BocpsConfig {
    /// The authors' or the tuned settings, for environment contexts with these length scales
    /// (empty: none). Inputs are (s₁, s₂, s^e…, elevation, azimuth, speed).
    pub fn new(settings: Settings, env_length_scales: &[f64]) -> Self {
        // The authors' constants: targets divided by 10, then (s1, s2, elev, azim, speed).
        let env_dim = env_length_scales.len();
        let length_scales: Vec<f64> = [0.9469, 0.9375]
            .into_iter()
            .chain(env_length_scales.iter().copied())
            .chain([1.1843, 1.7052, 1.7179])
            .collect();
        let authors_log: Vec<f64> = length_scales
            .iter()
            .chain(&[1.9085, 0.0548])
            .map(|v| v.ln())
            .collect();
        let kernel = Stationary::new(Profile::SquaredExp, length_scales, 1.9085);
        let mut scale = vec![1.0; 5 + env_dim];
        scale[0] = 0.1;
        scale[1] = 0.1;
        let scaling = InputScaling {
            offset: vec![0.0; 5 + env_dim],
            scale,
        };
        let (kernel, mean, acquisition, hyper) = match settings {
            Settings::Authors => (
                kernel,
                PriorMean::Zero,
                AcquisitionSpec::AUTHORS,
                Hyperparameters::Fixed,
            ),
            // The same care as tuned FCPS-BO: the rewards' mean as prior mean (fitted
            // hyperparameters need it), the same refit schedule, priors and search effort.
            // `fixed` (not registered for BO-CPS): the same, hyperparameters held.
            Settings::Tuned | Settings::Fixed => (
                kernel.with_period(3 + env_dim, std::f64::consts::TAU),
                PriorMean::OutputMean,
                AcquisitionSpec::TUNED,
                if settings == Settings::Fixed {
                    Hyperparameters::Fixed
                } else {
                    Hyperparameters::Fit {
                        fit: tuned_fit(&authors_log, 23),
                        schedule: RefitSchedule { first: 40 },
                    }
                },
            ),
        };
        Self {
            gp: GpSpec {
                kernel,
                noise_sd: 0.0548,
                mean,
                scaling,
            },
            env_dim,
            acquisition,
            hyper,
        }
    }
}

/// BO-CPS in the registry: the baseline of the report's comparisons.
pub const ENTRY: MethodEntry = MethodEntry {
    name: "bocps",
    about: "BO-CPS: GP of reward over (target, s^e, θ)",
    settings: &[Settings::Authors, Settings::Tuned],
    default_settings: Settings::Authors,
    baseline: None,
    chooses: Chooses::Nothing,
    build,
    // Peak RSS over 1,500 episodes (paper world, analytic physics) less a 20-episode run: 31.5
    // (authors) and 64 (tuned) bytes per n²; half again for the factor's capacity step.
    bytes_per_point2: 100.0,
    own_params: &[],
};

fn build(s: &Setup<'_>) -> Result<Box<dyn Learner>, LearnerError> {
    let mut c = BocpsConfig::new(s.settings, &s.world.env_length_scales());
    s.overrides
        .apply(&mut c.acquisition, &mut c.gp, &mut c.hyper);
    Ok(Box::new(Bocps::new(c, s.world.launch)?))
}

/// The BO-CPS learner.
#[derive(Clone)]
pub struct Bocps {
    config: BocpsConfig,
    /// The launch box (the azimuth periodic unless the settings keep it plain).
    sbox: SearchBox,
    gp: Gp,
    /// Its hyperparameter refits.
    refits: super::Refits,
}

impl Bocps {
    /// A learner with no shots.
    pub fn new(config: BocpsConfig, bounds: LaunchBounds) -> Result<Self, LearnerError> {
        let gp = Gp::new(config.gp.clone(), &[], DMatrix::zeros(0, 1))?;
        Ok(Self {
            sbox: search_box(&bounds, &config.acquisition),
            config,
            gp,
            refits: super::Refits::default(),
        })
    }

    /// The GP.
    pub fn gp(&self) -> &Gp {
        &self.gp
    }

    /// The launch box it searches.
    pub fn search_box(&self) -> &SearchBox {
        &self.sbox
    }

    /// Its configuration.
    pub fn config(&self) -> &BocpsConfig {
        &self.config
    }

    /// Fits that failed so far (the previous hyperparameters were kept).
    pub fn fit_failures(&self) -> usize {
        self.refits.failures()
    }
}

/// The GP inputs before θ: the target, then the environment context.
fn context_input(target: &TargetContext, env: &[f64]) -> Vec<f64> {
    let mut v = Vec::with_capacity(5 + env.len());
    v.extend([target.x_m, target.y_m]);
    v.extend_from_slice(env);
    v
}

/// The GP input of (target, environment, θ).
fn input(target: &TargetContext, env: &[f64], theta: &[f64]) -> Vec<f64> {
    let mut v = context_input(target, env);
    v.extend_from_slice(&theta[..3]);
    v
}

impl Bocps {
    /// The acquisition over θ with the target and the environment context pinned.
    fn acq(&self, target: TargetContext, env: &[f64], acq: Acquisition) -> ThetaAcquisition<'_> {
        ThetaAcquisition {
            gp: &self.gp,
            outputs: self.gp.outputs_ref(),
            column: 0,
            prefix: context_input(&target, env),
            acq,
            noise_var: self.config.gp.noise_sd.powi(2),
            shared: None,
        }
    }
}

impl Learner for Bocps {
    fn name(&self) -> &'static str {
        "bocps"
    }

    fn choose(&mut self, drawn: &Context, rng: &mut dyn Rng) -> Result<Choice, LearnerError> {
        let spec = self.config.acquisition;
        let acq = self.acq(drawn.target, &drawn.env.0, spec.training);
        let launch = to_launch(&maximise(&acq, &self.sbox, &spec.training_search, &[], rng).0);
        Ok(Choice {
            ctx: drawn.clone(),
            launch,
        })
    }

    fn observe(&mut self, ctx: &Context, shot: &Shot, reward: f64) -> Result<(), LearnerError> {
        check_env(ctx, self.config.env_dim)?;
        self.gp.append(
            &input(&ctx.target, &ctx.env.0, &to_array(&shot.commanded)),
            &[reward],
        )?;
        if let Some(fit) = self.config.hyper.due(self.gp.len()) {
            let y = self.gp.outputs().clone();
            self.refits.refit(&mut self.gp, &y, y.clone(), fit)?;
            self.config.gp = self.gp.spec().clone();
        }
        Ok(())
    }

    fn greedy(&self, ctx: &Context, rng: &mut dyn Rng) -> Launch {
        let acq = self.acq(ctx.target, &ctx.env.0, Acquisition::Mean);
        let search = self.config.acquisition.greedy_search;
        to_launch(&maximise(&acq, &self.sbox, &search, &[], rng).0)
    }

    /// With a polished search, all targets share one candidate pool: the SE kernel factorises
    /// over (s, θ), so K(X, pool) over θ is computed once and each target only weighs its rows
    /// ([`Gp::pool_means`]: one matrix product for the whole grid, where one search per target
    /// evaluated 512 candidates × n kernel values each); then each target's best candidates are
    /// polished as in [`maximise`]. Other searches (the authors' DIRECT) run per target.
    fn greedy_many(&self, ctxs: &[Context], rng: &mut dyn Rng) -> Vec<Launch> {
        let search = self.config.acquisition.greedy_search;
        let Search::Polished {
            candidates,
            polish,
            iters,
        } = search
        else {
            return ctxs.iter().map(|c| self.greedy(c, rng)).collect();
        };
        let pool = uniform_points(&self.sbox, None, 1.0, candidates.max(1), rng);
        let contexts: Vec<(Vec<f64>, usize)> = ctxs
            .iter()
            .map(|c| {
                let mut prefix = vec![c.target.x_m, c.target.y_m];
                prefix.extend_from_slice(&c.env.0);
                (prefix, 0)
            })
            .collect();
        let means = self
            .gp
            .pool_means(self.gp.outputs_ref(), &contexts, &pool, 3);
        ctxs.iter()
            .enumerate()
            .map(|(i, ctx)| {
                let acq = self.acq(ctx.target, &ctx.env.0, Acquisition::Mean);
                let values: Vec<f64> = match &means {
                    Ok(m) => m.row(i).iter().copied().collect(),
                    Err(_) => acq.values(&pool),
                };
                to_launch(&polish_best(&acq, &self.sbox, &values, &pool, polish, iters).0)
            })
            .collect()
    }

    fn surfaces(&self) -> &'static [SurfaceSpec] {
        REWARD_SURFACES
    }

    fn inspect(&self, ctx: &Context, thetas: &[f64]) -> Result<Inspection, LearnerError> {
        let xs: Vec<f64> = thetas
            .chunks_exact(3)
            .flat_map(|t| input(&ctx.target, &ctx.env.0, t))
            .collect();
        let p = self.gp.predict(&xs).map_err(LearnerError::Inspect)?;
        Ok(Inspection {
            values: vec![
                p.mean.row(0).iter().copied().collect(),
                p.var_latent.iter().map(|v| v.sqrt()).collect(),
                self.acq(ctx.target, &ctx.env.0, self.config.acquisition.training)
                    .values(thetas),
            ],
        })
    }

    fn n_observed(&self) -> usize {
        self.gp.len()
    }

    fn models(&self) -> Vec<super::ModelState> {
        vec![super::ModelState::of("reward", &self.gp)]
    }

    fn snapshot(&self) -> Box<dyn Learner> {
        Box::new(self.clone())
    }
}
