//! Learners: one ask/tell trait ([`Learner`]), BO-CPS ([`bocps`]) and FCPS-BO ([`fcps`]), the
//! [`registry`] of methods; acquisition functions ([`acquisition`]) and their optimiser
//! ([`optimise`]) apart from them, as the models ([`crate::gp`]) are.
//!
//! Fed by the episode loop (the context the world drew, then the shot and its reward); feeds it
//! the context to train in and the launch. A learner never sees the hills: only contexts,
//! launches, impact points and rewards.

pub mod aces;
pub mod acquisition;
pub mod active;
pub mod bocps;
pub mod direct;
pub mod entropy;
pub mod fcps;
pub mod fcps_active;
pub mod lockstep;
pub mod method;
pub mod optimise;
pub mod outcome;
pub mod registry;
mod theta_acq;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::gp::{Gp, GpError};
use crate::sim::Shot;
pub use crate::task::Context;
use crate::task::Launch;

/// What a learner chose for one training episode: the context to train in (the drawn one, for a
/// passive learner) and the launch.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    /// The context the shot is made and scored in.
    pub ctx: Context,
    /// The commanded launch.
    pub launch: Launch,
}

/// How a surface's values become colours: the viewer's panel convention (image, scale, title).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scale {
    /// From the smallest to the largest value of each image.
    Auto,
    /// A fixed range (e.g. `[0, 1]` for a probability); values outside are clamped.
    Fixed {
        /// The value drawn darkest.
        lo: f64,
        /// The value drawn brightest.
        hi: f64,
    },
}

/// A surface a learner offers for inspection: a named function of θ for a context.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceSpec {
    /// Entity-path name (`posterior/NAME/…`): lower case, no `/`.
    pub name: &'static str,
    /// The panel's title.
    pub title: &'static str,
    /// Colour scale of its image.
    pub scale: Scale,
}

/// The surfaces of a learner that models the reward with a GP: posterior mean and sd of the
/// reward, and the training acquisition.
pub const REWARD_SURFACES: &[SurfaceSpec] = &[
    SurfaceSpec {
        name: "mean",
        title: "posterior mean of reward (azimuth → , elevation ↑)",
        scale: Scale::Auto,
    },
    SurfaceSpec {
        name: "sd",
        title: "posterior sd of reward",
        scale: Scale::Auto,
    },
    SurfaceSpec {
        name: "acquisition",
        title: "acquisition (UCB)",
        scale: Scale::Auto,
    },
];

/// What a learner shows of itself at a set of launches for a context: one value per θ for each
/// of its [`Learner::surfaces`], in that order.
#[derive(Debug, Clone, PartialEq)]
pub struct Inspection {
    /// Values per surface, each one per θ.
    pub values: Vec<Vec<f64>>,
}

impl Inspection {
    /// The values of the surface named `name` among `specs` (the learner's surfaces).
    pub fn get<'a>(&'a self, specs: &[SurfaceSpec], name: &str) -> Option<&'a [f64]> {
        let k = specs.iter().position(|s| s.name == name)?;
        self.values.get(k).map(Vec::as_slice)
    }
}

/// One of a learner's models as it stands: its name (`reward`, `impact`), how many shots it
/// holds and its hyperparameters (kernel, noise, prior mean, input scaling).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelState {
    /// What it models.
    pub name: String,
    /// Training points.
    pub n: usize,
    /// Its hyperparameters.
    pub spec: crate::gp::GpSpec,
}

impl ModelState {
    /// `gp` under `name`.
    pub fn of(name: &str, gp: &Gp) -> Self {
        Self {
            name: name.to_string(),
            n: gp.len(),
            spec: gp.spec().clone(),
        }
    }
}

/// A learner failed (its model could not absorb a shot).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LearnerError {
    /// The GP refused the data.
    #[error("learner's GP: {0}")]
    Gp(#[from] GpError),
    /// An inspection could not be computed.
    #[error("inspecting the learner: {0}")]
    Inspect(GpError),
    /// An environment context of the wrong dimension.
    #[error("environment context has {got} values, the learner was built for {expected}")]
    EnvDimension {
        /// The learner's.
        expected: usize,
        /// Given.
        got: usize,
    },
}

/// Checks a context's environment dimension.
pub(crate) fn check_env(ctx: &Context, expected: usize) -> Result<(), LearnerError> {
    if ctx.env.0.len() == expected {
        Ok(())
    } else {
        Err(LearnerError::EnvDimension {
            expected,
            got: ctx.env.0.len(),
        })
    }
}

