//! Repeats per world: repeat r > 0 re-seeds the targets, initial shots, noise and learner of a
//! world (same hills), paired across arms, and repeat 0 is the plain run; out-of-range repeats
//! and run counts are refused by flag and by file.

use std::path::Path;

use fcps::experiment::runner::{ExperimentSpec, Silent, run_experiment};
use fcps::learner::registry::Registry;
use fcps::report::load;

use crate::common::{fcps, fresh};
use crate::experiment::{result_files, spec, two_threads};

#[test]
fn repeats_reseed_a_world_paired_across_arms_and_repeat_zero_is_the_plain_run() {
    use fcps::experiment::stored::{StoredResult, read_stored};
    let with_spec = |repeats: usize| ExperimentSpec {
        seeds: vec![1, 2],
        repeats,
        ..spec()
    };
    let (plain, repeated) = (fresh("exp-plain"), fresh("exp-repeats"));
    let pool = two_threads();
    for (dir, r) in [(&plain, 1), (&repeated, 2)] {
        let out = pool
            .install(|| run_experiment(&Registry::builtin(), &with_spec(r), dir, None, &Silent))
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(out.problems.is_empty(), "{:?}", out.problems);
    }
    let read = |p: &Path| -> StoredResult { read_stored(p).unwrap_or_else(|e| panic!("{e}")) };
    let plain_files = result_files(&plain);
    let files = result_files(&repeated);
    assert_eq!((plain_files.len(), files.len()), (4, 8));
    // Repeat 0 is the plain run: same file name, bit-identical episodes and checkpoints.
    for p in &plain_files {
        let name = p.file_name().unwrap_or_default();
        let (a, b) = (read(p), read(&repeated.join("runs").join(name)));
        assert_eq!(a.result.episodes, b.result.episodes, "{name:?}");
        assert_eq!(a.result.checkpoints, b.result.checkpoints, "{name:?}");
        assert_eq!(a.training_regret, b.training_regret, "{name:?}");
    }
    let runs: Vec<StoredResult> = files.iter().map(|p| read(p)).collect();
    let find = |method: &str, seed: u64, repeat: usize| {
        runs.iter()
            .find(|s| {
                s.identity.method.as_str() == method
                    && s.identity.world_seed == seed
                    && s.identity.repeat == repeat
            })
            .unwrap_or_else(|| panic!("no {method} seed {seed} repeat {repeat}"))
    };
    for seed in [1, 2] {
        let (r0, r1) = (find("fcps", seed, 0), find("fcps", seed, 1));
        // Same hills, new streams: targets, initial launches and noise all differ.
        assert_eq!(r0.identity.world_content, r1.identity.world_content);
        let (e0, e1) = (&r0.result.episodes, &r1.result.episodes);
        assert!(e0.iter().zip(e1).all(|(a, b)| a.target != b.target));
        assert_ne!(e0[0].commanded, e1[0].commanded);
        let noise = |e: &fcps::experiment::EpisodeRecord| {
            e.realised.elevation_rad - e.commanded.elevation_rad
        };
        assert_ne!(noise(&e0[0]), noise(&e1[0]));
        // Paired across arms within a repeat: the same targets, initial launches and noise.
        let b1 = &find("bocps", seed, 1).result.episodes;
        assert!(e1.iter().zip(b1).all(|(a, b)| a.target == b.target));
        assert!(
            e1.iter()
                .zip(b1)
                .take(9)
                .all(|(a, b)| a.commanded == b.commanded && a.realised == b.realised)
        );
    }
    // The report: a world's value is the mean of its repeats; the spread section names 4 runs.
    let loaded = load(std::slice::from_ref(&repeated));
    assert!(loaded.problems.is_empty(), "{:?}", loaded.problems);
    assert_eq!(loaded.curves.len(), 2);
    for c in &loaded.curves {
        assert_eq!(c.seeds, vec![1, 2]);
        assert_eq!(c.repeats, vec![vec![0, 1], vec![0, 1]]);
        for (k, worlds) in c.run_rewards.iter().enumerate() {
            for (w, reps) in worlds.iter().enumerate() {
                let method = c.method.as_str();
                let expect: Vec<f64> = (0..2)
                    .map(|r| find(method, c.seeds[w], r).result.checkpoints[k].mean_reward)
                    .collect();
                assert_eq!(reps, &expect);
                assert_eq!(c.rewards[k][w], (expect[0] + expect[1]) / 2.0);
            }
        }
    }
    let summary = fcps::report::summary_md(&Registry::builtin(), &loaded);
    assert!(
        summary.contains("between worlds and within them")
            && summary.contains("| fcps:authors@analytic-e20 | 2 | 4 |"),
        "{summary}"
    );
    // Without repeats the section is left out.
    let plain_summary =
        fcps::report::summary_md(&Registry::builtin(), &load(std::slice::from_ref(&plain)));
    assert!(!plain_summary.contains("within them"), "{plain_summary}");
}

#[test]
fn repeats_out_of_range_are_refused_by_flag_and_file() {
    for bad in ["0", "1001", "-1"] {
        let out = fcps(&["experiment", "--repeats", bad, "--quiet"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad}: {err}");
        assert!(
            err.contains("--repeats") && err.contains("a whole number from 1 to 1000"),
            "{err}"
        );
    }
    let file = crate::common::scratch_file("repeats.toml", "repeats = 0\n");
    let out = fcps(&["experiment", "--file", &file.to_string_lossy(), "--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("repeats = 0 is out of range: allowed 1 to 1000"),
        "{err}"
    );
    // A count the machine cannot bear is refused before any work.
    let file = crate::common::scratch_file("runs.toml", "worlds = 10000\nrepeats = 1000\n");
    let out = fcps(&["experiment", "--file", &file.to_string_lossy(), "--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("runs (worlds × sweep points × repeats × arms)"),
        "{err}"
    );
}
