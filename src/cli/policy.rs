//! `fcps policy RUN`: a run's learner loaded back ([`crate::experiment::policy`]) and asked for
//! its greedy launch at a target, or at every target of the run's evaluation grid.

use std::io::Write;
use std::process::ExitCode;

use anyhow::Result;
use serde::Serialize;

use super::args::PolicyArgs;
use crate::experiment::policy::{Advice, Policy};
use crate::learner::ModelState;
use crate::learner::registry::Registry;

/// What `--json` prints.
#[derive(Serialize)]
struct Answer<'a> {
    run: String,
    method: &'a str,
    settings: &'a str,
    world: &'a str,
    world_seed: u64,
    episodes: usize,
    models: &'a [ModelState],
    advice: Vec<Advice>,
    /// With `--grid`: the last checkpoint's episode.
    #[serde(skip_serializing_if = "Option::is_none")]
    checkpoint_episode: Option<usize>,
    /// With `--grid`, for a run that ended on its last checkpoint: the reward each launch got
    /// when the run flew it there.
    #[serde(skip_serializing_if = "Option::is_none")]
    checkpoint_rewards: Option<&'a [f64]>,
    /// With `--grid`: how many of the launches differ from the last checkpoint's (0: all the
    /// same); absent when the run ended after its last checkpoint (nothing to compare with).
    #[serde(skip_serializing_if = "Option::is_none")]
    differing_from_checkpoint: Option<usize>,
}

