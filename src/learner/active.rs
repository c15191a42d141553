//! The active learners' shared shape: a passive learner's model and greedy policy, with the
//! training query chosen by entropy search ([`super::entropy`]) instead of UCB. Active FCPS-BO
//! ([`super::fcps_active`]) chooses θ and the environment context; ACES ([`super::aces`]) the
//! whole context and θ. Each supplies its model through [`EsModel`].

use rand::Rng;

use rand::RngExt;

use super::entropy::{EntropySearch, EsSpec, NegLoss};
use super::method::{Chooses, MethodEntry};
use super::optimise::{SearchBox, maximise, to_launch};
use super::{
    Choice, Context, Inspection, Learner, LearnerError, REWARD_SURFACES, Scale, SurfaceSpec,
};
use crate::gp::{Gp, Outputs};
use crate::sim::Shot;
use crate::task::{EnvContext, Interval, Launch, TargetContext};
use crate::world::{Environment, TargetBox, World};

/// What entropy search needs of a passive learner's model.
pub trait EsModel: Learner + Clone + 'static {
    /// The GP whose p_opt is searched.
    fn es_gp(&self) -> &Gp;
    /// The θ box it searches.
    fn theta_box(&self) -> &SearchBox;
    /// The outputs for representer contexts and, per context, its GP-input prefix and column.
    fn representer_outputs(&self, ctxs: &[Context]) -> (Outputs, Vec<(Vec<f64>, usize)>);
}

/// What an active learner shows: the reward's posterior mean and sd (its passive model's), and
/// p_opt of the episode's entropy search.
pub const ACTIVE_SURFACES: &[SurfaceSpec] = &[
    REWARD_SURFACES[0],
    REWARD_SURFACES[1],
    SurfaceSpec {
        name: "p_opt",
        title: "p_opt of the nearest representer context (each representer's mass at its nearest pixel, any speed)",
        scale: Scale::Auto,
    },
];

/// A passive model whose training queries are chosen by entropy search.
#[derive(Clone)]
pub struct Active<M> {
    name: &'static str,
    inner: M,
    spec: EsSpec,
    chooses: Chooses,
    targets: TargetBox,
    environment: Option<Environment>,
    last: Option<LastSearch>,
}

impl<M: EsModel> Active<M> {
    /// `inner` as the registry's `entry` (its name, and what it chooses: the environment or the
    /// whole context), choosing by `spec` in `world`'s target square and environment.
    pub fn new(entry: &MethodEntry, inner: M, spec: EsSpec, world: &World) -> Self {
        Self {
            name: entry.name,
            inner,
            spec,
            chooses: entry.chooses,
            targets: world.targets,
            environment: world.environment,
            last: None,
        }
    }

    /// The passive model inside.
    pub fn inner(&self) -> &M {
        &self.inner
    }

    /// The episode's representer contexts, their p_opt and the query of the last training
    /// choice.
    pub fn last_search(&self) -> Option<&LastSearch> {
        self.last.as_ref()
    }

    /// p_opt of the last search's representer context nearest `ctx` (target and environment,
    /// each over its range), each representer's mass put on the θ of `thetas` nearest it in
    /// elevation and azimuth (over the box's widths); zeros before the first search.
    fn p_opt_image(&self, ctx: &Context, thetas: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; thetas.len() / 3];
        let Some(last) = &self.last else {
            return out;
        };
        let t = &self.targets;
        let env = self
            .environment
            .as_ref()
            .map(Environment::bounds)
            .unwrap_or_default();
        let far = |c: &Context| -> f64 {
            let mut d = ((c.target.x_m - ctx.target.x_m) / t.x_m.width().max(1e-12)).powi(2)
                + ((c.target.y_m - ctx.target.y_m) / t.y_m.width().max(1e-12)).powi(2);
            for ((a, b), iv) in c.env.0.iter().zip(&ctx.env.0).zip(&env) {
                d += ((a - b) / iv.width().max(1e-12)).powi(2);
            }
            d
        };
        let Some((_, reps, p)) = last
            .contexts
            .iter()
            .min_by(|a, b| far(&a.0).total_cmp(&far(&b.0)))
        else {
            return out;
        };
        let tb = self.inner.theta_box();
        let (we, wa) = (tb.width(0).max(1e-12), tb.width(1).max(1e-12));
        for (r, pr) in reps.chunks_exact(3).zip(p) {
            let nearest = thetas
                .chunks_exact(3)
                .enumerate()
                .map(|(k, th)| {
                    (
                        k,
                        ((th[0] - r[0]) / we).powi(2) + ((th[1] - r[1]) / wa).powi(2),
                    )
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((k, _)) = nearest {
                out[k] += pr;
            }
        }
        out
    }

    /// The intervals of the context part of a query.
    fn context_intervals(&self) -> Vec<Interval> {
        let env = self
            .environment
            .as_ref()
            .map(Environment::bounds)
            .unwrap_or_default();
        match self.chooses {
            Chooses::Context => [self.targets.x_m, self.targets.y_m]
                .into_iter()
                .chain(env)
                .collect(),
            Chooses::Environment => env,
            Chooses::Nothing => Vec::new(),
        }
    }

    /// The context a query (GP input) trains in.
    fn query_context(&self, drawn: &Context, q: &[f64], k: usize) -> Context {
        match self.chooses {
            Chooses::Context => Context {
                target: TargetContext {
                    x_m: q[0],
                    y_m: q[1],
                },
                env: EnvContext(q[2..k].to_vec()),
            },
            Chooses::Environment => Context {
                target: drawn.target,
                env: EnvContext(q[..k].to_vec()),
            },
            Chooses::Nothing => drawn.clone(),
        }
    }
}

impl<M: EsModel> Learner for Active<M> {
    fn name(&self) -> &'static str {
        self.name
    }

