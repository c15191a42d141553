//! ACES (Metzen 2015, "Active contextual entropy search"): BO-CPS's model and greedy policy, the
//! training context (target and environment) and θ chosen together by entropy search over p_opt
//! of 20 random representer contexts, of which the 8 nearest the query (in the kernel's metric)
//! enter its loss ([`super::active`], [`super::entropy`]). Not in the paper's Figure 1b: an
//! addition. It picks its own training targets, so its training regret is measured against an
//! oracle of its own contexts.

use super::active::{Active, EsModel};
use super::bocps::{Bocps, BocpsConfig};
use super::entropy::EsSpec;
use super::method::{Chooses, MethodEntry, Setup};
use super::optimise::SearchBox;
use super::{Context, Learner, LearnerError, Settings};
use crate::gp::{Gp, Outputs};

/// ACES in the registry: paired with BO-CPS in the report.
pub const ENTRY: MethodEntry = MethodEntry {
    name: "aces",
    about: "ACES: BO-CPS with the training context and θ chosen by entropy search",
    settings: &[Settings::Authors, Settings::Tuned],
    default_settings: Settings::Authors,
    baseline: Some("bocps"),
    chooses: Chooses::Context,
    build,
    // BO-CPS's 100, and the representers' K(X, R) and W K(X, R), linear in n (20 contexts × 200
    // representers × 2 × 8 bytes per training point: 64 B per n² at 1,000 episodes, less beyond;
    // measured: a 300-episode tuned run peaks at 57.8 MB, 21 MB above a 20-episode one).
    bytes_per_point2: 170.0,
    own_params: &[],
};

/// The entropy search of each settings ([`EsSpec::of`]): 20 representer contexts, the 8 nearest
/// in each loss.
pub fn es_spec(settings: Settings) -> EsSpec {
    EsSpec::of(settings, 20, Some(8))
}

fn build(s: &Setup<'_>) -> Result<Box<dyn Learner>, LearnerError> {
    let mut c = BocpsConfig::new(s.settings, &s.world.env_length_scales());
    s.overrides
        .apply(&mut c.acquisition, &mut c.gp, &mut c.hyper);
    let inner = Bocps::new(c, s.world.launch)?;
    Ok(Box::new(Active::new(
        &ENTRY,
        inner,
        es_spec(s.settings),
        s.world,
    )))
}

impl EsModel for Bocps {
    fn es_gp(&self) -> &Gp {
        self.gp()
    }

    fn theta_box(&self) -> &SearchBox {
        self.search_box()
    }

    fn representer_outputs(&self, ctxs: &[Context]) -> (Outputs, Vec<(Vec<f64>, usize)>) {
        let pairs = ctxs
            .iter()
            .map(|c| {
                let mut prefix = vec![c.target.x_m, c.target.y_m];
                prefix.extend_from_slice(&c.env.0);
                (prefix, 0)
            })
            .collect();
        (self.gp().outputs_ref().clone(), pairs)
    }
}