pub(super) fn run(registry: &Registry, a: &PolicyArgs) -> Result<ExitCode> {
    let budget = crate::experiment::limits::MemoryBudget::from_flag(a.memory_gb);
    let policy = Policy::load_within(registry, &a.run, budget)?;
    let c = &policy.result.config;
    let mut answer = Answer {
        run: policy.path.display().to_string(),
        method: c.method.as_str(),
        settings: c.settings.name(),
        world: &policy.result.world,
        world_seed: c.world_seed,
        episodes: policy.result.episodes.len(),
        models: policy.models(),
        advice: Vec::new(),
        checkpoint_episode: None,
        checkpoint_rewards: None,
        differing_from_checkpoint: None,
    };
    if let Some([x, y]) = a.target {
        let env = if a.env.is_empty() {
            policy
                .world
                .environment
                .map(|e| e.bounds().iter().map(|i| 0.5 * (i.min + i.max)).collect())
                .unwrap_or_default()
        } else {
            a.env.clone()
        };
        let ctx = policy.context(x, y, &env)?;
        let launch = policy.launch_for(&ctx);
        answer.advice.push(policy.advice(&ctx, launch));
    }
    if a.grid {
        let last = policy
            .result
            .checkpoints
            .last()
            .ok_or_else(|| anyhow::anyhow!("{} has no checkpoint", policy.path.display()))?;
        let (ctxs, launches) = policy.grid()?;
        // A run that ended between checkpoints has a learner that saw more than its last
        // checkpoint's: nothing to compare with.
        let ended_on_it = last.episode == policy.result.episodes.len();
        let differing = ended_on_it.then(|| {
            launches
                .iter()
                .zip(&last.greedy)
                .filter(|(a, b)| a != b)
                .count()
                + launches.len().abs_diff(last.greedy.len())
        });
        answer.advice = ctxs
            .iter()
            .zip(&launches)
            .map(|(ctx, l)| policy.advice(ctx, *l))
            .collect();
        answer.checkpoint_episode = Some(last.episode);
        if ended_on_it {
            answer.checkpoint_rewards = Some(&last.rewards);
        }
        answer.differing_from_checkpoint = differing;
    }
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer_pretty(&mut out, &answer)?;
        writeln!(out)?;
    } else {
        write_text(&mut out, &answer)?;
    }
    drop(out);
    if answer.differing_from_checkpoint.unwrap_or(0) > 0 {
        say!(
            "warning: {} of the grid's launches differ from the run's last checkpoint",
            answer.differing_from_checkpoint.unwrap_or(0)
        );
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

fn write_text(out: &mut dyn Write, a: &Answer<'_>) -> std::io::Result<()> {
    writeln!(
        out,
        "{} ({} settings) in world {} seed {}, {} shots, from {}",
        a.method, a.settings, a.world, a.world_seed, a.episodes, a.run
    )?;
    for m in a.models {
        let k = &m.spec.kernel;
        let fmt = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.4}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        writeln!(
            out,
            "model {} ({} points): {:?} kernel, length scales [{}] (scaled inputs), signal sd {:.4}, noise sd {:.4}",
            m.name,
            m.n,
            k.profile,
            fmt(&k.length_scales),
            k.signal_sd,
            m.spec.noise_sd
        )?;
    }
    let has_env = a.advice.iter().any(|v| !v.env.is_empty());
    let has_impact = a.advice.iter().any(|v| v.impact_m.is_some());
    let mut head = format!("{:>8} {:>8}", "x_m", "y_m");
    if has_env {
        head.push_str(&format!(" {:>8}", "env"));
    }
    head.push_str(&format!(
        " {:>13} {:>12} {:>10} {:>10} {:>9}",
        "elevation_rad", "azimuth_rad", "speed_mps", "E[reward]", "sd"
    ));
    if has_impact {
        head.push_str(&format!(
            " {:>9} {:>9} {:>8}",
            "impact_x", "impact_y", "sd_m"
        ));
    }
    if a.checkpoint_rewards.is_some() {
        head.push_str(&format!(" {:>10}", "flown"));
    }
    writeln!(out, "{head}")?;
    for (i, v) in a.advice.iter().enumerate() {
        let mut row = format!("{:>8.3} {:>8.3}", v.target.x_m, v.target.y_m);
        if has_env {
            let env = v
                .env
                .iter()
                .map(|e| format!("{e:.3}"))
                .collect::<Vec<_>>()
                .join(";");
            row.push_str(&format!(" {env:>8}"));
        }
        row.push_str(&format!(
            " {:>13.5} {:>12.5} {:>10.4} {:>10.4} {:>9.4}",
            v.launch.elevation_rad,
            v.launch.azimuth_rad,
            v.launch.speed_mps,
            v.expected_reward,
            v.reward_sd
        ));
        if has_impact {
            match (v.impact_m, v.impact_sd_m) {
                (Some([x, y]), Some(sd)) => row.push_str(&format!(" {x:>9.3} {y:>9.3} {sd:>8.3}")),
                _ => row.push_str(&format!(" {:>9} {:>9} {:>8}", "-", "-", "-")),
            }
        }
        if let Some(r) = a.checkpoint_rewards.and_then(|r| r.get(i)) {
            row.push_str(&format!(" {r:>10.4}"));
        }
        writeln!(out, "{row}")?;
    }
    let positive = a.advice.iter().filter(|v| v.expected_reward > 0.0).count();
    if positive > 0 {
        writeln!(
            out,
            "{positive} of the {} E[reward] are above 0, which no shot can score (every reward term is a penalty): E[reward] is the model's posterior mean, and there it is more prior than data (see its sd)",
            a.advice.len()
        )?;
    }
    if let (Some(ep), None) = (a.checkpoint_episode, a.differing_from_checkpoint) {
        writeln!(
            out,
            "the run ended at episode {}, after its last checkpoint (episode {ep}): these are its final learner's launches, with nothing to compare them with",
            a.episodes
        )?;
    }
    if let (Some(ep), Some(d)) = (a.checkpoint_episode, a.differing_from_checkpoint) {
        if d == 0 {
            writeln!(
                out,
                "the {} launches are the run's last checkpoint's (episode {ep}), bit for bit; `flown` is the reward each got there",
                a.advice.len()
            )?;
        } else {
            writeln!(
                out,
                "{d} of the {} launches differ from the run's last checkpoint (episode {ep})",
                a.advice.len()
            )?;
        }
    }
    Ok(())
}
