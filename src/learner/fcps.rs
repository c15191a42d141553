//! FCPS-BO (passive): stores each shot's environment context, commanded θ and impact point — the
//! paper's f(τ) — and nothing else. For a query target it re-scores every stored shot with the
//! reward function and conditions a GP over (s^e, θ) on those rewards. The GP's inputs never depend
//! on the target, so one factor serves every target: each target is one more right-hand side
//! (DESIGN.md "Where the speed is"), and the greedy launches of all evaluation targets in one
//! environment share one batched prediction.

use nalgebra::DMatrix;
use rand::Rng;

use super::acquisition::{Acquisition, AcquisitionSpec};
use super::method::{Chooses, MethodEntry, Setup};
use super::optimise::{
    Search, SearchBox, maximise, polish_best, to_array, to_launch, uniform_points,
};
use super::theta_acq::ThetaAcquisition;
use super::{
    Choice, Context, Inspection, Learner, LearnerError, REWARD_SURFACES, Settings, SurfaceSpec,
    check_env, prefixed, search_box, tuned_fit,
};
use crate::gp::{
    CrossCache, Gp, GpSpec, Hyperparameters, InputScaling, Outputs, PriorMean, Profile,
    RefitSchedule, Stationary,
};
use crate::sim::Shot;
use crate::task::{Launch, LaunchBounds, RewardWeights, TargetContext};
use crate::world::TargetBox;

/// One stored shot: all FCPS keeps.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredShot {
    /// Environment context of the shot.
    pub env: Vec<f64>,
    /// Commanded θ.
    pub commanded: Launch,
    /// Impact point (x, y), metres.
    pub impact_xy: [f64; 2],
}

/// FCPS-BO's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct FcpsConfig {
    /// The GP over (s^e, θ).
    pub gp: GpSpec,
    /// Dimension of the environment context (0 for the paper's cannon).
    pub env_dim: usize,
    /// The training acquisition (UCB, the authors' κ = 1 with σ including noise) and the searches.
    pub acquisition: AcquisitionSpec,
    /// Fixed hyperparameters (the spec's) or fitted on a schedule, warm-started.
    pub hyper: Hyperparameters,
    /// Side of the fixed target grid whose re-scored rewards the fit's summed marginal likelihood
    /// uses (target-independent, so one factor still serves every target).
    pub fit_grid: usize,
}

impl FcpsConfig {
    /// The authors' or the tuned settings, for environment contexts with these length scales
    /// (empty: none).
    pub fn new(settings: Settings, env_length_scales: &[f64]) -> Self {
        // The authors' fixed hyperparameters, raw units (elevation rad, azimuth rad, speed m/s).
        let env_dim = env_length_scales.len();
        let length_scales: Vec<f64> = env_length_scales
            .iter()
            .copied()
            .chain([0.6453, 1.5913, 1.2515])
            .collect();
        let authors_log: Vec<f64> = length_scales
            .iter()
            .chain(&[1.4872, 0.0548])
            .map(|v| v.ln())
            .collect();
        let kernel = Stationary::new(Profile::SquaredExp, length_scales, 1.4872);
        let spec = |kernel| GpSpec {
            kernel,
            noise_sd: 0.0548,
            mean: PriorMean::Zero,
            scaling: InputScaling::identity(env_dim + 3),
        };
        match settings {
            Settings::Authors => Self {
                gp: spec(kernel),
                env_dim,
                acquisition: AcquisitionSpec::AUTHORS,
                hyper: Hyperparameters::Fixed,
                fit_grid: 4,
            },
            // `fixed` (not registered for FCPS-BO): the same, hyperparameters held.
            Settings::Tuned | Settings::Fixed => Self {
                // The mean of the re-scored rewards as prior mean: fitted hyperparameters need it
                // (with a zero mean the marginal likelihood explains rewards of −20 as pure noise).
                gp: GpSpec {
                    mean: PriorMean::OutputMean,
                    ..spec(kernel.with_period(env_dim + 1, std::f64::consts::TAU))
                },
                env_dim,
                acquisition: AcquisitionSpec::TUNED,
                hyper: if settings == Settings::Fixed {
                    Hyperparameters::Fixed
                } else {
                    Hyperparameters::Fit {
                        fit: tuned_fit(&authors_log, 17),
                        schedule: RefitSchedule { first: 40 },
                    }
                },
                fit_grid: 4,
            },
        }
    }
}

