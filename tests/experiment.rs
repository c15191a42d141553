//! Contract of the experiment runner and the report:
//! - a resumed run (some results lost as if killed, a half-written temporary left behind) gives
//!   exactly the curves of an uninterrupted one;
//! - shards merged by the report equal the unsharded run; the thread count changes nothing;
//! - a corrupted or foreign result file is reported and not used, by the report and by a rerun,
//!   and moved aside without ever replacing an earlier rejected file;
//! - end to end, `fcps experiment --preset quick` writes the report files, FCPS-BO's curve ends
//!   above BO-CPS's under both settings, and the cumulative training regret is consistent with the
//!   training cost and the oracle;
//! - an edited world file that keeps its name gets its runs and oracle redone and its own curve.

use std::path::{Path, PathBuf};

use fcps::experiment::runner::{Arm, ExperimentSpec, Silent, run_experiment};
use fcps::learner::Settings;
use fcps::learner::registry::Registry;
use fcps::report::{Curve, load};
use fcps::sim::Physics;

use crate::common::{fcps, fresh, method};

/// A pool of two threads for `run_experiment`.
pub(crate) fn two_threads() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap_or_else(|e| panic!("{e}"))
}

/// One world, one arm, 10 episodes on a 2 × 2 grid.
fn small_spec() -> ExperimentSpec {
    let mut s = spec();
    s.seeds = vec![1];
    s.arms.truncate(1);
    s.grid = 2;
    s.episodes = 10;
    s
}

pub(crate) fn spec() -> ExperimentSpec {
    ExperimentSpec {
        world: "paper".into(),
        seeds: vec![1, 2, 3],
        arms: vec![
            Arm {
                method: method("fcps"),
                settings: Settings::Authors,
            },
            Arm {
                method: method("bocps"),
                settings: Settings::Authors,
            },
        ],
        episodes: 20,
        physics: Physics::Analytic,
        initial: 9,
        eval_every: 10,
        grid: 3,
        points: vec![Default::default()],
        repeats: 1,
    }
}

fn run_into(dir: &Path, shard: Option<(usize, usize)>, threads: usize) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap_or_else(|e| panic!("{e}"));
    let out = pool
        .install(|| run_experiment(&Registry::builtin(), &spec(), dir, shard, &Silent))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(out.problems.is_empty(), "{:?}", out.problems);
}

/// What must agree between runs: label, episodes, per-world rewards and regrets, seeds.
type CurveData = (String, Vec<usize>, Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<u64>);

fn curves(dirs: &[PathBuf]) -> Vec<CurveData> {
    let loaded = load(dirs);
    assert!(loaded.problems.is_empty(), "{:?}", loaded.problems);
    loaded
        .curves
        .into_iter()
        .map(
            |Curve {
                 label,
                 episodes,
                 rewards,
                 regrets,
                 seeds,
                 ..
             }| (label, episodes, rewards, regrets, seeds),
        )
        .collect()
}

pub(crate) fn result_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("runs"))
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn resume_shards_and_threads_give_identical_curves() {
    let whole = fresh("exp-whole");
    run_into(&whole, None, 2);
    let reference = curves(std::slice::from_ref(&whole));
    assert_eq!(reference.len(), 2);
    assert_eq!(reference[0].4, vec![1, 2, 3]);

    // Interrupted: two results lost, a half-written temporary left; then the same command again.
    let resumed = fresh("exp-resumed");
    run_into(&resumed, None, 2);
    let files = result_files(&resumed);
    assert_eq!(files.len(), 6);
    std::fs::remove_file(&files[0]).unwrap_or_else(|e| panic!("{e}"));
    std::fs::remove_file(&files[3]).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(files[3].with_extension("json.tmp-999"), b"{\"half")
        .unwrap_or_else(|e| panic!("{e}"));
    let pool = two_threads();
    let out = pool
        .install(|| run_experiment(&Registry::builtin(), &spec(), &resumed, None, &Silent))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        (out.ran, out.skipped),
        (2, 4),
        "only the lost runs are redone"
    );
    assert_eq!(curves(std::slice::from_ref(&resumed)), reference);

    // Two shards merged by the report.
    let (s1, s2) = (fresh("exp-shard1"), fresh("exp-shard2"));
    run_into(&s1, Some((1, 2)), 2);
    run_into(&s2, Some((2, 2)), 2);
    assert_eq!(result_files(&s1).len() + result_files(&s2).len(), 6);
    assert_eq!(curves(&[s1, s2]), reference);

    // One thread.
    let single = fresh("exp-single");
    run_into(&single, None, 1);
    assert_eq!(curves(std::slice::from_ref(&single)), reference);
}

