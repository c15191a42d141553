//! Contract: a malformed world file, a missing field, a negative spread, bounds with min > max, a
//! NaN, an interval of other than two values, a cell size that does not divide the terrain, an unknown world, and a launch outside the
//! bounds (or NaN) on the command line, a count out of range or not a whole number, a target too
//! far to score, a flag that would be ignored, an experiment parameter both fixed and swept, a
//! shard with no world, an output that is not a directory and a world or experiment file longer
//! than 16 MiB (or a device with no end) each give an error — never a panic,
//! and before any work — that names the file or flag, the field, and what is allowed.

use fcps::world::{World, WorldError};

use crate::common::{fcps, flat_run, fresh, scratch_file};

const PAPER: &str = include_str!("../worlds/fixed-hills.toml");

/// Loads `text` as a world file named `name`, expecting an error, and returns its message.
fn load_error(name: &str, text: &str) -> (WorldError, String) {
    let path = scratch_file(name, text);
    match World::from_file(&path, 1) {
        Ok(_) => panic!("{name} must not load"),
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains(name), "the message names the file: {msg}");
            (e, msg)
        }
    }
}

/// The fixture's line that starts with `key`.
fn fixture_line(key: &str) -> &'static str {
    PAPER
        .lines()
        .find(|l| l.starts_with(key))
        .unwrap_or_else(|| panic!("the fixture has a `{key}` line"))
}

fn replace(from: &str, to: &str) -> String {
    assert!(PAPER.contains(from), "test fixture lost `{from}`");
    PAPER.replacen(from, to, 1)
}

#[test]
fn malformed_toml_names_the_line() {
    let (e, msg) = load_error("malformed.toml", &replace("[launch]", "[launch"));
    assert!(matches!(e, WorldError::Parse { .. }), "{msg}");
    assert!(msg.contains("line"), "{msg}");
}

#[test]
fn missing_field_is_named() {
    let (e, msg) = load_error("missing.toml", &replace("gravity_mps2 = 0.981\n", ""));
    assert!(matches!(e, WorldError::Parse { .. }), "{msg}");
    assert!(msg.contains("gravity_mps2"), "{msg}");
}

/// An interval of three values was once cut to its first two without a word.
#[test]
fn interval_of_three_values_is_rejected() {
    let line = fixture_line("speed_mps");
    let (e, msg) = load_error("three.toml", &replace(line, "speed_mps = [0.1, 2.0, 5.0]"));
    assert!(matches!(e, WorldError::Parse { .. }), "{msg}");
    assert!(
        msg.contains("speed_mps") && msg.contains("2 numbers") && msg.contains("got 3"),
        "{msg}"
    );
    let (_, msg) = load_error("one.toml", &replace(line, "speed_mps = [0.1]"));
    assert!(msg.contains("got 1"), "{msg}");
}

#[test]
fn misspelt_field_is_rejected() {
    let (_, msg) = load_error("misspelt.toml", &replace("gravity_mps2", "gravity"));
    assert!(msg.contains("gravity"), "{msg}");
}

#[test]
fn negative_spread_names_the_hill_and_the_range() {
    let (e, msg) = load_error(
        "spread.toml",
        &replace(
            "height_m = 0.4, spread_m2 = 8.0",
            "height_m = 0.4, spread_m2 = -8.0",
        ),
    );
    match e {
        WorldError::Invalid {
            field,
            value,
            allowed,
            ..
        } => {
            assert_eq!(field, "hills.hill[2].spread_m2");
            assert_eq!(value, "-8");
            assert!(allowed.contains("[0.001, 1000000]"), "{allowed}");
        }
        other => panic!("{other}"),
    }
    assert!(msg.contains("spread_m2"), "{msg}");
}

#[test]
fn bounds_with_min_above_max_are_named() {
    let (e, msg) = load_error(
        "bounds.toml",
        &replace("speed_mps = [0.1, 5.0]", "speed_mps = [5.0, 0.1]"),
    );
    match e {
        WorldError::Invalid { field, allowed, .. } => {
            assert_eq!(field, "launch.speed_mps");
            assert!(allowed.contains("min <= max"), "{allowed}");
        }
        other => panic!("{other}"),
    }
    assert!(msg.contains("[5, 0.1]"), "{msg}");
}

#[test]
fn nan_in_a_world_file_is_named() {
    let (e, msg) = load_error(
        "nan.toml",
        &replace("gravity_mps2 = 0.981", "gravity_mps2 = nan"),
    );
    match e {
        WorldError::Invalid { field, allowed, .. } => {
            assert_eq!(field, "gravity_mps2");
            assert!(allowed.contains("finite"), "{allowed}");
        }
        other => panic!("{other}"),
    }
    assert!(msg.contains("NaN"), "{msg}");
}

