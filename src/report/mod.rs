//! Learning-curve tables and plots from result files: `curves.csv`, `summary.md`, `curves.png` and
//! `curves.svg` ([`plot`]). Fed by the `runs/` directories of one or more experiments (shards are
//! merged); every file is validated, and one that cannot be used is reported, not mixed in.

pub mod compute;
pub mod plot;
mod regret_map;
mod spread;
mod summary;

use regret_map::target_regrets;
pub use regret_map::{TargetRegret, regret_map_md};
pub use spread::Spread;
pub use summary::summary_md;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::experiment::stored::{Provenance, StoredResult, read_stored};
use crate::learner::Settings;
use crate::learner::method::MethodId;
use crate::learner::registry::Registry;

/// One arm's curve: per checkpoint episode, the per-world mean grid rewards and regrets. With
/// repeats per world, a world's value is the mean over its repeats, and the runs themselves are
/// kept for the within-world spread.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// `method:settings@physics-eEPISODES[ [sweep point]]`.
    pub label: String,
    /// The method.
    pub method: MethodId,
    /// Its settings.
    pub settings: Settings,
    /// The rest of the label (physics, episodes, sweep point): curves compared in pairs share it.
    pub rest: String,
    /// Checkpoint episodes.
    pub episodes: Vec<usize>,
    /// rewards[k][w]: world w's mean grid reward at checkpoint k (worlds in seed order; the mean
    /// over its repeats).
    pub rewards: Vec<Vec<f64>>,
    /// Same for the mean regret (NaN without an oracle).
    pub regrets: Vec<Vec<f64>>,
    /// run_rewards[k][w][i]: the mean grid reward of world w's i-th repeat (in repeat order).
    pub run_rewards: Vec<Vec<Vec<f64>>>,
    /// Same for the mean regret.
    pub run_regrets: Vec<Vec<Vec<f64>>>,
    /// World seeds, in order.
    pub seeds: Vec<u64>,
    /// Repeats present per world, in order.
    pub repeats: Vec<Vec<usize>>,
    /// Mean oracle grid reward per world.
    pub oracle: Vec<f64>,
    /// Mean grid reward per world of the best flat-ground launches flown in the world (what
    /// knowing the physics without the hills buys; NaN where the oracle has none).
    pub flat_ground: Vec<f64>,
    /// Σ −reward over training episodes, per world (mean over its repeats).
    pub training_cost: Vec<f64>,
    /// Σ (oracle − reward) over training episodes, per world, mean over its repeats (NaN for a
    /// result written without it).
    pub training_regret: Vec<f64>,
    /// Wall time of each world's runs, seconds (summed over its repeats).
    pub wall_secs: Vec<f64>,
    /// Where the time of all its runs went, seconds.
    pub phase_secs: crate::experiment::PhaseSecs,
    /// cpu_secs[k][w]: world w's learner CPU-seconds from the start to checkpoint k (the mean
    /// over its repeats; NaN for a result written without them).
    pub cpu_secs: Vec<Vec<f64>>,
    /// Per grid target (x, y): the mean over runs of its regret at the last checkpoint, and the
    /// same for the flat-ground reference (NaN without an oracle); several environments of one
    /// target are averaged.
    pub target_regret: Vec<TargetRegret>,
}