#[test]
fn corrupted_and_foreign_files_are_reported_not_used() {
    let dir = fresh("exp-bad");
    run_into(&dir, None, 2);
    let files = result_files(&dir);
    // Corrupt one; make another foreign (a valid result under another run's name); make a third
    // come from another build.
    std::fs::write(&files[0], b"{ not json").unwrap_or_else(|e| panic!("{e}"));
    std::fs::copy(&files[2], &files[1]).unwrap_or_else(|e| panic!("{e}"));
    let text = std::fs::read_to_string(&files[4]).unwrap_or_default();
    let other = text.replacen("\"git_commit\":\"", "\"git_commit\":\"another-", 1);
    assert_ne!(other, text);
    std::fs::write(&files[4], other).unwrap_or_else(|e| panic!("{e}"));
    let loaded = load(std::slice::from_ref(&dir));
    assert_eq!(loaded.problems.len(), 3, "{:?}", loaded.problems);
    assert!(loaded.problems.iter().any(|p| p.contains("corrupted")));
    assert!(loaded.problems.iter().any(|p| p.contains("foreign")));
    assert!(loaded.problems.iter().any(|p| p.contains("another build")));
    let used: usize = loaded.curves.iter().map(|c| c.seeds.len()).sum();
    assert_eq!(used, 3, "the three bad files are left out");
    // A rerun reports all three, keeps them aside, and redoes those runs.
    let pool = two_threads();
    let out = pool
        .install(|| run_experiment(&Registry::builtin(), &spec(), &dir, None, &Silent))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.problems.len(), 3, "{:?}", out.problems);
    assert_eq!((out.ran, out.skipped), (3, 3));
    let rejected = std::fs::read_dir(dir.join("runs"))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter(|e| e.path().to_string_lossy().ends_with(".rejected"))
                .count()
        })
        .unwrap_or(0);
    assert_eq!(rejected, 3, "nothing is deleted");
    assert!(load(std::slice::from_ref(&dir)).problems.is_empty());
    // The same run rejected a second time keeps the first rejected file beside the second.
    let first = std::fs::read(files[0].with_extension("json.rejected")).unwrap_or_default();
    std::fs::write(&files[0], b"{ not json again").unwrap_or_else(|e| panic!("{e}"));
    let out = pool
        .install(|| run_experiment(&Registry::builtin(), &spec(), &dir, None, &Silent))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((out.ran, out.skipped), (1, 5));
    assert_eq!(
        std::fs::read(files[0].with_extension("json.rejected")).unwrap_or_default(),
        first,
        "the first rejection is kept"
    );
    assert_eq!(
        std::fs::read(files[0].with_extension("json.rejected.2")).unwrap_or_default(),
        b"{ not json again"
    );
}

