//! Records the build's provenance for result files: git commit and dirty flag, rustc version, a
//! hash of Cargo.lock and a hash of the sources (every file under src/ and worlds/, Cargo.toml and
//! Cargo.lock, by path: two dirty trees with different code have different ones). Missing tools
//! give "unknown", never a failed build.

use std::process::Command;

fn run(cmd: &str, args: &[&str]) -> Option<String> {
    let out = Command::new(cmd).args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn fnv(h: u64, bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(h, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3))
}

/// Every file under `dir`, recursively, sorted.
fn files(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            files(&p, out);
        } else {
            out.push(p);
        }
    }
}

fn main() {
    println!("cargo:rerun-if-changed=src");
    println!("cargo:rerun-if-changed=worlds");
    println!("cargo:rerun-if-changed=Cargo.toml");
    println!("cargo:rerun-if-changed=.git/HEAD");
    println!("cargo:rerun-if-changed=.git/index");
    println!("cargo:rerun-if-changed=Cargo.lock");
    let commit = run("git", &["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let dirty = run("git", &["status", "--porcelain", "--untracked-files=no"])
        .map_or("unknown".to_string(), |s| (!s.is_empty()).to_string());
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let rustc_version = run(&rustc, &["--version"]).unwrap_or_else(|| "unknown".into());
    let lock = std::fs::read("Cargo.lock").unwrap_or_default();
    let hash = fnv(0xcbf2_9ce4_8422_2325, &lock);
    let mut sources = vec!["Cargo.toml".into(), "Cargo.lock".into()];
    files(std::path::Path::new("src"), &mut sources);
    files(std::path::Path::new("worlds"), &mut sources);
    sources.sort();
    let source_hash = sources.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, p| {
        let h = fnv(h, p.to_string_lossy().as_bytes());
        fnv(h, &std::fs::read(p).unwrap_or_default())
    });
    println!("cargo:rustc-env=FCPS_GIT_COMMIT={commit}");
    println!("cargo:rustc-env=FCPS_GIT_DIRTY={dirty}");
    println!("cargo:rustc-env=FCPS_RUSTC_VERSION={rustc_version}");
    println!("cargo:rustc-env=FCPS_CARGO_LOCK_HASH={hash:016x}");
    println!("cargo:rustc-env=FCPS_SOURCE_HASH={source_hash:016x}");
}
