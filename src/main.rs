//! The `fcps` binary: parse the flags, run, print an error once (none when the reader of its output
//! stopped reading).

use std::io::Write;
use std::process::ExitCode;

fn main() -> ExitCode {
    fcps::cli::remove_unfinished_files_on_interrupt();
    match fcps::cli::run(std::env::args_os()) {
        Ok(code) => code,
        Err(e) if fcps::cli::is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            // Not `eprintln!`: a standard error nobody reads must not turn an error into a panic.
            let _ = writeln!(std::io::stderr(), "error: {}", fcps::cli::error_message(&e));
            ExitCode::from(2)
        }
    }
}
