//! Contract: a run stopped by SIGINT or SIGTERM removes the files it had begun and not finished
//! (a recording's `.partial`, results being written), exits with status 130 and says so; what it
//! had finished stays. A recording's `.partial` lives for the whole run, so a test can catch it.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::fresh;

/// Files under `dir` (recursively) whose name contains `needle`.
fn files_with(dir: &Path, needle: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for p in entries.filter_map(|e| e.ok().map(|e| e.path())) {
            if p.is_dir() {
                stack.push(p);
            } else if p
                .file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.contains(needle))
            {
                found.push(p);
            }
        }
    }
    found
}

fn spawn(args: &[&str]) -> Child {
    match Command::new(env!("CARGO_BIN_EXE_fcps"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
    {
        Ok(c) => c,
        Err(e) => panic!("cannot run fcps: {e}"),
    }
}

/// Waits (bounded) until `ready` holds, then sends `signal` to the child; returns its exit code
/// and standard error.
fn interrupt_when(
    mut child: Child,
    signal: i32,
    ready: impl Fn() -> bool,
) -> (Option<i32>, String) {
    let deadline = Instant::now() + Duration::from_secs(120);
    while !ready() {
        if let Ok(Some(status)) = child.try_wait() {
            panic!("fcps ended ({status}) before the moment to interrupt it");
        }
        assert!(Instant::now() < deadline, "fcps never got there");
        std::thread::sleep(Duration::from_millis(5));
    }
    let Ok(pid) = i32::try_from(child.id()) else {
        panic!("pid out of range");
    };
    // SAFETY: kill(2) on our own child's pid has no memory effects.
    assert_eq!(unsafe { libc::kill(pid, signal) }, 0);
    match child.wait_with_output() {
        Ok(o) => (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        ),
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn sigint_removes_the_recording_in_progress() {
    let out = fresh("interrupt-main");
    let out_s = out.to_string_lossy().into_owned();
    let child = spawn(&[
        "--world",
        "flat",
        "--episodes",
        "1000",
        "--no-oracle",
        "--quiet",
        "--out",
        &out_s,
    ]);
    let (code, stderr) = interrupt_when(child, libc::SIGINT, || {
        !files_with(&out, ".partial").is_empty()
    });
    assert_eq!(code, Some(fcps::cli::INTERRUPTED_EXIT), "{stderr}");
    assert!(
        stderr.contains("interrupted: removed 1 unfinished file"),
        "{stderr}"
    );
    assert!(
        files_with(&out, ".partial").is_empty(),
        "a .partial is left"
    );
    assert!(
        files_with(&out, ".rrd").is_empty(),
        "an unfinished recording was kept"
    );
    assert!(files_with(&out, ".tmp-").is_empty());
}

#[test]
fn sigterm_keeps_finished_runs_and_removes_the_rest() {
    let out = fresh("interrupt-experiment");
    let record = out.join("recordings");
    let (out_s, record_s) = (
        out.to_string_lossy().into_owned(),
        record.to_string_lossy().into_owned(),
    );
    let child = spawn(&[
        "experiment",
        "--worlds",
        "4",
        "--episodes",
        "200",
        "--methods",
        "fcps:authors",
        "--physics",
        "analytic",
        "--threads",
        "1",
        "--quiet",
        "--out",
        &out_s,
        "--record",
        &record_s,
    ]);
    let runs = out.join("runs");
    // Once one run has finished and the next one's recording is being written.
    let (code, stderr) = interrupt_when(child, libc::SIGTERM, || {
        !files_with(&runs, ".json").is_empty() && !files_with(&record, ".partial").is_empty()
    });
    assert_eq!(code, Some(fcps::cli::INTERRUPTED_EXIT), "{stderr}");
    assert!(stderr.contains("interrupted: removed"), "{stderr}");
    assert!(
        files_with(&out, ".partial").is_empty(),
        "a .partial is left"
    );
    assert!(files_with(&out, ".tmp-").is_empty(), "a temporary is left");
    let finished = files_with(&runs, ".json");
    assert!(!finished.is_empty(), "a finished run was removed");
    assert!(finished.len() < 4, "the run was not interrupted");
    // A run's recording is finished just before its result: one more recording than results
    // when the signal came between the two (one thread).
    let recordings = files_with(&record, ".rrd").len();
    assert!(
        recordings == finished.len() || recordings == finished.len() + 1,
        "{recordings} recordings for {} finished runs",
        finished.len()
    );
}