/// The loaded results.
#[derive(Debug, Clone, Default)]
pub struct Loaded {
    /// Curves by label.
    pub curves: Vec<Curve>,
    /// Files that could not be used, with why.
    pub problems: Vec<String>,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn sd(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// Reads every `*.json` under `dir/runs/` of each dir (or `dir` itself if it has no `runs/`).
/// Results from several builds are not mixed: the build that produced most of the files is used
/// (ties: this binary's, else the first read), and files from any other build are reported.
pub fn load(dirs: &[PathBuf]) -> Loaded {
    let mut problems = Vec::new();
    let mut valid: Vec<(PathBuf, StoredResult)> = Vec::new();
    for dir in dirs {
        let runs = if dir.join("runs").is_dir() {
            dir.join("runs")
        } else {
            dir.clone()
        };
        let Ok(entries) = std::fs::read_dir(&runs) else {
            problems.push(format!("{}: not a directory of results", runs.display()));
            continue;
        };
        let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
        paths.sort();
        for path in paths
            .into_iter()
            .filter(|p| p.extension().is_some_and(|e| e == "json"))
        {
            match read_stored(&path) {
                Ok(stored) => valid.push((path, stored)),
                Err(p) => problems.push(p.to_string()),
            }
        }
    }
    // The build most files come from (ties: this binary's, else the first seen).
    let current = Provenance::current();
    let mut counts: Vec<(Provenance, usize)> = Vec::new();
    for (_, s) in &valid {
        match counts.iter_mut().find(|(p, _)| *p == s.provenance) {
            Some((_, n)) => *n += 1,
            None => counts.push((s.provenance.clone(), 1)),
        }
    }
    let top = counts.iter().map(|(_, n)| *n).max().unwrap_or(0);
    let leaders: Vec<&Provenance> = counts
        .iter()
        .filter(|(_, n)| *n == top)
        .map(|(p, _)| p)
        .collect();
    let chosen = leaders
        .iter()
        .find(|p| ***p == current)
        .or(leaders.first())
        .map(|p| (*p).clone());
    let mut by_id: BTreeMap<String, StoredResult> = BTreeMap::new();
    for (path, stored) in valid {
        if let Some(c) = &chosen
            && stored.provenance != *c
        {
            problems.push(format!(
                "{}: from another build (commit {}, dirty {}, sources {}) than the rest (commit {}, dirty {}, sources {})",
                path.display(),
                stored.provenance.git_commit,
                stored.provenance.git_dirty,
                stored.provenance.source_hash,
                c.git_commit,
                c.git_dirty,
                c.source_hash
            ));
            continue;
        }
        let key = stored.identity.file_name();
        match by_id.get(&key) {
            Some(prev) if prev.result.checkpoints != stored.result.checkpoints => {
                problems.push(format!(
                    "{}: conflicts with another result of the same run; the first one read is kept",
                    path.display()
                ))
            }
            Some(_) => {}
            None => {
                by_id.insert(key, stored);
            }
        }
    }
    // Runs of one world name made from different sources (an edited world file) are never one
    // curve: their labels then name the source.
    let mut sources: BTreeMap<&str, std::collections::BTreeSet<&str>> = BTreeMap::new();
    for s in by_id.values() {
        sources
            .entry(&s.identity.world)
            .or_default()
            .insert(&s.identity.world_source);
    }
    let several: std::collections::BTreeSet<String> = sources
        .iter()
        .filter(|(_, v)| v.len() > 1)
        .map(|(k, _)| k.to_string())
        .collect();
    let mut groups: BTreeMap<String, Vec<(String, StoredResult)>> = BTreeMap::new();
    for s in by_id.into_values() {
        let id = &s.identity;
        let point = crate::experiment::stored::point_label(&id.overrides);
        let rest = format!(
            "{}-e{}{}{}",
            id.physics.name(),
            id.episodes,
            if point.is_empty() {
                String::new()
            } else {
                format!(" [{point}]")
            },
            if several.contains(&id.world) {
                format!(
                    " {{world {} {}}}",
                    id.world,
                    id.world_source.get(..8).unwrap_or(&id.world_source)
                )
            } else {
                String::new()
            }
        );
        let label = format!("{}:{}@{rest}", id.method, id.settings.name());
        groups.entry(label).or_default().push((rest, s));
    }
    let curves = groups
        .into_iter()
        .map(|(label, runs)| {
            let rest = runs[0].0.clone();
            let mut runs: Vec<StoredResult> = runs.into_iter().map(|(_, s)| s).collect();
            runs.sort_by_key(|s| (s.identity.world_seed, s.identity.repeat));
            curve(label, rest, &runs)
        })
        .collect();
    Loaded { curves, problems }
}

/// The curve of one arm's runs (sorted by world seed, then repeat).
fn curve(label: String, rest: String, runs: &[StoredResult]) -> Curve {
    let episodes: Vec<usize> = runs[0]
        .result
        .checkpoints
        .iter()
        .map(|c| c.episode)
        .collect();
    // Runs grouped by world, in seed order.
    let mut worlds: Vec<Vec<&StoredResult>> = Vec::new();
    for r in runs {
        match worlds.last_mut() {
            Some(w) if w[0].identity.world_seed == r.identity.world_seed => w.push(r),
            _ => worlds.push(vec![r]),
        }
    }
    let per_run = |f: &dyn Fn(&StoredResult) -> f64| -> Vec<f64> {
        worlds
            .iter()
            .map(|w| mean(&w.iter().map(|r| f(r)).collect::<Vec<_>>()))
            .collect()
    };
    let at = |k: usize, f: &dyn Fn(&crate::experiment::protocol::Checkpoint) -> f64| {
        worlds
            .iter()
            .map(|w| w.iter().map(|r| f(&r.result.checkpoints[k])).collect())
            .collect::<Vec<Vec<f64>>>()
    };
    let run_rewards: Vec<Vec<Vec<f64>>> = (0..episodes.len())
        .map(|k| at(k, &|c| c.mean_reward))
        .collect();
    let run_regrets: Vec<Vec<Vec<f64>>> = (0..episodes.len())
        .map(|k| at(k, &|c| c.mean_regret.unwrap_or(f64::NAN)))
        .collect();
    let run_cpu: Vec<Vec<Vec<f64>>> = (0..episodes.len())
        .map(|k| {
            worlds
                .iter()
                .map(|w| {
                    w.iter()
                        .map(|r| {
                            r.result
                                .learner_cpu_secs
                                .get(k)
                                .copied()
                                .unwrap_or(f64::NAN)
                        })
                        .collect()
                })
                .collect()
        })
        .collect();
    let world_means = |v: &Vec<Vec<Vec<f64>>>| -> Vec<Vec<f64>> {
        v.iter()
            .map(|k| k.iter().map(|w| mean(w)).collect())
            .collect()
    };
    Curve {
        label,
        method: runs[0].identity.method.clone(),
        settings: runs[0].identity.settings,
        rest,
        rewards: world_means(&run_rewards),
        regrets: world_means(&run_regrets),
        run_rewards,
        run_regrets,
        seeds: worlds.iter().map(|w| w[0].identity.world_seed).collect(),
        repeats: worlds
            .iter()
            .map(|w| w.iter().map(|r| r.identity.repeat).collect())
            .collect(),
        oracle: per_run(&|r| {
            r.result.oracle.as_ref().map_or(f64::NAN, |o| {
                mean(&o.iter().map(|t| t.reward).collect::<Vec<_>>())
            })
        }),
        flat_ground: per_run(&|r| {
            r.result.oracle.as_ref().map_or(f64::NAN, |o| {
                mean(
                    &o.iter()
                        .map(|t| t.flat_ground_reward.unwrap_or(f64::NAN))
                        .collect::<Vec<_>>(),
                )
            })
        }),
        training_cost: per_run(&|r| -r.result.episodes.iter().map(|e| e.reward).sum::<f64>()),
        training_regret: per_run(&|r| {
            if r.training_regret.is_empty() {
                f64::NAN
            } else {
                r.training_regret.iter().sum()
            }
        }),
        wall_secs: worlds
            .iter()
            .map(|w| w.iter().map(|r| r.result.wall_secs).sum())
            .collect(),
        phase_secs: worlds
            .iter()
            .flatten()
            .fold(Default::default(), |a, r| a.plus(&r.result.phase_secs)),
        target_regret: target_regrets(runs),
        cpu_secs: world_means(&run_cpu),
        episodes,
    }
}

/// Two-sided 97.5 % quantile of Student's t with `df` degrees of freedom.
pub fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => T[df - 1],
        // Beyond 30: the normal quantile with the first Cornish–Fisher correction.
        _ => 1.959_964 + (1.959_964_f64.powi(3) + 1.959_964) / (4.0 * df as f64),
    }
}

