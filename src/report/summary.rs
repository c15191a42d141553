//! `summary.md`: per arm the final mean reward with its spread, where the regret first falls
//! below 0.1 and 0.05, the training regret and cost, the time; then the paired comparisons the
//! registry names, the spread between worlds and within them, and where the time goes.

use super::spread::spread_md;
use super::{Curve, EQUIVALENCE_MARGIN, Loaded, Paired, compute, mean, sd};
use crate::learner::registry::Registry;

fn first_below(c: &Curve, threshold: f64) -> String {
    c.episodes
        .iter()
        .zip(&c.regrets)
        .find(|(_, r)| mean(r) < threshold)
        .map_or("not reached".into(), |(e, _)| e.to_string())
}

/// `summary.md`; the paired comparisons are those `registry` names ([`Registry::paired`]).
pub fn summary_md(registry: &Registry, loaded: &Loaded) -> String {
    let mut s = String::from("# Summary\n\n");
    s.push_str("| method | worlds | final mean reward | ± sd | ± se | regret < 0.1 at | regret < 0.05 at | training regret Σ | training cost Σ(−R) | wall s (sum) |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|\n");
    for c in &loaded.curves {
        let Some(last) = c.rewards.last() else {
            continue;
        };
        let n = last.len();
        s.push_str(&format!(
            "| {} | {n} | {:.4} | {:.4} | {:.4} | {} | {} | {} | {:.1} | {:.1} |\n",
            c.label,
            mean(last),
            sd(last),
            sd(last) / (n as f64).sqrt(),
            first_below(c, 0.1),
            first_below(c, 0.05),
            {
                let r = mean(&c.training_regret);
                if r.is_finite() {
                    format!("{r:.1}")
                } else {
                    "-".into()
                }
            },
            mean(&c.training_cost),
            c.wall_secs.iter().sum::<f64>()
        ));
    }
    if loaded.curves.iter().any(|c| c.phase_secs.total() > 0.0) {
        s.push_str("\n## Where the time goes\n\nSeconds of wall time summed over each method's runs: the learner choosing, the training flights, the learner taking in a shot (refits included), the checkpoints (greedy launches for the grid and their flights), and the rest of the loop.\n\n| method | choose | fly | observe | checkpoints | rest | wall |\n|---|---|---|---|---|---|---|\n");
        for c in &loaded.curves {
            let p = &c.phase_secs;
            let wall = c.wall_secs.iter().sum::<f64>();
            s.push_str(&format!(
                "| {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |\n",
                c.label,
                p.choose,
                p.fly,
                p.observe,
                p.checkpoints,
                wall - p.total(),
                wall
            ));
        }
    }
    s.push_str(&compute::compute_md(&loaded.curves));
    let oracle: Vec<f64> = loaded
        .curves
        .first()
        .map(|c| c.oracle.clone())
        .unwrap_or_default();
    if oracle.iter().all(|o| o.is_finite()) && !oracle.is_empty() {
        s.push_str(&format!(
            "\nOracle mean grid reward: {:.4} over {} worlds.\n",
            mean(&oracle),
            oracle.len()
        ));
        let flat: Vec<f64> = loaded
            .curves
            .first()
            .map(|c| c.flat_ground.clone())
            .unwrap_or_default();
        if flat.iter().all(|f| f.is_finite()) {
            s.push_str(&format!(
                "Flat-ground physics (the best launch on flat ground, flown in the world: the ballistics known exactly, the hills not at all): mean grid reward {:.4}, mean regret {:.4}.\n",
                mean(&flat),
                mean(&oracle) - mean(&flat)
            ));
        }
    }
    if loaded
        .curves
        .iter()
        .any(|c| c.repeats.iter().any(|r| r.len() > 1))
    {
        s.push_str(&spread_md(&loaded.curves));
    }
    s.push_str(&format!(
        "\n## Paired per-world differences of the final mean reward (95 % CI, Student's t)\n\n\
         Equivalent: the two one-sided tests at 5 % (the 90 % interval inside ±{EQUIVALENCE_MARGIN}) — a 95 % interval that holds 0 is not evidence of no difference; this is.\n\n"
    ));
    s.push_str(&format!(
        "| a − b | worlds | mean | 95 % CI | 90 % CI | equivalent within ±{EQUIVALENCE_MARGIN} |\n|---|---|---|---|---|---|\n"
    ));
    for a in &loaded.curves {
        for b in &loaded.curves {
            let (la, lb) = (&a.label, &b.label);
            if a.rest != b.rest
                || !registry.paired(
                    (a.method.as_str(), a.settings),
                    (b.method.as_str(), b.settings),
                )
            {
                continue;
            }
            let (Some(ra), Some(rb)) = (a.rewards.last(), b.rewards.last()) else {
                continue;
            };
            let d: Vec<f64> = a
                .seeds
                .iter()
                .zip(ra)
                .filter_map(|(seed, x)| b.seeds.iter().position(|s| s == seed).map(|j| x - rb[j]))
                .collect();
            if d.is_empty() {
                continue;
            }
            let Paired {
                mean: m,
                half,
                half90,
                equivalent,
            } = Paired::of(&d);
            s.push_str(&format!(
                "| {la} − {lb} | {} | {m:.4} | [{:.4}, {:.4}] | [{:.4}, {:.4}] | {} |\n",
                d.len(),
                m - half,
                m + half,
                m - half90,
                m + half90,
                if equivalent { "yes" } else { "no" }
            ));
        }
    }
    if !loaded.problems.is_empty() {
        s.push_str("\n## Files not used\n\n");
        for p in &loaded.problems {
            s.push_str(&format!("- {p}\n"));
        }
    }
    s
}