/// The kernel columns a checkpoint's DIRECT searches share, at most (16 MiB, within the room
/// [`crate::experiment::limits::RUN_BASE_BYTES`] leaves a run beyond its matrices): about 5,000
/// distinct points at n = 400, all of them; fewer at larger n, the first ones (DIRECT's coarse
/// lattice, where most searches meet).
const SHARED_CROSS_BYTES: usize = 16 << 20;

/// FCPS-BO in the registry: paired with BO-CPS in the report.
pub const ENTRY: MethodEntry = MethodEntry {
    name: "fcps",
    about: "FCPS-BO: impact points re-scored per target, GP of reward over (s^e, θ)",
    settings: &[Settings::Authors, Settings::Tuned],
    default_settings: Settings::Authors,
    baseline: Some("bocps"),
    chooses: Chooses::Nothing,
    build,
    // Peak RSS over 1,500 episodes (paper world, analytic physics) less a 20-episode run: 32
    // (authors) and 66 (tuned: a refit builds its own kernel matrix and factor) bytes per n²; half
    // again for the factor's capacity step.
    bytes_per_point2: 100.0,
    own_params: &[],
};

fn build(s: &Setup<'_>) -> Result<Box<dyn Learner>, LearnerError> {
    let mut c = FcpsConfig::new(s.settings, &s.world.env_length_scales());
    s.overrides
        .apply(&mut c.acquisition, &mut c.gp, &mut c.hyper);
    Ok(Box::new(Fcps::new(
        c,
        s.world.launch,
        s.world.targets,
        s.world.reward,
    )?))
}

/// The FCPS-BO learner.
#[derive(Clone)]
pub struct Fcps {
    config: FcpsConfig,
    /// The launch box (the azimuth periodic unless the settings keep it plain).
    sbox: SearchBox,
    targets: TargetBox,
    reward: RewardWeights,
    shots: Vec<StoredShot>,
    /// GP over (s^e, θ) (its own outputs are unused: every query brings its own).
    gp: Gp,
    /// Its hyperparameter refits.
    refits: super::Refits,
}

impl Fcps {
    /// A learner with no shots.
    pub fn new(
        config: FcpsConfig,
        bounds: LaunchBounds,
        targets: TargetBox,
        reward: RewardWeights,
    ) -> Result<Self, LearnerError> {
        let gp = Gp::new(config.gp.clone(), &[], DMatrix::zeros(0, 0))?;
        Ok(Self {
            sbox: search_box(&bounds, &config.acquisition),
            config,
            targets,
            reward,
            shots: Vec::new(),
            gp,
            refits: super::Refits::default(),
        })
    }

    /// The stored shots.
    pub fn shots(&self) -> &[StoredShot] {
        &self.shots
    }

    /// The shared GP (inputs (s^e, θ)).
    pub fn gp(&self) -> &Gp {
        &self.gp
    }

    /// The launch box it searches.
    pub fn search_box(&self) -> &SearchBox {
        &self.sbox
    }

    /// Its configuration.
    pub fn config(&self) -> &FcpsConfig {
        &self.config
    }

    /// Fits that failed so far.
    pub fn fit_failures(&self) -> usize {
        self.refits.failures()
    }

    /// Every stored shot re-scored for each target: n × t.
    pub fn rescored(&self, targets: &[TargetContext]) -> DMatrix<f64> {
        DMatrix::from_fn(self.shots.len(), targets.len(), |i, c| {
            let s = &self.shots[i];
            self.reward.reward(&targets[c], s.impact_xy, &s.commanded)
        })
    }

    /// The posterior for `targets` against the shared factor.
    pub fn outputs_for(&self, targets: &[TargetContext]) -> Outputs {
        self.gp.alpha_for(&self.rescored(targets))
    }