/// One-sided 95 % quantile of Student's t with `df` degrees of freedom (the bounds of a 90 %
/// two-sided interval, as the two one-sided tests of equivalence use them).
pub fn t95(df: usize) -> f64 {
    const T: [f64; 30] = [
        6.314, 2.920, 2.353, 2.132, 2.015, 1.943, 1.895, 1.860, 1.833, 1.812, 1.796, 1.782, 1.771,
        1.761, 1.753, 1.746, 1.740, 1.734, 1.729, 1.725, 1.721, 1.717, 1.714, 1.711, 1.708, 1.706,
        1.703, 1.701, 1.699, 1.697,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => T[df - 1],
        _ => 1.644_854 + (1.644_854_f64.powi(3) + 1.644_854) / (4.0 * df as f64),
    }
}

/// A paired comparison: the mean of the per-world differences, the half-widths of its 95 % and
/// 90 % intervals, and whether it is equivalent to 0 within [`EQUIVALENCE_MARGIN`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paired {
    /// Mean difference.
    pub mean: f64,
    /// Half-width of the 95 % interval.
    pub half: f64,
    /// Half-width of the 90 % interval.
    pub half90: f64,
    /// Both one-sided tests reject a difference of ±margin or more.
    pub equivalent: bool,
}

impl Paired {
    /// Of per-world differences `d` (at least two for a finite interval).
    pub fn of(d: &[f64]) -> Self {
        let n = d.len().max(1);
        let se = sd(d) / (n as f64).sqrt();
        let m = mean(d);
        let half90 = t95(n - 1) * se;
        Self {
            mean: m,
            half: t975(n - 1) * se,
            half90,
            equivalent: m - half90 > -EQUIVALENCE_MARGIN && m + half90 < EQUIVALENCE_MARGIN,
        }
    }
}

/// The margin of the equivalence tests of the paired comparisons: two arms whose final mean
/// rewards differ by less than this are called equivalent (Schuirmann's two one-sided tests at
/// 5 %: the 90 % interval of the paired difference inside ±margin).
pub const EQUIVALENCE_MARGIN: f64 = 0.02;

