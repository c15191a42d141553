//! Active FCPS-BO (the paper's third curve): FCPS-BO's model and greedy policy, the training θ
//! (and the environment context, where the world has one) chosen by entropy search over p_opt of
//! random representer targets ([`super::active`], [`super::entropy`]). The target of a training
//! episode does not matter — every shot is re-scored for every target — so it keeps the drawn
//! one. Each representer target's re-scored GP (all sharing one factor) fantasises its own reward
//! at the query independently, the authors' approximation, kept under both settings.

use super::active::{Active, EsModel};
use super::entropy::EsSpec;
use super::fcps::{Fcps, FcpsConfig};
use super::method::{Chooses, MethodEntry, Setup};
use super::optimise::SearchBox;
use super::{Context, Learner, LearnerError, Settings};
use crate::gp::{Gp, Outputs};
use crate::task::TargetContext;

/// Active FCPS-BO in the registry: paired with passive FCPS-BO in the report.
pub const ENTRY: MethodEntry = MethodEntry {
    name: "fcps-active",
    about: "active FCPS-BO: FCPS-BO with θ (and s^e) chosen by entropy search over 10 representer targets",
    settings: &[Settings::Authors, Settings::Tuned],
    default_settings: Settings::Authors,
    baseline: Some("fcps"),
    chooses: Chooses::Environment,
    build,
    // FCPS-BO's 100, and the representers' K(X, R) and W K(X, R), linear in n (10 contexts × 200
    // representers × 2 × 8 bytes per training point: 32 B per n² at 1,000 episodes, less beyond;
    // measured: a 300-episode tuned run peaks at 51.5 MB).
    bytes_per_point2: 140.0,
    own_params: &[],
};

/// The entropy search of each settings ([`EsSpec::of`]): 10 representer targets, all in each
/// loss.
pub fn es_spec(settings: Settings) -> EsSpec {
    EsSpec::of(settings, 10, None)
}

fn build(s: &Setup<'_>) -> Result<Box<dyn Learner>, LearnerError> {
    let mut c = FcpsConfig::new(s.settings, &s.world.env_length_scales());
    s.overrides
        .apply(&mut c.acquisition, &mut c.gp, &mut c.hyper);
    let inner = Fcps::new(c, s.world.launch, s.world.targets, s.world.reward)?;
    Ok(Box::new(Active::new(
        &ENTRY,
        inner,
        es_spec(s.settings),
        s.world,
    )))
}

impl EsModel for Fcps {
    fn es_gp(&self) -> &Gp {
        self.gp()
    }

    fn theta_box(&self) -> &SearchBox {
        self.search_box()
    }

    fn representer_outputs(&self, ctxs: &[Context]) -> (Outputs, Vec<(Vec<f64>, usize)>) {
        let targets: Vec<TargetContext> = ctxs.iter().map(|c| c.target).collect();
        let pairs = ctxs
            .iter()
            .enumerate()
            .map(|(i, c)| (c.env.0.clone(), i))
            .collect();
        (self.outputs_for(&targets), pairs)
    }
}
