use crate::common::{FLAT_RUN, fcps, flat_run};

#[test]
fn recording_flags_name_the_missing_feature() {
    let out = env!("CARGO_TARGET_TMPDIR");
    // Inside the test's own directory: a binary that did record would not write into the clone.
    let save = format!("{out}/no-viewer-refused.rrd");
    for flags in [
        vec!["--save", save.as_str()],
        vec!["--spawn"],
        vec!["--connect"],
    ] {
        let args = flat_run("12", out, &flags);
        let o = fcps(&args);
        assert!(!o.status.success(), "{flags:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            e.contains("without the `viewer` cargo feature"),
            "{flags:?}: {e}"
        );
    }
}

#[test]
fn main_run_without_the_viewer_runs_and_records_nothing() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("no-viewer-run");
    let _ = std::fs::remove_dir_all(&dir);
    let o = fcps(&flat_run("12", dir.to_str().expect("utf-8"), &[]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join(format!("{FLAT_RUN}/result.json")).exists());
    assert!(!dir.join(format!("{FLAT_RUN}.rrd")).exists());
}
