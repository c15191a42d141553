//! The recording's sinks never fail a run: a viewer that cannot be spawned falls back to a file,
//! one that cannot be reached or never answers costs a bounded wait and a warning, and `--save`
//! refuses, before the run, any path that is not a regular file; the recording flags out of range
//! are refused, and `fcps recording` refuses a truncated file.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use crate::common::{FLAT_RUN, fcps, flat_run, scratch_dir};

#[test]
fn spawn_without_a_viewer_falls_back_to_a_file() {
    let dir = scratch_dir("viewer-spawn");
    let out = dir.to_str().expect("utf-8 path");
    // A port nothing listens on (a viewer open on the default port would be used instead of
    // spawning one, and the test would pass or fail by what else runs on the machine).
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("ephemeral port")
        .port()
        .to_string();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_fcps"))
        .args(flat_run("12", out, &["--spawn", &port]))
        .env("PATH", "")
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("could not start a viewer"), "{stderr}");
    assert!(dir.join(format!("{FLAT_RUN}.rrd")).exists());
}

/// Runs the binary, failing if it takes longer than `bound`.
fn run_bounded(args: &[&str], bound: Duration) -> (std::process::Output, Duration) {
    let started = Instant::now();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_fcps"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("starts");
    loop {
        if child.try_wait().expect("waits").is_some() {
            break;
        }
        if started.elapsed() > bound {
            let _ = child.kill();
            panic!("fcps {args:?} did not finish within {bound:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    (child.wait_with_output().expect("output"), started.elapsed())
}

#[test]
fn connect_to_nothing_finishes_in_bounded_time_warns_and_keeps_results() {
    // A free ephemeral port where nothing listens.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("ephemeral port")
        .port();
    let dir = scratch_dir("viewer-connect");
    let out = dir.to_str().expect("utf-8 path");
    let addr = format!("127.0.0.1:{port}");
    let (o, _) = run_bounded(
        &flat_run("30", out, &["--connect", &addr]),
        Duration::from_secs(60),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains(&format!(
            "no viewer is listening at rerun+http://{addr}/proxy"
        )),
        "{stderr}"
    );
    assert!(stderr.contains("saving the recording to"), "{stderr}");
    assert!(dir.join(format!("{FLAT_RUN}/result.json")).exists());
    // The recording is kept in a file instead.
    assert!(dir.join(format!("{FLAT_RUN}.rrd")).exists());
}

#[test]
fn a_viewer_that_never_answers_costs_at_most_the_flush_timeout() {
    // Something accepts TCP connections and never speaks: the SDK's queue to it fills up.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("listener");
    let addr = listener.local_addr().expect("address").to_string();
    let held = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let keep = held.clone();
    std::thread::spawn(move || {
        for s in listener.incoming().flatten() {
            if let Ok(mut k) = keep.lock() {
                k.push(s);
            }
        }
    });
    let dir = scratch_dir("viewer-silent");
    let out = dir.to_str().expect("utf-8 path");
    // The same run unrecorded: what the run itself costs here, now.
    let base_dir = scratch_dir("viewer-silent-base");
    let (base, alone) = run_bounded(
        &flat_run(
            "100",
            base_dir.to_str().expect("utf-8 path"),
            &["--no-record"],
        ),
        Duration::from_secs(90),
    );
    assert!(base.status.success());
    let (o, took) = run_bounded(
        &flat_run("100", out, &["--connect", &addr]),
        Duration::from_secs(90),
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    // The recording asked for was not delivered: said, and the exit status is 1.
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("not delivered"), "{stderr}");
    assert!(stderr.contains("gave up after 6 s"), "{stderr}");
    assert!(dir.join(format!("{FLAT_RUN}/result.json")).exists());
    // Closing waits at most the 5 s flush timeout and a second on top of the run; 3 s more for
    // a run on a busy machine (measured: about 6 s over the unrecorded run).
    let over = took.saturating_sub(alone);
    assert!(
        over <= Duration::from_secs(9),
        "took {took:?}, {over:?} more than the unrecorded run"
    );
}

/// `--save` checks its path before any work: a directory (or a path ending in `/`) is refused with
/// status 2 and nothing run; a character device or a FIFO is written into and never replaced; a
/// missing directory is created with a note; a path under a regular file, or in a directory where
/// no file can be created, is refused before the run.
#[test]
fn save_never_replaces_what_is_not_a_regular_file() {
    let dir = scratch_dir("viewer-save-targets");
    let out = dir.join("out");
    let out_s = out.to_str().expect("utf-8 path").to_string();
    let result = out.join(format!("{FLAT_RUN}/result.json"));
    let save = |path: &str| fcps(&flat_run("10", &out_s, &["--save", path]));
    for (path, why) in [
        (
            dir.to_str().expect("utf-8").to_string(),
            "it is a directory",
        ),
        (format!("{}/sub/", dir.display()), "a path ending in `/`"),
    ] {
        let o = save(&path);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{path}: {err}");
        assert!(err.contains(why) && err.contains("allowed:"), "{err}");
        assert!(!result.exists(), "refused before the run");
        assert!(!std::path::Path::new(&format!("{path}.partial")).exists());
    }
    // A character device stays one.
    let o = save("/dev/null");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    {
        use std::os::unix::fs::FileTypeExt;
        let t = std::fs::metadata("/dev/null")
            .expect("/dev/null")
            .file_type();
        assert!(t.is_char_device());
        assert!(!std::path::Path::new("/dev/null.partial").exists());
    }
    // `-`: standard output carries the whole recording (footer included); the run's own text goes
    // to stderr, and no file named `-` appears.
    let o = save("-");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_eq!(o.stdout.get(..4), Some(&b"RRF2"[..]), "{err}");
    assert!(
        err.contains("results:") && err.contains("standard output"),
        "{err}"
    );
    let piped = dir.join("from-stdout.rrd");
    std::fs::write(&piped, &o.stdout).expect("write");
    assert!(fcps::viewer::read::has_footer(&piped).expect("opens"));
    assert!(
        !fcps::viewer::read::chunks(&piped)
            .expect("decodes")
            .is_empty()
    );
    assert!(!out.join("-").exists() && !std::path::Path::new("-").exists());
    // A FIFO is written into: a reader gets the recording, the FIFO stays a FIFO.
    let fifo = dir.join("pipe.rrd");
    let c = std::ffi::CString::new(fifo.to_str().expect("utf-8")).expect("no NUL");
    // SAFETY: mkfifo reads a NUL-terminated path; nothing else is touched.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(&fifo).map(|b| b.len()).unwrap_or(0))
    };
    let o = save(fifo.to_str().expect("utf-8"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        reader.join().unwrap_or(0) > 1000,
        "the reader got the recording"
    );
    {
        use std::os::unix::fs::FileTypeExt;
        let t = std::fs::symlink_metadata(&fifo).expect("fifo").file_type();
        assert!(t.is_fifo(), "still a FIFO");
    }
    // A missing directory is created, and said.
    let deep = dir.join("new/deeper/r.rrd");
    let o = save(deep.to_str().expect("utf-8"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("note: creating") && deep.is_file(), "{err}");
    // Under a regular file no directory can be made: refused before the run (it once ran the
    // whole run and then said the recording was not written), however deep below the file.
    let file = dir.join("plain.txt");
    std::fs::write(&file, b"x").expect("write");
    std::fs::remove_file(&result).expect("the last run's result");
    for under in ["r.rrd", "sub/deeper/r.rrd"] {
        let o = save(file.join(under).to_str().expect("utf-8"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains("a parent on its path exists and is not a directory")
                && err.contains("allowed:"),
            "{err}"
        );
        assert!(!result.exists(), "refused before the run");
    }
    // A directory where no file can be made (procfs refuses new files, whoever asks): the
    // recording cannot open, so nothing is run (it once ran the whole run, then warned, status 1).
    if std::path::Path::new("/proc/self").exists() {
        let o = save("/proc/fcps-cannot-be-created.rrd");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains("cannot record") && err.contains("nothing was run"),
            "{err}"
        );
        assert!(!result.exists(), "refused before the run");
    }
}

#[test]
fn recording_flags_out_of_range_are_refused() {
    let o = fcps(&[
        "--world",
        "flat",
        "--episodes",
        "12",
        "--posterior-every",
        "100001",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--posterior-every")
            && err.contains("100001")
            && err.contains("from 0 to 100000"),
        "{err}"
    );
    let o = fcps(&["--world", "flat", "--episodes", "12", "--connect", "nohost"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("expected HOST:PORT; accepted: HOST:PORT"));
    let o = fcps(&["--world", "flat", "--spawn", "--no-record"]);
    assert_eq!(o.status.code(), Some(2));
    for port in ["0", "65536", "-1"] {
        let o = fcps(&["--world", "flat", "--episodes", "12", "--spawn", port]);
        assert_eq!(o.status.code(), Some(2), "--spawn {port}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("--spawn") && err.contains("a whole number from 1 to 65535"),
            "{err}"
        );
    }
    let garbage = crate::common::scratch_file("not-a-recording.rrd", "hello\n");
    let o = fcps(&["recording", garbage.to_str().expect("utf-8")]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("is not a readable .rrd recording"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = fcps(&["recording", "/nonexistent/x.rrd"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/x.rrd"));
}

/// `fcps recording` refuses a file cut short (no RRD footer, as `rerun rrd verify` does) and lists
/// the recording's data entities without the viewer layout's.
#[test]
fn recording_summary_refuses_a_truncated_file_and_leaves_out_the_layout() {
    let dir = scratch_dir("viewer-truncated");
    let file = dir.join("whole.rrd");
    let out = dir.to_str().expect("utf-8 path");
    let o = fcps(&flat_run(
        "12",
        out,
        &["--save", file.to_str().expect("utf-8")],
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (data, layout) = fcps::viewer::read::chunks_by_store(&file).expect("reads");
    assert!(!data.is_empty() && !layout.is_empty());
    let layout_paths: BTreeSet<String> =
        layout.iter().map(|c| c.entity_path().to_string()).collect();
    let o = fcps(&["recording", file.to_str().expect("utf-8")]);
    let listed = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{listed}");
    assert!(
        listed.contains("of the viewer layout, not listed"),
        "{listed}"
    );
    assert!(listed.contains("world/terrain"), "{listed}");
    assert!(
        listed
            .lines()
            .any(|l| l.split_whitespace().collect::<Vec<_>>() == ["3D", "world", "scene"]),
        "{listed}"
    );
    for p in &layout_paths {
        let p = p.strip_prefix('/').unwrap_or(p);
        assert!(
            !listed
                .lines()
                .any(|l| l.split_whitespace().next() == Some(p)),
            "layout entity {p} listed: {listed}"
        );
    }
    let bytes = std::fs::read(&file).expect("read");
    let cut = dir.join("cut.rrd");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).expect("write");
    assert!(!fcps::viewer::read::has_footer(&cut).expect("opens"));
    assert!(fcps::viewer::read::has_footer(&file).expect("opens"));
    let o = fcps(&["recording", cut.to_str().expect("utf-8")]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("is truncated: it has no RRD footer"), "{err}");
}

/// A reader that stops reading (`fcps … | head`) is not a failure and costs nothing written: the
/// main run's recording is finished before its table is printed, and the binary ends with status
/// 0 and no message (it once panicked on `failed printing to stdout: Broken pipe`, status 101, or
/// returned the write error before finishing the recording). Standard output here is a pipe whose
/// reading end is closed before the run prints anything.
#[test]
fn a_closed_output_pipe_ends_quietly_and_keeps_the_recording() {
    let dir = scratch_dir("closed-pipe");
    let out = dir.to_str().expect("utf-8 path").to_string();
    let spawn = |args: &[&str]| crate::common::fcps_closed(args, (true, false));
    for args in [
        flat_run("20", &out, &[]),
        vec![
            "parity",
            "--world",
            "flat",
            "--launches",
            "300",
            "--worst",
            "300",
        ],
    ] {
        let o = spawn(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {err}");
        assert!(!err.contains("panicked") && !err.contains("error"), "{err}");
    }
    let rrd = dir.join(format!("{FLAT_RUN}.rrd"));
    assert!(
        fcps::viewer::read::has_footer(&rrd).unwrap_or(false),
        "the recording is whole"
    );
    assert!(dir.join(format!("{FLAT_RUN}/result.json")).is_file());
}
