use std::path::{Path, PathBuf};

use fcps::experiment::limits::MemoryBudget;
use fcps::experiment::policy::Policy;
use fcps::experiment::results::write_run;
use fcps::learner::Settings;
use fcps::learner::registry::Registry;

use crate::common::{analytic_config, fcps, run_builtin, world};

fn fresh(name: &str) -> PathBuf {
    crate::common::fresh(&format!("policy-{name}"))
}

/// A run of `method:settings` in the powder world (an environment context: the grid is 3 × 64
/// contexts), written as the main run writes it; returns its directory.
fn saved_run(method: &str, settings: Settings, episodes: usize, out: &Path) -> PathBuf {
    let w = world("powder", 1);
    let mut config = analytic_config(method, settings, episodes, 4);
    // Two checkpoints: the second at the end (the first moves the evaluation stream on).
    config.eval_every = episodes / 2;
    let result = run_builtin(&w, &config, None, &mut fcps::experiment::NoObserver)
        .unwrap_or_else(|e| panic!("{method}:{}: {e}", settings.name()));
    write_run(out, &result).unwrap_or_else(|e| panic!("writing the run: {e}"))
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Every registered method under every settings it supports: the learner loaded back from the
/// written result file gives exactly the greedy launches of the run's last checkpoint (192
/// contexts), and its models are the run's. The passive and outcome arms run past their first
/// refits (40 and 10 shots), so the reload reproduces the refitted hyperparameters, not the
/// starting ones; the active ones run 12 episodes, 3 of them chosen (their entropy search is
/// what costs).
#[test]
fn a_loaded_learner_gives_the_last_checkpoints_launches_for_every_method() {
    let registry = Registry::builtin();
    let out = fresh("every-method");
    for (method, settings) in registry.arms() {
        let active = registry
            .get(method.as_str())
            .is_ok_and(|e| e.chooses != fcps::learner::method::Chooses::Nothing);
        let episodes = if active { 12 } else { 50 };
        let dir = saved_run(method.as_str(), settings, episodes, &out);
        let arm = format!("{method}:{}", settings.name());
        let p = Policy::load(&registry, &dir).unwrap_or_else(|e| panic!("{arm}: {e}"));
        let last = p
            .result
            .checkpoints
            .last()
            .unwrap_or_else(|| panic!("{arm}"));
        assert_eq!(last.episode, episodes, "{arm}");
        let (ctxs, launches) = p.grid().unwrap_or_else(|e| panic!("{arm}: {e}"));
        assert_eq!(ctxs.len(), 192, "{arm}");
        assert_eq!(launches, last.greedy, "{arm}: the reloaded grid launches");
        assert_eq!(p.learner.n_observed(), episodes, "{arm}");
        assert_eq!(p.learner.models(), p.models(), "{arm}");
        if settings == Settings::Tuned && !active {
            let w = world("powder", 1);
            let fresh_learner = analytic_config(method.as_str(), settings, episodes, 4)
                .learner(&registry, &w)
                .unwrap_or_else(|e| panic!("{arm}: {e}"));
            let before: Vec<_> = fresh_learner.models().into_iter().map(|m| m.spec).collect();
            let after: Vec<_> = p.models().iter().map(|m| m.spec.clone()).collect();
            assert_ne!(
                before, after,
                "{arm}: no refit happened, the test would not see one"
            );
        }
        // A single target: deterministic, and inside the square.
        let ctx = p
            .context(2.5, -4.0, &[1.1])
            .unwrap_or_else(|e| panic!("{arm}: {e}"));
        let (a, b) = (p.launch_for(&ctx), p.launch_for(&ctx));
        assert_eq!(a, b, "{arm}");
        let advice = p.advice(&ctx, a);
        assert!(
            advice.expected_reward.is_finite() && advice.reward_sd >= 0.0,
            "{arm}: {advice:?}"
        );
        assert_eq!(
            advice.impact_m.is_some(),
            method.as_str() == "outcome",
            "{arm}: only the outcome model predicts impacts"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// What the saved state carries is what makes the reload exact: with the evaluation stream's
/// position moved, a learner whose greedy search draws random candidates (tuned FCPS-BO) gives
/// other launches; with a hyperparameter of the saved model changed, the load is refused and
/// says which model.
#[test]
fn the_saved_stream_position_and_hyperparameters_are_what_the_reload_checks() {
    let registry = Registry::builtin();
    let out = fresh("tampered");
    let dir = saved_run("fcps", Settings::Tuned, 50, &out);
    let file = dir.join("result.json");
    let text = std::fs::read_to_string(&file).unwrap_or_default();
    let mut v: serde_json::Value =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("result.json: {e}"));
    let last = Policy::load(&registry, &dir)
        .unwrap_or_else(|e| panic!("{e}"))
        .result
        .checkpoints
        .last()
        .map(|c| c.greedy.clone())
        .unwrap_or_default();

    // A replay that would not fit the memory budget is refused before the learner is built.
    let err = Policy::load_within(&registry, &dir, MemoryBudget::Given(1e6))
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        err.contains("result.json: 50 episodes (result file) need about")
            && err.contains("per run of fcps")
            && err.contains("--memory-gb allows 1 MB. Not one run fits within it"),
        "{err}"
    );
    assert!(Policy::load_within(&registry, &dir, MemoryBudget::Given(1e9)).is_ok());

    let mut moved = v.clone();
    moved["policy"]["eval_word_pos"] = serde_json::json!("0");
    assert!(std::fs::write(&file, moved.to_string()).is_ok());
    let p = Policy::load(&registry, &dir).unwrap_or_else(|e| panic!("{e}"));
    let (_, launches) = p.grid().unwrap_or_else(|e| panic!("{e}"));
    let differ = launches.iter().zip(&last).filter(|(a, b)| a != b).count();
    assert!(differ > 0, "the stream position changed nothing");

    let mut damaged = v.clone();
    damaged["policy"]["eval_word_pos"] = serde_json::json!("12x");
    assert!(std::fs::write(&file, damaged.to_string()).is_ok());
    let err = Policy::load(&registry, &dir).err().map(|e| e.to_string());
    assert!(
        err.as_deref()
            .is_some_and(|e| e.contains("eval_word_pos `12x` is not a whole number")),
        "{err:?}"
    );

    v["policy"]["models"][0]["spec"]["noise_sd"] = serde_json::json!(0.123);
    assert!(std::fs::write(&file, v.to_string()).is_ok());
    let err = Policy::load(&registry, &dir).err().map(|e| e.to_string());
    let err = err.unwrap_or_default();
    assert!(
        err.contains("is not the one the run ended with") && err.contains("`reward`"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// `fcps policy` from the command line: text and JSON for a target and the grid; clear errors for
/// a bad run directory, a missing or stale state file, a target outside the square and a wrong
/// environment dimension — none a panic, each exit status 2.
#[test]
fn the_policy_command_answers_and_refuses_clearly() {
    let out = fresh("cli");
    let dir = saved_run("outcome", Settings::Tuned, 30, &out);
    let d = dir.to_string_lossy().into_owned();

    let o = fcps(&["policy", &d, "--target", "3,4", "--env", "1.0"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("model impact") && text.contains("impact_x"),
        "{text}"
    );

    let o = fcps(&["policy", &d, "--grid", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stdout)));
    assert_eq!(v["differing_from_checkpoint"], 0);
    assert_eq!(v["advice"].as_array().map(Vec::len), Some(192));
    assert_eq!(v["checkpoint_episode"], 30);

    // A reward GP after few shots: its posterior mean is above 0 — which no reward can be — at
    // some grid targets, and the text says how many (the count read from the JSON).
    let few = saved_run("fcps", Settings::Authors, 12, &out);
    let f = few.to_string_lossy().into_owned();
    let o = fcps(&["policy", &f, "--grid", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
    let positive = v["advice"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter(|x| x["expected_reward"].as_f64().is_some_and(|r| r > 0.0))
                .count()
        })
        .unwrap_or_default();
    assert!(
        positive > 0,
        "no positive E[reward]: the case is not tested"
    );
    let o = fcps(&["policy", &f, "--grid"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains(&format!("{positive} of the 192 E[reward] are above 0")),
        "{text}"
    );
    // The outcome model's E[reward] is −w·(miss² + sd² + …): never above 0, never the note.
    let o = fcps(&["policy", &d, "--grid"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("192 launches") && !text.contains("are above 0"),
        "{text}"
    );

    let refused = |args: &[&str], says: &str| {
        let o = fcps(args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(says), "{args:?}: {e}");
        assert!(!e.contains("panicked"), "{args:?}: {e}");
    };
    let o_str = out.to_string_lossy().into_owned();
    refused(&["policy", &o_str, "--grid"], "is not a run directory");
    let missing = out.join("nothing-here").to_string_lossy().into_owned();
    refused(&["policy", &missing, "--grid"], "no such run directory");
    refused(
        &["policy", &d, "--target", "30,0"],
        "outside the world's target square; allowed: x in [-11, 11]",
    );
    refused(
        &["policy", &d, "--target", "1,1", "--env", "1,1"],
        "allowed: 1 value(s), within [0.8, 1.2]",
    );
    refused(
        &["policy", &d, "--target", "1,1", "--env", "2"],
        "within [0.8, 1.2]",
    );
    refused(&["policy", &d], "--target");

    let file = dir.join("result.json");
    let text = std::fs::read_to_string(&file).unwrap_or_default();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
    if let Some(m) = v.as_object_mut() {
        m.remove("policy");
    }
    assert!(std::fs::write(&file, v.to_string()).is_ok());
    refused(&["policy", &d, "--grid"], "holds no learner state");
    assert!(std::fs::write(&file, "{ not json").is_ok());
    refused(&["policy", &d, "--grid"], "is not a run's result file");
    let _ = std::fs::remove_dir_all(&out);
}