    fn choose(&mut self, drawn: &Context, rng: &mut dyn Rng) -> Result<Choice, LearnerError> {
        let ctxs: Vec<Context> = (0..self.spec.contexts)
            .map(|_| random_context(&self.targets, self.environment.as_ref(), rng))
            .collect();
        let (outputs, pairs) = self.inner.representer_outputs(&ctxs);
        let theta = self.inner.theta_box().clone();
        let es = EntropySearch::new(self.inner.es_gp(), outputs, &pairs, &theta, self.spec, rng)?;
        let intervals = self.context_intervals();
        let qbox = query_box(&intervals, &theta);
        let (q, _) = maximise(&NegLoss { es: &es }, &qbox, &self.spec.search, &[], rng);
        let k = intervals.len();
        let ctx = self.query_context(drawn, &q, k);
        let launch = to_launch(&q[k..]);
        self.last = Some(LastSearch::of(&es, &ctxs, q));
        Ok(Choice { ctx, launch })
    }

    fn observe(&mut self, ctx: &Context, shot: &Shot, reward: f64) -> Result<(), LearnerError> {
        self.inner.observe(ctx, shot, reward)
    }

    fn greedy(&self, ctx: &Context, rng: &mut dyn Rng) -> Launch {
        self.inner.greedy(ctx, rng)
    }

    fn greedy_many(&self, ctxs: &[Context], rng: &mut dyn Rng) -> Vec<Launch> {
        self.inner.greedy_many(ctxs, rng)
    }

    fn surfaces(&self) -> &'static [SurfaceSpec] {
        ACTIVE_SURFACES
    }

    fn inspect(&self, ctx: &Context, thetas: &[f64]) -> Result<Inspection, LearnerError> {
        let mut values = self.inner.inspect(ctx, thetas)?.values;
        values.truncate(2);
        values.push(self.p_opt_image(ctx, thetas));
        Ok(Inspection { values })
    }

    fn impact_prediction(&self, ctx: &Context, launch: &Launch) -> Option<([f64; 2], f64)> {
        self.inner.impact_prediction(ctx, launch)
    }

    fn models(&self) -> Vec<super::ModelState> {
        self.inner.models()
    }

    fn n_observed(&self) -> usize {
        self.inner.n_observed()
    }

    fn snapshot(&self) -> Box<dyn Learner> {
        Box::new(self.clone())
    }
}

/// A context drawn uniformly from the target square and the environment's range (a representer
/// context of one episode).
pub fn random_context(
    targets: &crate::world::TargetBox,
    environment: Option<&crate::world::Environment>,
    rng: &mut dyn Rng,
) -> Context {
    let target = crate::task::TargetContext {
        x_m: rng.random_range(targets.x_m.min..=targets.x_m.max),
        y_m: rng.random_range(targets.y_m.min..=targets.y_m.max),
    };
    let env = environment.map_or_else(crate::task::EnvContext::default, |e| e.draw(rng));
    Context { target, env }
}

/// The box a query is searched in: the chosen context's intervals, then the launch box.
pub fn query_box(context: &[crate::task::Interval], theta: &SearchBox) -> SearchBox {
    SearchBox {
        lo: context
            .iter()
            .map(|i| i.min)
            .chain(theta.lo.iter().copied())
            .collect(),
        hi: context
            .iter()
            .map(|i| i.max)
            .chain(theta.hi.iter().copied())
            .collect(),
        periodic: context
            .iter()
            .map(|_| false)
            .chain(theta.periodic.iter().copied())
            .collect(),
    }
}

/// What an active learner keeps of its last entropy search for inspection: per representer
/// context its context, representers (θ) and p_opt over them, and the query chosen.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LastSearch {
    /// Per representer context: the context, its representers' θ (row-major R × 3) and p_opt.
    pub contexts: Vec<(Context, Vec<f64>, Vec<f64>)>,
    /// The query chosen (GP input).
    pub query: Vec<f64>,
}

impl LastSearch {
    /// From an episode's search over representer `contexts` and the query it chose.
    pub fn of(es: &EntropySearch<'_>, contexts: &[Context], query: Vec<f64>) -> Self {
        Self {
            contexts: es
                .contexts
                .iter()
                .zip(contexts)
                .map(|(b, c)| {
                    let d = b.points.len() / b.p_opt.len().max(1);
                    let thetas = b
                        .points
                        .chunks_exact(d.max(1))
                        .flat_map(|p| p[d - 3..].iter().copied())
                        .collect();
                    (c.clone(), thetas, b.p_opt.clone())
                })
                .collect(),
            query,
        }
    }
}
