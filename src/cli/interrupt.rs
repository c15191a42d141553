//! What the binary does when it is stopped by a signal.

/// The exit status of a process stopped by SIGINT, SIGTERM or SIGHUP (the shells' 128 + SIGINT).
pub const INTERRUPTED_EXIT: i32 = 130;

/// On SIGINT, SIGTERM or SIGHUP: remove the files the run has begun and not finished (results
/// being written, a recording's `.partial`; see [`crate::temporaries`]), say so, and exit with
/// [`INTERRUPTED_EXIT`]. Finished files are never touched. Without a handler (one could not be
/// installed) the stale temporaries are removed by the next run instead.
pub fn remove_unfinished_files_on_interrupt() {
    let installed = ctrlc::set_handler(|| {
        let removed = crate::temporaries::remove_all();
        say!("interrupted: removed {removed} unfinished file(s); finished results are kept");
        std::process::exit(INTERRUPTED_EXIT);
    });
    if let Err(e) = installed {
        say!("warning: no interrupt handler ({e}): an interrupted run leaves its unfinished files");
    }
}