/// A CSV field (RFC 4180): quoted when it holds a comma, a quote or a line break (a sweep point's
/// list value does), inner quotes doubled.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// `curves.csv`: one row per (arm, checkpoint).
pub fn curves_csv(curves: &[Curve]) -> String {
    let mut s = String::from(
        "method,episode,mean,sd,n_worlds,mean_regret,n_runs,within_sd,learner_cpu_secs\n",
    );
    let finite = |x: f64| {
        if x.is_finite() {
            x.to_string()
        } else {
            String::new()
        }
    };
    for c in curves {
        for (k, ep) in c.episodes.iter().enumerate() {
            let spread = Spread::of(&c.run_rewards[k]);
            s.push_str(&format!(
                "{},{ep},{},{},{},{},{},{},{}\n",
                csv_field(&c.label),
                mean(&c.rewards[k]),
                sd(&c.rewards[k]),
                c.rewards[k].len(),
                finite(mean(&c.regrets[k])),
                spread.runs,
                finite(spread.within_sd),
                finite(mean(&c.cpu_secs[k]))
            ));
        }
    }
    s
}

/// Writes `curves.csv`, `summary.md`, `curves.png`, `curves.svg` into `out`; returns the summary.
pub fn write_report(registry: &Registry, loaded: &Loaded, out: &Path) -> std::io::Result<String> {
    use crate::experiment::results::write_atomic;
    write_atomic(
        &out.join("curves.csv"),
        curves_csv(&loaded.curves).as_bytes(),
    )?;
    let summary = summary_md(registry, loaded);
    write_atomic(&out.join("summary.md"), summary.as_bytes())?;
    write_atomic(
        &out.join("regret_map.md"),
        regret_map_md(&loaded.curves).as_bytes(),
    )?;
    plot::write_plots(&loaded.curves, out).map_err(std::io::Error::other)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::{Paired, Spread, csv_field, t975};

    /// Equivalence needs the 90 % interval inside ±0.02: a small, tight difference is; a mean of 0
    /// with a wide spread is not (its 95 % interval holds 0 all the same); nor is a tight 0.03.
    #[test]
    fn equivalence_needs_a_tight_interval_inside_the_margin() {
        let around = |c: f64, w: f64| -> Vec<f64> {
            (0..50).map(|i| c + w * ((i % 5) as f64 - 2.0)).collect()
        };
        let tight = Paired::of(&around(0.004, 0.01));
        assert!(tight.equivalent && tight.half90 < tight.half);
        let wide = Paired::of(&around(0.0, 0.2));
        assert!(!wide.equivalent && wide.mean.abs() < wide.half);
        assert!(!Paired::of(&around(0.03, 0.001)).equivalent);
        assert!(!Paired::of(&[0.0]).equivalent);
    }

    #[test]
    fn csv_fields_with_commas_are_quoted() {
        assert_eq!(
            csv_field("fcps:authors@rapier-e100"),
            "fcps:authors@rapier-e100"
        );
        assert_eq!(
            csv_field("a [world.hills.height_m=[0.1, 0.5]]"),
            "\"a [world.hills.height_m=[0.1, 0.5]]\""
        );
        assert_eq!(csv_field("say \"x\", y"), "\"say \"\"x\"\", y\"");
    }

    #[test]
    fn spread_separates_worlds_from_repeats() {
        // Three worlds at 0, 10, 20, each with two repeats ±1 around its mean: within-world
        // variance 2, the world means' sd 10.
        let v = vec![vec![-1.0, 1.0], vec![9.0, 11.0], vec![19.0, 21.0]];
        let sp = Spread::of(&v);
        assert_eq!((sp.worlds, sp.runs), (3, 6));
        assert!((sp.sd_of_world_means - 10.0).abs() < 1e-12);
        assert!((sp.within_sd - 2f64.sqrt()).abs() < 1e-12);
        // var(world means) − within²/2 = 100 − 1.
        assert!((sp.between_sd - 99f64.sqrt()).abs() < 1e-12);
        // One run per world: no within part, so no between part either.
        let one = Spread::of(&[vec![1.0], vec![3.0]]);
        assert!(one.within_sd.is_nan() && one.between_sd.is_nan());
        assert!((one.sd_of_world_means - 2f64.sqrt()).abs() < 1e-12);
        // Worlds alike, all spread within: the between part is 0, not negative.
        let alike = Spread::of(&[vec![0.0, 2.0], vec![2.0, 0.0]]);
        assert_eq!(alike.between_sd.to_bits(), 0f64.to_bits());
        assert!((alike.within_sd - 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn t_quantiles() {
        assert!((t975(1) - 12.706).abs() < 1e-9);
        assert!((t975(49) - 2.0096).abs() < 2e-3);
        assert!((t975(1000) - 1.962).abs() < 1e-3);
    }
}