#[test]
fn quick_preset_end_to_end() {
    let dir = fresh("exp-quick");
    let out = fcps(&[
        "experiment",
        "--preset",
        "quick",
        "--out",
        &dir.to_string_lossy(),
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in [
        "curves.csv",
        "summary.md",
        "regret_map.md",
        "curves.png",
        "curves.svg",
        "compute.png",
        "compute.svg",
        "regret_map.png",
        "regret_map.svg",
    ] {
        let len = std::fs::metadata(dir.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 100, "{f} missing or empty");
    }
    let csv = std::fs::read_to_string(dir.join("curves.csv")).unwrap_or_default();
    let last = |label: &str| -> f64 {
        csv.lines()
            .filter(|l| l.starts_with(label))
            .filter_map(|l| l.split(',').nth(2).and_then(|v| v.parse().ok()))
            .next_back()
            .unwrap_or(f64::NAN)
    };
    for settings in ["authors", "tuned"] {
        let (f, b) = (
            last(&format!("fcps:{settings}@")),
            last(&format!("bocps:{settings}@")),
        );
        assert!(f > b, "{settings}: fcps {f} vs bocps {b}");
    }
    // The outcome model ends above FCPS-BO (measured −0.054 against −0.226).
    let (o, f) = (last("outcome:tuned@"), last("fcps:tuned@"));
    assert!(o > f, "outcome {o} vs fcps {f}");
    // Training regret, per stored run: episode t's is the training oracle's reward for that
    // episode's context minus the reward the run got, exactly; the summary's Σ columns are the
    // means over worlds of Σ regret and Σ(−R) (to their one decimal).
    let oracles: Vec<Vec<fcps::experiment::oracle::OracleTarget>> =
        std::fs::read_dir(dir.join("oracle"))
            .into_iter()
            .flatten()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with("training-"))
            })
            .filter_map(|p| fcps::experiment::results::read_oracle(&p))
            .collect();
    assert_eq!(oracles.len(), 4, "one training oracle per world");
    let mut sums: std::collections::BTreeMap<String, (Vec<f64>, Vec<f64>)> = Default::default();
    for entry in std::fs::read_dir(dir.join("runs")).into_iter().flatten() {
        let Ok(path) = entry.map(|e| e.path()) else {
            continue;
        };
        let stored = fcps::experiment::stored::read_stored(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let eps = &stored.result.episodes;
        assert_eq!(stored.training_regret.len(), eps.len());
        let oracle = oracles
            .iter()
            .find(|o| o.len() == eps.len() && o.iter().zip(eps).all(|(o, e)| o.target == e.target))
            .unwrap_or_else(|| panic!("{}: no training oracle for its targets", path.display()));
        for ((r, o), e) in stored.training_regret.iter().zip(oracle).zip(eps) {
            assert_eq!(r.to_bits(), (o.reward - e.reward).to_bits());
        }
        let c = &stored.result.config;
        let label = format!("{}:{}", c.method.as_str(), c.settings.name());
        let entry = sums.entry(label).or_default();
        entry.0.push(stored.training_regret.iter().sum());
        entry.1.push(eps.iter().map(|e| -e.reward).sum());
    }
    assert_eq!(sums.len(), 6);
    let summary = std::fs::read_to_string(dir.join("summary.md")).unwrap_or_default();
    // The summary's first table (the later sections have tables of their own).
    let first_table = summary.split("\n## ").next().unwrap_or_default();
    let rows: Vec<Vec<&str>> = first_table
        .lines()
        .map(|l| l.split('|').map(str::trim).collect::<Vec<_>>())
        .filter(|c| {
            c.len() == 12
                && ["fcps:", "bocps:", "outcome:"]
                    .iter()
                    .any(|m| c[1].starts_with(m))
        })
        .collect();
    assert_eq!(rows.len(), 6, "{summary}");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    for cells in rows {
        let (regret, cost) = sums
            .iter()
            .find(|(label, _)| cells[1].starts_with(label.as_str()))
            .map(|(_, (r, c))| (mean(r), mean(c)))
            .unwrap_or_else(|| panic!("{cells:?}: no runs"));
        assert_eq!(cells[8], format!("{regret:.1}"), "{cells:?}");
        assert_eq!(cells[9], format!("{cost:.1}"), "{cells:?}");
    }
    // The regret map: 64 targets per arm whose mean is the final mean regret; the flat-ground
    // reference's map beside them.
    let loaded = load(std::slice::from_ref(&dir));
    for c in &loaded.curves {
        assert_eq!(c.target_regret.len(), 64, "{}", c.label);
        let per_target = mean(&c.target_regret.iter().map(|t| t.regret).collect::<Vec<_>>());
        let final_regret = mean(c.regrets.last().map_or(&[][..], |v| v.as_slice()));
        assert!(
            (per_target - final_regret).abs() < 1e-9,
            "{}: {per_target} vs {final_regret}",
            c.label
        );
        assert!(c.target_regret.iter().all(|t| t.flat_ground > -1e-3));
    }
    let map = std::fs::read_to_string(dir.join("regret_map.md")).unwrap_or_default();
    assert!(
        map.contains("## outcome:tuned@rapier-e100") && map.contains("## flat-ground reference")
    );
    let png = std::fs::read(dir.join("curves.png")).unwrap_or_default();
    assert_eq!(&png[..4], b"\x89PNG");
    // Where the time went: each arm's runs timed their choices, flights, observations and
    // checkpoints, within their wall time, and the summary's table shows the sums.
    let timing = summary
        .split("## Where the time goes")
        .nth(1)
        .unwrap_or_else(|| panic!("no timing table: {summary}"));
    for c in &loaded.curves {
        let p = &c.phase_secs;
        let wall: f64 = c.wall_secs.iter().sum();
        assert!(
            p.choose > 0.0 && p.fly > 0.0 && p.observe > 0.0 && p.checkpoints > 0.0,
            "{}: {p:?}",
            c.label
        );
        assert!(p.total() <= wall, "{}: {p:?} against {wall}", c.label);
        let row = timing
            .lines()
            .map(|l| l.split('|').map(str::trim).collect::<Vec<_>>())
            .find(|cells| cells.get(1) == Some(&c.label.as_str()))
            .unwrap_or_else(|| panic!("{}: no timing row in {timing}", c.label));
        assert_eq!(row[5], format!("{:.1}", p.checkpoints), "{row:?}");
        assert_eq!(row[7], format!("{wall:.1}"), "{row:?}");
        // The learner's CPU time: one per checkpoint in every world, growing, and no more than
        // the phases it is part of (choices, observations, checkpoints) took in wall time.
        let cpu: Vec<f64> = c.cpu_secs.iter().map(|w| mean_of(w)).collect();
        assert_eq!(cpu.len(), c.episodes.len(), "{}", c.label);
        assert!(cpu[0] > 0.0, "{}: {cpu:?}", c.label);
        assert!(cpu.windows(2).all(|w| w[1] >= w[0]), "{}: {cpu:?}", c.label);
        let worlds = c.cpu_secs[0].len() as f64;
        let last = cpu[cpu.len() - 1] * worlds;
        assert!(
            last <= p.choose + p.observe + p.checkpoints + 0.05 * worlds,
            "{}: {last} CPU-s against {p:?}",
            c.label
        );
    }
    let compute = summary
        .split("## Regret against compute")
        .nth(1)
        .unwrap_or_else(|| panic!("no compute table: {summary}"));
    for c in &loaded.curves {
        assert!(
            compute
                .lines()
                .any(|l| l.starts_with(&format!("| {} |", c.label))),
            "{}: no compute row in {compute}",
            c.label
        );
    }
}

