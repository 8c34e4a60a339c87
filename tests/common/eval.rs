//! Helpers of the `tamp eval` integration tests (tests/eval.rs, tests/eval_input.rs).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub const ROWS: &str = "manual-policy,simple-manual";
pub const FILES: [&str; 3] = ["worlds.json", "table1.md", "table1.csv"];

pub fn tamp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tamp"))
        .args(args)
        .output()
        .expect("tamp runs")
}

pub fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("eval-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

pub fn ok(out: Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "stdout:\n{stdout}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

pub fn eval(out: &Path, extra: &[&str]) -> String {
    eval_worlds(out, "4", extra)
}

pub fn eval_worlds(out: &Path, worlds: &str, extra: &[&str]) -> String {
    let out = out.to_str().unwrap();
    let mut args = vec![
        "eval", "--worlds", worlds, "--rows", ROWS, "--quiet", "--out", out,
    ];
    args.extend_from_slice(extra);
    ok(tamp(&args))
}

pub fn worlds_json(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("worlds.json")).unwrap()).unwrap()
}

/// The line of `text` that starts with `start`.
pub fn line_starting<'a>(text: &'a str, start: &str) -> &'a str {
    text.lines()
        .find(|l| l.starts_with(start))
        .unwrap_or_else(|| panic!("no line starts with {start:?} in\n{text}"))
}

pub fn same_files(a: &Path, b: &Path) {
    for f in FILES {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
        );
        assert!(x == y, "{f} differs between {} and {}", a.display(), b.display());
    }
}

pub fn bad(args: &[&str], needle: &str) {
    let out = tamp(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(
        stderr.contains(needle),
        "{args:?}: expected {needle:?} in {stderr}"
    );
}