/// Warm-started hyperparameter refits, as every fitted learner does them: the first fit starts from
/// the spec's own hyperparameters, each later one from the last fit's; a fit that fails keeps the
/// model as it was and is counted.
#[derive(Debug, Clone, Default)]
pub(crate) struct Refits {
    warm: Option<Vec<f64>>,
    failures: usize,
}

impl Refits {
    /// Fits `gp`'s hyperparameters on the outputs `y` at its inputs, then replaces `gp` by the same
    /// inputs conditioned on `outputs` under the fitted spec.
    pub(crate) fn refit(
        &mut self,
        gp: &mut Gp,
        y: &nalgebra::DMatrix<f64>,
        outputs: nalgebra::DMatrix<f64>,
        fit: &crate::gp::FitSpec,
    ) -> Result<(), GpError> {
        let warm = self
            .warm
            .clone()
            .unwrap_or_else(|| crate::gp::fit::spec_log_params(gp.spec()));
        match crate::gp::fit::fit_data(gp.spec(), gp.inputs_scaled(), y, fit, Some(&warm)) {
            Ok(out) => {
                self.warm = Some(out.log_params);
                let x = gp.inputs_scaled().to_vec();
                *gp = Gp::new_scaled(out.spec, &x, outputs)?;
            }
            Err(_) => self.failures += 1,
        }
        Ok(())
    }

    /// Fits that failed so far.
    pub(crate) fn failures(&self) -> usize {
        self.failures
    }
}

/// Launches for `ctxs` from `per_env`, which is called once per distinct environment context (in
/// order of first appearance) with the targets that share it: learners whose prediction does not
/// depend on the target batch a checkpoint's targets this way.
pub(crate) fn by_environment(
    ctxs: &[Context],
    mut per_env: impl FnMut(&[f64], &[crate::task::TargetContext]) -> Vec<Launch>,
) -> Vec<Launch> {
    let mut out: Vec<Option<Launch>> = vec![None; ctxs.len()];
    for i in 0..ctxs.len() {
        if out[i].is_some() {
            continue;
        }
        let members: Vec<usize> = (i..ctxs.len())
            .filter(|&j| out[j].is_none() && ctxs[j].env == ctxs[i].env)
            .collect();
        let targets: Vec<crate::task::TargetContext> =
            members.iter().map(|&j| ctxs[j].target).collect();
        for (&j, l) in members.iter().zip(per_env(&ctxs[i].env.0, &targets)) {
            out[j] = Some(l);
        }
    }
    out.into_iter().flatten().collect()
}

/// Each `width`-value row of `rows` with `prefix` in front (row-major).
pub(crate) fn prefixed(prefix: &[f64], rows: &[f64], width: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(rows.len() / width * (prefix.len() + width));
    for r in rows.chunks_exact(width) {
        out.extend_from_slice(prefix);
        out.extend_from_slice(r);
    }
    out
}

/// The two settings every method has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Settings {
    /// The authors' settings (DESIGN.md): fixed hyperparameters in their raw units, zero prior
    /// mean, κ = 1 with σ including noise, SE kernel, non-periodic azimuth, DIRECT-sized budgets.
    Authors,
    /// This project's: periodic azimuth, gradient-polished acquisition (see each method).
    Tuned,
    /// This project's with the hyperparameters held at their starting values (no fit).
    Fixed,
}

impl Settings {
    /// Every settings, in the order flags and reports list them.
    pub const ALL: [Settings; 3] = [Settings::Authors, Settings::Tuned, Settings::Fixed];

    /// Name in flags and files.
    pub fn name(self) -> &'static str {
        match self {
            Settings::Authors => "authors",
            Settings::Tuned => "tuned",
            Settings::Fixed => "fixed",
        }
    }

    /// One line on what they are (for help texts).
    pub fn about(self) -> &'static str {
        match self {
            Settings::Authors => {
                "the authors' settings: fixed hyperparameters in their raw units, zero prior mean, UCB with κ = 1 and σ including noise, SE kernel, DIRECT-sized budgets"
            }
            Settings::Tuned => {
                "this project's: periodic azimuth, gradient-polished acquisition, fitted hyperparameters"
            }
            Settings::Fixed => {
                "this project's, the hyperparameters held at their starting values (no fit)"
            }
        }
    }

    /// The settings these are compared against in the report (tuned against the authors', fixed
    /// against tuned).
    pub fn baseline(self) -> Option<Settings> {
        match self {
            Settings::Authors => None,
            Settings::Tuned => Some(Settings::Authors),
            Settings::Fixed => Some(Settings::Tuned),
        }
    }
}