fn mean_of(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn experiment_file_sweeps_parameters() {
    let dir = fresh("exp-sweep");
    let file = crate::common::scratch_file(
        "sweep.toml",
        "preset = \"quick\"\nworlds = 1\nepisodes = 20\nphysics = \"analytic\"\nmethods = [\"fcps:authors\"]\n[set]\n\"world.terrain.cell_m\" = 0.1\n[sweep]\n\"learner.kappa\" = [0.25, 4.0]\n",
    );
    let out = fcps(&[
        "experiment",
        "--file",
        &file.to_string_lossy(),
        "--out",
        &dir.to_string_lossy(),
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let loaded = load(std::slice::from_ref(&dir));
    assert!(loaded.problems.is_empty(), "{:?}", loaded.problems);
    assert_eq!(loaded.curves.len(), 2, "one curve per sweep point");
    assert!(
        loaded.curves[0].label.contains("learner.kappa=0.25")
            && loaded.curves[0].label.contains("world.terrain.cell_m=0.1")
    );
    assert!(loaded.curves[1].label.contains("learner.kappa=4.0"));
    assert_ne!(
        loaded.curves[0].rewards, loaded.curves[1].rewards,
        "κ changes the run"
    );

    for (bad, needle) in [
        ("[sweep]\n\"learner.bogus\" = [1.0]\n", "learner.bogus"),
        ("[set]\n\"learner.kappa\" = -1.0\n", "learner.kappa"),
        (
            "[set]\n\"learner.frame\" = \"polar\"\n",
            "`learner.frame` = \"polar\": allowed \"azimuth\" or \"world\"",
        ),
        (
            "methods = [\"outcome:tuned\", \"fcps:authors\"]\n[set]\n\"learner.frame\" = \"world\"\n",
            "`learner.frame` applies to the outcome model only, not to method `fcps`",
        ),
        ("[set]\n\"world.terrain.nope\" = 1.0\n", "nope"),
        ("[set]\n\"kappa\" = 1.0\n", "must start with"),
        ("worlds = 0\n", "worlds = 0"),
    ] {
        let f = crate::common::scratch_file("bad-sweep.toml", bad);
        let o = fcps(&[
            "experiment",
            "--file",
            &f.to_string_lossy(),
            "--out",
            &dir.to_string_lossy(),
            "--quiet",
        ]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(needle) && err.contains("bad-sweep.toml"),
            "{bad}: {err}"
        );
    }
}

/// An edited world file that keeps its name is another world: its runs are redone, its oracle is
/// solved again, and the report keeps the two apart (it once served the old results).
#[test]
fn an_edited_world_of_the_same_name_is_never_served_old_results() {
    let dir = fresh("exp-edited-world");
    let base = include_str!("../worlds/fixed-hills.toml");
    assert!(base.contains("gravity_mps2 = 0.981"), "fixture");
    let file = crate::common::scratch_file("edited-world.toml", base);
    let mut s = small_spec();
    s.world = file.to_string_lossy().to_string();
    let pool = two_threads();
    let run = |s: &ExperimentSpec| {
        pool.install(|| run_experiment(&Registry::builtin(), s, &dir, None, &Silent))
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let first = run(&s);
    assert_eq!((first.ran, first.skipped), (1, 0));
    assert_eq!((run(&s).ran, run(&s).skipped), (0, 1), "unchanged: reused");
    std::fs::write(
        &file,
        base.replacen("gravity_mps2 = 0.981", "gravity_mps2 = 1.5", 1),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let second = run(&s);
    assert_eq!((second.ran, second.skipped), (1, 0), "edited: redone");
    let oracles = std::fs::read_dir(dir.join("oracle"))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter(|e| !e.file_name().to_string_lossy().starts_with("training-"))
                .count()
        })
        .unwrap_or(0);
    assert_eq!(oracles, 2, "one grid oracle per world content");
    let loaded = load(std::slice::from_ref(&dir));
    assert!(loaded.problems.is_empty(), "{:?}", loaded.problems);
    assert_eq!(loaded.curves.len(), 2, "two sources, two curves");
    assert_ne!(loaded.curves[0].label, loaded.curves[1].label);
    for c in &loaded.curves {
        assert_eq!(c.seeds, vec![1]);
        assert!(c.label.contains("{world fixed-hills "), "{}", c.label);
    }
    // A result of the same commit and dirty flag but other sources (another dirty tree) is
    // another build's: redone, never reused.
    for p in result_files(&dir) {
        let text = std::fs::read_to_string(&p).unwrap_or_default();
        let other = text.replacen("\"source_hash\":\"", "\"source_hash\":\"other-", 1);
        assert_ne!(other, text, "the provenance records the sources");
        std::fs::write(&p, other).unwrap_or_else(|e| panic!("{e}"));
    }
    let again = run(&s);
    assert_eq!(
        (again.ran, again.skipped),
        (1, 0),
        "another tree's result is redone"
    );
    assert!(
        again.problems.iter().any(|p| p.contains("sources other-")),
        "{:?}",
        again.problems
    );
}

/// A cached oracle that does not hold one target per evaluation context (truncated, or written
/// for another grid) is solved again, never used (it once was, and the regrets were wrong).
#[test]
fn a_short_cached_oracle_is_not_used() {
    let dir = fresh("exp-short-oracle");
    let s = small_spec();
    let pool = two_threads();
    let run = || {
        pool.install(|| run_experiment(&Registry::builtin(), &s, &dir, None, &Silent))
            .unwrap_or_else(|e| panic!("{e}"))
    };
    run();
    let grid_oracles: Vec<PathBuf> = std::fs::read_dir(dir.join("oracle"))
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| !p.to_string_lossy().contains("training-"))
                .collect()
        })
        .unwrap_or_default();
    assert_eq!(grid_oracles.len(), 1);
    std::fs::write(&grid_oracles[0], b"[]").unwrap_or_else(|e| panic!("{e}"));
    for p in result_files(&dir) {
        std::fs::remove_file(p).unwrap_or_else(|e| panic!("{e}"));
    }
    run();
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&result_files(&dir)[0]).unwrap_or_default())
            .unwrap_or_else(|e| panic!("{e}"));
    let oracle = result["result"]["oracle"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    assert_eq!(oracle.len(), 4, "one target per context of the 2 x 2 grid");
}
