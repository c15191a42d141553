//! The spread of a curve between worlds and within them (repeats per world): the numbers and the
//! summary's section on them.

use super::{Curve, mean, sd};

/// How one checkpoint's values split into spread between worlds and within them (one-way
/// random-effects analysis of variance over the runs, worlds as groups).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// Worlds.
    pub worlds: usize,
    /// Runs in all.
    pub runs: usize,
    /// Sample sd of the world means (what the ±2 sd bands show).
    pub sd_of_world_means: f64,
    /// Pooled within-world sd: the spread of repeats of one world (NaN without a world of two
    /// or more repeats).
    pub within_sd: f64,
    /// sd of the worlds' true means: the between-world component, max(0, var(world means) −
    /// within² / mean repeats)^½ (NaN without within-world repeats).
    pub between_sd: f64,
}

impl Spread {
    /// Of `values[w][i]`: world w's i-th repeat.
    pub fn of(values: &[Vec<f64>]) -> Spread {
        let means: Vec<f64> = values.iter().map(|w| mean(w)).collect();
        let runs: usize = values.iter().map(Vec::len).sum();
        let (mut ss, mut df) = (0.0, 0usize);
        for w in values.iter().filter(|w| w.len() > 1) {
            let m = mean(w);
            ss += w.iter().map(|x| (x - m).powi(2)).sum::<f64>();
            df += w.len() - 1;
        }
        let within_var = if df > 0 { ss / df as f64 } else { f64::NAN };
        // A world mean's variance holds within² / n_w of the within part: the mean of 1 / n_w over
        // worlds (one over the harmonic mean of the repeat counts) carries it into the between part.
        let inv_n = mean(
            &values
                .iter()
                .map(|w| 1.0 / w.len().max(1) as f64)
                .collect::<Vec<_>>(),
        );
        let sdm = sd(&means);
        Spread {
            worlds: values.len(),
            runs,
            sd_of_world_means: sdm,
            within_sd: within_var.sqrt(),
            between_sd: if within_var.is_nan() {
                f64::NAN
            } else {
                (sdm * sdm - within_var * inv_n).max(0.0).sqrt()
            },
        }
    }
}

/// The section on repeats: at the last checkpoint, how much of the spread of the final mean
/// reward is between worlds and how much the luck of a run within one world.
pub(super) fn spread_md(curves: &[Curve]) -> String {
    let mut s = String::from(
        "\n## Spread of the final mean reward: between worlds and within them\n\n\
         With repeats, a world's value is the mean of its repeats (the bands and the table above \
         use it). Within-world sd: the pooled sd of one world's repeats (new targets, initial \
         shots, noise and learner choices, same hills). Between-world sd: the sd of the worlds' \
         own means, the within part removed (one-way random-effects ANOVA).\n\n\
         | method | worlds | runs | sd of world means | within-world sd | between-world sd | within share of variance |\n\
         |---|---|---|---|---|---|---|\n",
    );
    let cell = |x: f64| {
        if x.is_finite() {
            format!("{x:.4}")
        } else {
            "-".into()
        }
    };
    for c in curves {
        let Some(last) = c.run_rewards.last() else {
            continue;
        };
        let sp = Spread::of(last);
        let (w2, b2) = (sp.within_sd.powi(2), sp.between_sd.powi(2));
        let share = w2 / (w2 + b2);
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} |\n",
            c.label,
            sp.worlds,
            sp.runs,
            cell(sp.sd_of_world_means),
            cell(sp.within_sd),
            cell(sp.between_sd),
            if share.is_finite() {
                format!("{:.0} %", 100.0 * share)
            } else {
                "-".into()
            }
        ));
    }
    s
}