    /// Refits the hyperparameters on the summed marginal likelihood of a fixed target grid's
    /// re-scored rewards, then refactors. A failed fit keeps the old ones.
    fn refit(&mut self, fit: &crate::gp::FitSpec) -> Result<(), LearnerError> {
        let grid = self.targets.grid(self.config.fit_grid);
        let y = self.rescored(&grid);
        let outputs = DMatrix::zeros(self.shots.len(), 0);
        self.refits.refit(&mut self.gp, &y, outputs, fit)?;
        self.config.gp = self.gp.spec().clone();
        Ok(())
    }

    fn acq<'a>(
        &'a self,
        outputs: &'a Outputs,
        column: usize,
        env: &'a [f64],
        acq: Acquisition,
    ) -> ThetaAcquisition<'a> {
        ThetaAcquisition {
            gp: &self.gp,
            outputs,
            column,
            prefix: env.to_vec(),
            acq,
            noise_var: self.config.gp.noise_sd.powi(2),
            shared: None,
        }
    }

    /// Greedy launches for targets sharing one environment context.
    fn greedy_in_env(
        &self,
        env: &[f64],
        targets: &[TargetContext],
        shared_bytes: usize,
        rng: &mut dyn Rng,
    ) -> Vec<Launch> {
        let outputs = self.outputs_for(targets);
        let column = |c: usize| Outputs {
            means: vec![outputs.means[c]],
            alpha_t: outputs.alpha_t.rows(c, 1).into_owned(),
        };
        match self.config.acquisition.greedy_search {
            // One batched prediction scores the candidates for every target at once.
            Search::Polished {
                candidates,
                polish,
                iters,
            } => {
                let cands = uniform_points(&self.sbox, None, 1.0, candidates.max(1), rng);
                let Ok(mean) = self.gp.mean_for(&outputs, &prefixed(env, &cands, 3)) else {
                    return vec![to_launch(&cands); targets.len()];
                };
                (0..targets.len())
                    .map(|c| {
                        let values: Vec<f64> = mean.row(c).iter().copied().collect();
                        let single = column(c);
                        let acq = self.acq(&single, 0, env, Acquisition::Mean);
                        to_launch(&polish_best(&acq, &self.sbox, &values, &cands, polish, iters).0)
                    })
                    .collect()
            }
            // The authors' DIRECT searches meet at many points of DIRECT's lattice, whose kernel
            // columns are computed once for all targets; random points (the random-budget
            // comparison) would never meet, and are not kept.
            search => {
                let on_lattice = matches!(
                    search,
                    Search::DirectPolished { .. } | Search::DirectTwice { .. }
                );
                let shared = on_lattice.then(|| CrossCache::new(&self.gp, shared_bytes));
                (0..targets.len())
                    .map(|c| {
                        let single = column(c);
                        let mut acq = self.acq(&single, 0, env, Acquisition::Mean);
                        acq.shared = shared.as_ref();
                        to_launch(&maximise(&acq, &self.sbox, &search, &[], rng).0)
                    })
                    .collect()
            }
        }
    }
}

