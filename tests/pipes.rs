//! Contract: a reader that goes away changes no outcome. With standard error closed, an error is
//! still status 2 and a command with a note to give still does its work; a recording not delivered
//! (`--save -` with both streams closed) is still status 1. (Standard output closed
//! early, and the recording kept: `viewer_sinks::a_closed_output_pipe_ends_quietly_and_keeps_the_recording`.)

use crate::common::{fcps_closed, flat_run, fresh, scratch_file};

/// A standard error nobody reads (its pipe closed, `fcps … 2>&1 | head`) changes no status: an
/// error is still status 2, and a command with a note to give still finishes its work (both once
/// panicked writing the message, status 101 — mid-experiment, the runs in flight lost).
#[test]
fn a_closed_error_pipe_changes_no_status() {
    let run = |args: &[&str]| fcps_closed(args, (false, true));
    let o = run(&["--world", "no-such-world.toml"]);
    assert_eq!(o.status.code(), Some(2));
    let spike = include_str!("../worlds/fixed-hills.toml").replacen(
        "hill = [",
        "hill = [\n  { x_m = 6.0, y_m = 0.0, height_m = 50.0, spread_m2 = 0.001 },",
        1,
    );
    let path = scratch_file("spike-for-a-closed-stderr.toml", &spike);
    let o = run(&["world", "--world", &path.to_string_lossy()]);
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).contains("height_m = 50.0"));
}

/// With the recording on standard output (`--save -`) and both streams closed, the recording not
/// delivered still decides the status, 1 (the table's failed write once ended the run with 0).
#[test]
fn an_undelivered_recording_is_status_1_whatever_else_is_closed() {
    if !cfg!(feature = "viewer") {
        return;
    }
    let out = fresh("closed-both").to_string_lossy().to_string();
    let o = fcps_closed(&flat_run("20", &out, &["--save", "-"]), (true, true));
    assert_eq!(o.status.code(), Some(1));
}