/// A flight limit and a step that would take rapier 10⁸ substeps to a timed-out flight (a shot
/// that ran for minutes, its recorded trajectory growing all the while) are refused, with the
/// step that would do; that step, exactly at the bound, loads.
#[test]
fn a_flight_of_more_substeps_than_the_bound_is_refused() {
    let with_dt = |dt: &str| {
        replace("max_secs = 60.0", "max_secs = 1000.0").replacen(
            "dt_secs = 0.016666666666666666",
            &format!("dt_secs = {dt}"),
            1,
        )
    };
    let (e, msg) = load_error("many-steps.toml", &with_dt("0.00001"));
    assert!(
        matches!(e, WorldError::Invalid { ref field, .. } if field == "rapier.dt_secs"),
        "{e}"
    );
    assert!(
        msg.contains("at most 10000000 rapier substeps a flight")
            && msg.contains("dt_secs >= 0.0001"),
        "{msg}"
    );
    let path = scratch_file("at-the-step-bound.toml", &with_dt("0.0001"));
    if let Err(e) = World::from_file(&path, 1) {
        panic!("{e}");
    }
}

#[test]
fn cell_that_does_not_divide_the_terrain_is_named() {
    let (e, _) = load_error("cell.toml", &replace("cell_m = 0.05", "cell_m = 0.07"));
    assert!(
        matches!(e, WorldError::Invalid { ref field, .. } if field == "terrain.cell_m"),
        "{e}"
    );
}