/// An ask/tell contextual policy-search learner.
pub trait Learner: Send {
    /// Short name, e.g. `fcps`.
    fn name(&self) -> &'static str;

    /// A training episode: the context to train in and the launch to try there (exploration
    /// allowed). `drawn` is the context the world drew for the episode; a passive learner trains
    /// in it, an active one may choose its own (ACES the whole context, active FCPS-BO the
    /// environment part). Not called for the random initial shots.
    fn choose(&mut self, drawn: &Context, rng: &mut dyn Rng) -> Result<Choice, LearnerError>;

    /// Absorbs the shot made in `ctx` and its reward.
    fn observe(&mut self, ctx: &Context, shot: &Shot, reward: f64) -> Result<(), LearnerError>;

    /// The launch believed best in `ctx` (argmax of the posterior mean).
    fn greedy(&self, ctx: &Context, rng: &mut dyn Rng) -> Launch;

    /// Greedy launches for many contexts (learners that share work across targets override it).
    fn greedy_many(&self, ctxs: &[Context], rng: &mut dyn Rng) -> Vec<Launch> {
        ctxs.iter().map(|c| self.greedy(c, rng)).collect()
    }

    /// The surfaces [`Learner::inspect`] computes, in its order (the viewer draws one panel each).
    fn surfaces(&self) -> &'static [SurfaceSpec];

    /// Each of [`Learner::surfaces`] at each θ (row-major m × 3) for `ctx`.
    fn inspect(&self, ctx: &Context, thetas: &[f64]) -> Result<Inspection, LearnerError>;

    /// The impact points (x, y) it predicts for `launches` in `ctxs` (one each), if it models
    /// impacts (the outcome learner); `None` for a learner of rewards.
    fn predicted_impacts(&self, _ctxs: &[Context], _launches: &[Launch]) -> Option<Vec<[f64; 2]>> {
        None
    }

    /// The impact point it predicts for `launch` in `ctx` (latent: without the launch noise)
    /// and its sd per coordinate, if it models impacts (the outcome learner); `None` for a
    /// learner of rewards.
    fn impact_prediction(&self, _ctx: &Context, _launch: &Launch) -> Option<([f64; 2], f64)> {
        None
    }

    /// The models it holds now, each with its hyperparameters (what a run's saved policy
    /// records of it, and checks when it is loaded back); empty for a learner without one.
    fn models(&self) -> Vec<ModelState> {
        Vec::new()
    }

    /// Shots observed so far.
    fn n_observed(&self) -> usize;

    /// A copy of the learner as it is now (the viewer inspects copies off the loop's thread).
    fn snapshot(&self) -> Box<dyn Learner>;
}

/// The launch box a learner searches: the azimuth periodic, or plain when the acquisition says so
/// (the authors').
pub fn search_box(
    bounds: &crate::task::LaunchBounds,
    acquisition: &acquisition::AcquisitionSpec,
) -> optimise::SearchBox {
    let b = optimise::SearchBox::launch(bounds);
    if acquisition.wrap_azimuth {
        b
    } else {
        b.plain()
    }
}

/// The fit used by the tuned settings: each log-parameter within ±1.2 (a factor of 3.3) of its
/// centre (the authors' value, or a sweep's), the noise sd within [0.01, 0.3] m-reward units, a
/// log-normal prior of sd 0.5 centred there (MAP), the warm start plus one seeded start, 30 L-BFGS iterations.
/// Measured: with a box of e^±3 the fit at 40 shots picks length scales at the floor and a signal sd
/// at the ceiling — white noise, which the marginal likelihood prefers for rewards this spread
/// on few shots — and the greedy policy collapses until the next refit.
pub fn tuned_fit(centre_log_params: &[f64], seed: u64) -> crate::gp::FitSpec {
    let n = centre_log_params.len();
    let mut log_bounds: Vec<[f64; 2]> = centre_log_params
        .iter()
        .map(|&p| [p - 1.2, p + 1.2])
        .collect();
    log_bounds[n - 1] = [0.01_f64.ln(), 0.3_f64.ln()];
    crate::gp::FitSpec {
        log_bounds,
        priors: centre_log_params
            .iter()
            .map(|&mu| Some(crate::gp::LogNormalPrior { mu, sd: 0.5 }))
            .collect(),
        starts: 1,
        max_iters: 30,
        seed,
    }
}
