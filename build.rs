//! Records the build's provenance for result files: git commit and dirty flag, rustc version and a
//! hash of Cargo.lock. Missing tools give "unknown", never a failed build.

use std::process::Command;

fn run(cmd: &str, args: &[&str]) -> Option<String> {
    let out = Command::new(cmd).args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    println!("cargo:rerun-if-changed=.git/HEAD");
    println!("cargo:rerun-if-changed=.git/index");
    println!("cargo:rerun-if-changed=Cargo.lock");
    let commit = run("git", &["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let dirty = run("git", &["status", "--porcelain", "--untracked-files=no"])
        .map_or("unknown".to_string(), |s| (!s.is_empty()).to_string());
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let rustc_version = run(&rustc, &["--version"]).unwrap_or_else(|| "unknown".into());
    let lock = std::fs::read("Cargo.lock").unwrap_or_default();
    let hash = lock.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    });
    println!("cargo:rustc-env=FCPS_GIT_COMMIT={commit}");
    println!("cargo:rustc-env=FCPS_GIT_DIRTY={dirty}");
    println!("cargo:rustc-env=FCPS_RUSTC_VERSION={rustc_version}");
    println!("cargo:rustc-env=FCPS_CARGO_LOCK_HASH={hash:016x}");
}
