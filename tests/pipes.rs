//! Contract: a reader that goes away changes no outcome. With standard error closed, an error is
//! still status 2 and a command with a note to give still does its work. (Standard output closed
//! early, and the recording kept: `viewer_sinks::a_closed_output_pipe_ends_quietly_and_keeps_the_recording`.)

use crate::common::scratch_file;

/// A standard error nobody reads (its pipe closed, `fcps … 2>&1 | head`) changes no status: an
/// error is still status 2, and a command with a note to give still finishes its work (both once
/// panicked writing the message, status 101 — mid-experiment, the runs in flight lost).
#[test]
fn a_closed_error_pipe_changes_no_status() {
    use std::process::{Command, Stdio};
    let run = |args: &[&str]| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_fcps"))
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot run fcps: {e}"));
        drop(child.stderr.take());
        child
            .wait_with_output()
            .unwrap_or_else(|e| panic!("fcps: {e}"))
    };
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