impl Learner for Fcps {
    fn name(&self) -> &'static str {
        "fcps"
    }

    fn choose(&mut self, drawn: &Context, rng: &mut dyn Rng) -> Result<Choice, LearnerError> {
        let outputs = self.outputs_for(std::slice::from_ref(&drawn.target));
        let spec = self.config.acquisition;
        let acq = self.acq(&outputs, 0, &drawn.env.0, spec.training);
        let launch = to_launch(&maximise(&acq, &self.sbox, &spec.training_search, &[], rng).0);
        Ok(Choice {
            ctx: drawn.clone(),
            launch,
        })
    }

    fn observe(&mut self, ctx: &Context, shot: &Shot, _reward: f64) -> Result<(), LearnerError> {
        check_env(ctx, self.config.env_dim)?;
        let y = vec![0.0; self.gp.n_outputs()];
        self.gp
            .append(&prefixed(&ctx.env.0, &to_array(&shot.commanded), 3), &y)?;
        self.shots.push(StoredShot {
            env: ctx.env.0.clone(),
            commanded: shot.commanded,
            impact_xy: shot.flight.impact_xy(),
        });
        if let Some(fit) = self.config.hyper.due(self.shots.len()) {
            let fit = fit.clone();
            self.refit(&fit)?;
        }
        Ok(())
    }

    fn greedy(&self, ctx: &Context, rng: &mut dyn Rng) -> Launch {
        self.greedy_many(std::slice::from_ref(ctx), rng)[0]
    }

    fn greedy_many(&self, ctxs: &[Context], rng: &mut dyn Rng) -> Vec<Launch> {
        super::by_environment(ctxs, |env, targets| {
            self.greedy_in_env(env, targets, SHARED_CROSS_BYTES, rng)
        })
    }

    fn surfaces(&self) -> &'static [SurfaceSpec] {
        REWARD_SURFACES
    }

    fn inspect(&self, ctx: &Context, thetas: &[f64]) -> Result<Inspection, LearnerError> {
        let outputs = self.outputs_for(std::slice::from_ref(&ctx.target));
        let p = self
            .gp
            .predict_for(&outputs, &prefixed(&ctx.env.0, thetas, 3))
            .map_err(LearnerError::Inspect)?;
        let acq = self.config.acquisition.training;
        Ok(Inspection {
            values: vec![
                p.mean.row(0).iter().copied().collect(),
                p.var_latent.iter().map(|v| v.sqrt()).collect(),
                (0..p.var_latent.len())
                    .map(|j| acq.value(p.mean[(0, j)], p.var_latent[j], p.noise_var))
                    .collect(),
            ],
        })
    }

    fn n_observed(&self) -> usize {
        self.shots.len()
    }

    fn models(&self) -> Vec<super::ModelState> {
        vec![super::ModelState::of("reward", &self.gp)]
    }

    fn snapshot(&self) -> Box<dyn Learner> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::{Fcps, FcpsConfig, SHARED_CROSS_BYTES};
    use crate::learner::{Context, Learner, Settings, by_environment};
    use crate::sim::Physics;
    use crate::task::{EnvContext, TargetContext};
    use crate::world::World;

    /// The authors' greedy DIRECT searches of a checkpoint share the kernel columns of the points
    /// where they meet, and end where searches computing every column end, bit for bit: in paper
    /// world 2 after 30 and 120 shots, in `powder` for the grid in three environments at once, and
    /// with a budget that keeps only some of the columns. Fails if a shared column were another
    /// point's or another environment's, or sharing moved a value.
    #[test]
    fn shared_kernel_columns_change_no_greedy_search() {
        let check = |learner: &Fcps, grid: &[Context], what: &str| {
            let kept = learner.gp.len() * 8 * 300;
            for bytes in [SHARED_CROSS_BYTES, kept] {
                let run = |bytes: usize| {
                    let mut rng = ChaCha8Rng::seed_from_u64(5);
                    by_environment(grid, |env, targets| {
                        learner.greedy_in_env(env, targets, bytes, &mut rng)
                    })
                };
                assert_eq!(run(bytes), run(0), "{what}, {bytes} bytes");
            }
        };
        for (name, shots) in [("paper", 30), ("paper", 120), ("powder", 60)] {
            let w = World::load(name, 2).unwrap_or_else(|e| panic!("{e}"));
            let config = FcpsConfig::new(Settings::Authors, &w.env_length_scales());
            let mut learner =
                Fcps::new(config, w.launch, w.targets, w.reward).unwrap_or_else(|e| panic!("{e}"));
            let sim = Physics::Analytic.backend(&w);
            for (k, l) in crate::sim::parity::random_launches(&w.launch, shots, 8)
                .iter()
                .enumerate()
            {
                let env = match &w.environment {
                    Some(_) => EnvContext(vec![0.8 + 0.1 * (k % 5) as f64]),
                    None => EnvContext::default(),
                };
                let shot = sim
                    .shoot_noise_free(&w, l, &env)
                    .unwrap_or_else(|e| panic!("{e}"));
                let target = TargetContext { x_m: 1.0, y_m: 2.0 };
                learner
                    .observe(&Context { target, env }, &shot, 0.0)
                    .unwrap_or_else(|e| panic!("{e}"));
            }
            let grid = w.evaluation_contexts(if name == "powder" { 4 } else { 8 });
            check(&learner, &grid, &format!("{name}, {shots} shots"));
        }
    }
}