#[test]
fn unknown_world_lists_the_shipped_ones() {
    let out = fcps(&["world", "--world", "no-such-world"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no-such-world") && err.contains("fixed-hills") && err.contains("random"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn launch_outside_bounds_names_the_flag_and_range() {
    let out = fcps(&[
        "shoot",
        "--world",
        "flat",
        "--elevation-rad",
        "1.5",
        "--azimuth-rad",
        "0",
        "--speed-mps",
        "3",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--elevation-rad") && err.contains("[0.01, 1.3707963267948966]"),
        "{err}"
    );
    assert!(out.stdout.is_empty(), "nothing printed as a result");
}

#[test]
fn nan_launch_is_rejected() {
    let out = fcps(&[
        "shoot",
        "--world",
        "flat",
        "--elevation-rad",
        "0.5",
        "--azimuth-rad",
        "0",
        "--speed-mps",
        "NaN",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--speed-mps") && err.contains("NaN") && err.contains("[0.1, 5]"),
        "{err}"
    );
}

/// A good shot in `flat`, for flags to be added to.
const FLAT_SHOT: [&str; 9] = [
    "shoot",
    "--world",
    "flat",
    "--elevation-rad",
    "0.5",
    "--azimuth-rad",
    "0",
    "--speed-mps",
    "3",
];

/// [`FLAT_SHOT`] and `extra`.
fn flat_shot<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    FLAT_SHOT
        .iter()
        .copied()
        .chain(extra.iter().copied())
        .collect()
}

#[test]
fn malformed_target_is_rejected() {
    let out = fcps(&flat_shot(&["--target", "1;2"]));
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("X,Y"), "{err}");
}

/// Exits with status 2 and a message containing every one of `needles`.
fn refused(args: &[&str], needles: &[&str]) {
    let out = fcps(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` missing in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

/// A world or experiment file longer than 16 MiB is refused at that bound, before it is parsed
/// (a comment of 16 MiB + 1 bytes would otherwise parse and fail for the missing `name`); a device
/// with no end (`/dev/zero`) is refused the same way instead of read until memory runs out, as it
/// once was.
#[test]
fn files_past_the_length_bound_are_refused_unread() {
    let long = format!("#{}\n", "a".repeat(16 << 20));
    let path = scratch_file("longer-than-the-bound.toml", &long);
    let path = path.to_string_lossy();
    let bound = "longer than 16 MiB";
    refused(&["world", "--world", &path], &[&path, bound]);
    refused(&["experiment", "--file", &path], &[&path, bound]);
    if cfg!(target_os = "linux") {
        refused(&["--world", "/dev/zero"], &["/dev/zero", bound]);
        refused(
            &["experiment", "--file", "/dev/zero"],
            &["/dev/zero", bound],
        );
    }
}

/// Counts out of range, negative or not whole say what is allowed (they once said "unexpected
/// argument" or "invalid digit", or spawned 100000 threads).
#[test]
fn counts_say_what_is_allowed() {
    refused(
        &["--episodes", "-5"],
        &["--episodes", "a whole number from 1 to 100000"],
    );
    refused(&["--episodes", "1e12"], &["1e12", "from 1 to 100000"]);
    refused(&["--episodes", "0"], &["from 1 to 100000"]);
    refused(&["--seed", "-1"], &["--seed", "a whole number from 0 to"]);
    refused(
        &["experiment", "--threads", "100000"],
        &["--threads", "from 1 to 1024"],
    );
    refused(
        &["experiment", "--worlds", "0"],
        &["--worlds", "from 1 to 10000"],
    );
    refused(
        &["parity", "--launches", "100000000000"],
        &["--launches", "from 1 to 10000000"],
    );
}

/// A huge number is shown as 1e300, not in 301 digits; a gravity so large that the simulator
/// would never finish a shot (it once hung) is refused with its range.
#[test]
fn huge_numbers_are_shown_short_and_refused() {
    let shot = |world: &str, speed: &str| {
        let args = [
            "shoot",
            "--world",
            world,
            "--elevation-rad",
            "0.5",
            "--azimuth-rad",
            "0",
            "--speed-mps",
            speed,
        ];
        let out = fcps(&args);
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    let (code, err) = shot("flat", "1e300");
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("1e300") && !err.contains("0000000000"),
        "{err}"
    );
    let line = fixture_line("gravity_mps2");
    let (e, msg) = load_error("heavy.toml", &replace(line, "gravity_mps2 = 1e300"));
    assert!(matches!(e, WorldError::Invalid { .. }), "{msg}");
    assert!(
        msg.contains("gravity_mps2") && msg.contains("1e300") && msg.contains("[0.001, 1000]"),
        "{msg}"
    );
}

/// A target so far that the reward overflows, and `--trajectory` without `--json` (once silently
/// ignored), are refused.
#[test]
fn shoot_refuses_what_it_cannot_honour() {
    refused(
        &flat_shot(&["--target", "1e308,1e308"]),
        &["--target", "1000000"],
    );
    refused(&flat_shot(&["--trajectory"]), &["--json"]);
}

/// A parameter both fixed and swept (the sweep once won silently), an arm listed twice, a shard that selects no world
/// (once "no usable results" after the run) and an output that is a file are refused before any
/// work.
#[test]
fn experiment_inputs_are_checked_first() {
    let f = scratch_file(
        "set-and-sweep.toml",
        "worlds = 1\n[set]\n\"learner.kappa\" = 1.0\n[sweep]\n\"learner.kappa\" = [0.5, 2.0]\n",
    );
    refused(
        &["experiment", "--file", &f.to_string_lossy()],
        &["learner.kappa", "[set]", "[sweep]"],
    );
    // A seed listed twice (once counted as two worlds), and sweeps whose product is 8·10⁹
    // points (once made, point by point, before they were counted: memory ran out first).
    let seeds = scratch_file("seed-twice.toml", "seeds = [3, 1, 3]\n");
    refused(
        &["experiment", "--file", &seeds.to_string_lossy()],
        &["seed-twice.toml", "seeds lists 3 twice"],
    );
    let values: Vec<String> = (0..2000)
        .map(|k| format!("{}", 0.1 + k as f64 * 1e-3))
        .collect();
    let values = values.join(", ");
    let sweeps = scratch_file(
        "sweep-product.toml",
        &format!(
            "worlds = 1\n[sweep]\n\"learner.kappa\" = [{values}]\n\"learner.noise_sd\" = [{values}]\n\"learner.signal_sd\" = [{values}]\n"
        ),
    );
    refused(
        &["experiment", "--file", &sweeps.to_string_lossy()],
        &[
            "runs (worlds × sweep points × repeats × arms)",
            "allowed 1 to 1000000",
        ],
    );
    // An arm named twice (once run once, silently) is refused on the flag and in a file, the
    // spelling the user gave named.
    refused(
        &[
            "experiment",
            "--methods",
            "fcps:authors,bocps:tuned, fcps:authors",
        ],
        &["--methods", "arm `fcps:authors` is listed twice"],
    );
    let twice = scratch_file(
        "arm-twice.toml",
        "worlds = 1\nmethods = [\"outcome:tuned\", \"outcome:tuned\"]\n",
    );
    refused(
        &["experiment", "--file", &twice.to_string_lossy()],
        &["arm-twice.toml", "arm `outcome:tuned` is listed twice"],
    );
    refused(
        &["experiment", "--worlds", "2", "--shard", "3/4", "--quiet"],
        &["--shard 3/4", "selects no world"],
    );
    let file = scratch_file("not-a-dir", "x");
    let out = file.to_string_lossy().to_string();
    refused(
        &[
            "experiment",
            "--worlds",
            "1",
            "--episodes",
            "10",
            "--out",
            &out,
            "--quiet",
        ],
        &["--out", "not a directory"],
    );
    refused(
        &[
            "--world",
            "flat",
            "--episodes",
            "10",
            "--out",
            &out,
            "--quiet",
        ],
        &["--out", "not a directory"],
    );
    // Under a file: the file is named (the main run once blamed `--save`, which was not given,
    // for its default recording under --out).
    let under = format!("{out}/sub");
    refused(
        &["--world", "flat", "--episodes", "10", "--out", &under],
        &[&format!("--out {under}: {out} is not a directory")],
    );
    refused(
        &["experiment", "--worlds", "1", "--out", &under, "--quiet"],
        &[&format!("--out {under}: {out} is not a directory")],
    );
    let some_dir = fresh("report-input");
    std::fs::create_dir_all(&some_dir).unwrap_or_else(|e| panic!("{e}"));
    let some_dir = some_dir.to_string_lossy().to_string();
    refused(
        &["report", &some_dir, "--out", &out],
        &["--out", "not a directory"],
    );
    // A file among the report's inputs is named as such (it was once called `--out`, the flag
    // its default comes from, though none was given).
    refused(
        &["report", &out],
        &[&format!("{out}: not a directory"), "experiment directories"],
    );
    // `--record FILE` once warned "not recording" and ran every run unrecorded, status 0.
    if !cfg!(feature = "viewer") {
        return;
    }
    refused(
        &[
            "experiment",
            "--worlds",
            "1",
            "--episodes",
            "10",
            "--methods",
            "fcps:authors",
            "--out",
            &some_dir,
            "--record",
            &out,
            "--quiet",
        ],
        &["--record", "not a directory"],
    );
    assert!(
        std::fs::read_dir(&some_dir).is_ok_and(|mut d| d.next().is_none()),
        "nothing written before the refusal"
    );
}

/// Episodes whose GP matrices would not fit the memory budget are refused before any work:
/// `--episodes 100000` was accepted, and its matrices alone (L and W = L⁻¹, 10¹⁰ entries each)
/// would have asked for 160 GB partway through. The budget is given, so the test does not depend
/// on this machine's memory. `--out` names a regular file: the memory refusal must come before
/// the output check (and before anything is written), and without it each command fails at once
/// on the output, not hours into a run.
#[test]
fn episodes_beyond_the_memory_budget_are_refused_first() {
    let dir = fresh("memory-refused");
    let out = dir.to_string_lossy().to_string();
    let blocker = scratch_file("memory-refused-out", "not a directory\n");
    let blocked = blocker.to_string_lossy().to_string();
    refused(
        &flat_run("20000", &blocked, &["--memory-gb", "1"]),
        &[
            "20000 episodes (--episodes)",
            "of fcps",
            "--memory-gb allows 1.0 GB",
            "Allowed within it: at most ",
        ],
    );
    refused(
        &[
            "experiment",
            "--worlds",
            "2",
            "--methods",
            "fcps:authors,outcome:fixed",
            "--episodes",
            "3000",
            "--threads",
            "2",
            "--memory-gb",
            "1",
            "--out",
            &blocked,
            "--quiet",
        ],
        &[
            "3000 episodes (--episodes)",
            "of outcome",
            "2 runs at once",
            "fewer --threads",
        ],
    );
    // The preset's own length is what is checked when no --episodes is given.
    refused(
        &[
            "experiment",
            "--preset",
            "paper",
            "--threads",
            "1",
            "--memory-gb",
            "0.01",
            "--out",
            &blocked,
        ],
        &["400 episodes (--preset paper)"],
    );
    assert_eq!(
        std::fs::read_to_string(&blocker).ok().as_deref(),
        Some("not a directory\n"),
        "nothing is written before the refusal"
    );
    for bad in ["0", "-1", "nan", "inf", "2e6"] {
        refused(
            &flat_run("20", &out, &["--memory-gb", bad]),
            &["--memory-gb", "a number of GB from 0.001 to 1000000"],
        );
    }
    // Within the budget the run goes ahead.
    let ok = fcps(&flat_run(
        "12",
        &out,
        &["--memory-gb", "1", "--physics", "analytic", "--no-record"],
    ));
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
}

/// An OS error is said once (it was printed twice: in the library's message and again as its
/// cause).
#[test]
fn os_errors_are_said_once() {
    let dir = std::env::temp_dir();
    let out = fcps(&[
        "shoot",
        "--world",
        &dir.to_string_lossy(),
        "--elevation-rad",
        "0.5",
        "--azimuth-rad",
        "0",
        "--speed-mps",
        "1",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.matches("os error").count(), 1, "{err}");
}
