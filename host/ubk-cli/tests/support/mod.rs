//! What the command line's integration tests share: a fresh directory per test, running
//! `ubk`, and `ubk solve`. Each test executable uses part of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A fresh, empty directory for the test `name` of the test executable including this module
/// (one name per test of the executable: the `cli` one holds several files' tests).
pub fn workdir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(env!("CARGO_CRATE_NAME"))
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("test directory");
    dir
}

/// The `ubk` binary under test.
pub fn ubk() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ubk"))
}

/// `ubk solve INPUT --out OUT EXTRA…`, whatever its outcome.
pub fn solve_output(input: &Path, out: &Path, extra: &[&str]) -> Output {
    ubk()
        .arg("solve")
        .arg(input)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .expect("run ubk")
}

/// [`solve_output`], checked to have succeeded (the failure shows its stderr).
pub fn solve_ok(input: &Path, out: &Path, extra: &[&str]) -> Output {
    let result = solve_output(input, out, extra);
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    result
}

/// [`solve_ok`]'s stderr.
pub fn solve_stderr(input: &Path, out: &Path, extra: &[&str]) -> String {
    String::from_utf8_lossy(&solve_ok(input, out, extra).stderr).into_owned()
}
