//! Running the `tpgp` binary from the CLI's integration tests.

#![allow(dead_code)] // each test binary uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Path of the `tpgp` binary Cargo built for these tests.
pub fn tpgp_bin() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_tpgp"))
}

/// Run `tpgp ARGS` in `dir`.
pub fn tpgp(dir: &Path, args: &[&str]) -> Output {
    Command::new(tpgp_bin()).current_dir(dir).args(args).output().expect("run tpgp")
}

/// Run and require success; returns stdout.
pub fn ok(dir: &Path, args: &[&str]) -> String {
    let out = tpgp(dir, args);
    assert!(
        out.status.success(),
        "tpgp {args:?} failed ({:?}):\n{}\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Run and require failure with `code`; returns stderr.
pub fn fails(dir: &Path, code: i32, args: &[&str]) -> String {
    let out = tpgp(dir, args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(code),
        "tpgp {args:?}: expected exit {code}\nstdout: {}\nstderr: {stderr}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(!stderr.contains("panicked"), "tpgp {args:?} panicked: {stderr}");
    stderr
}

/// Names of the entries in `dir`, sorted.
pub fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("list dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// A Python interpreter that can `import mcap`, if there is one (see [`python_with`]).
pub fn python_with_mcap() -> Option<String> {
    python_with("mcap.reader", "the `mcap` package")
}

/// A Python interpreter that can import `modules` (comma-separated), if there is one:
/// `TPGP_PYTHON` first, then the tools venv `scripts/test.sh` makes, then `python3`, `python`.
///
/// With `TPGP_REQUIRE_PYTHON_MCAP=1` its absence fails the test instead of skipping.
pub fn python_with(modules: &str, what: &str) -> Option<String> {
    let venv = root().join("target/tools-venv/bin/python").to_string_lossy().into_owned();
    let candidates: Vec<String> = std::env::var("TPGP_PYTHON")
        .into_iter()
        .chain([venv, "python3".to_string(), "python".to_string()])
        .collect();
    for py in candidates {
        let ok = Command::new(&py)
            .args(["-c", &format!("import {modules}")])
            .output()
            .is_ok_and(|o| o.status.success());
        if ok {
            return Some(py);
        }
    }
    assert!(
        std::env::var("TPGP_REQUIRE_PYTHON_MCAP").is_err(),
        "TPGP_REQUIRE_PYTHON_MCAP is set but no python with {what} was found \
         (scripts/test.sh installs it into target/tools-venv)"
    );
    eprintln!("note: no python with {what}; skipping the tests that need it");
    None
}
