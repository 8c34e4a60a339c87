//! End-to-end tests of `tamp ltl ...`: output and exit codes.

use std::path::PathBuf;
use std::process::{Command, Output};

fn tamp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tamp"))
        .args(args)
        .output()
        .expect("run tamp")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A trace file in the test's temp dir, unique per test name.
fn trace_file(name: &str, contents: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tamp-ltl-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let p = dir.join(name);
    std::fs::write(&p, contents).expect("write trace");
    p
}

#[test]
fn verdicts_per_prefix() {
    let t = trace_file("until.txt", b"a\na, zzz\n\nb\n");
    let o = tamp(&[
        "ltl",
        "verdicts",
        "--formula",
        "a U b",
        "--trace",
        t.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(stdout(&o), "undecided\nundecided\nreject\nreject\n");

    let t = trace_file(
        "stop.txt",
        b"\nin_stop_region\nin_stop_region,has_stopped_in_stop_region\nhas_stopped_in_stop_region\n",
    );
    let f = "G (in_stop_region -> (in_stop_region U has_stopped_in_stop_region))";
    let o = tamp(&["ltl", "verdicts", "--formula", f, "--trace", t.to_str().unwrap()]);
    assert_eq!(stdout(&o), "undecided\nundecided\nundecided\nundecided\n");

    let t = trace_file("one.txt", b"c\n");
    let o = tamp(&[
        "ltl",
        "verdicts",
        "--formula",
        "G F a | F G !a",
        "--trace",
        t.to_str().unwrap(),
    ]);
    assert_eq!(stdout(&o), "accept\n");
    let o = tamp(&[
        "ltl",
        "verdicts",
        "--formula",
        "G F a & G !a",
        "--trace",
        t.to_str().unwrap(),
    ]);
    assert_eq!(stdout(&o), "reject\n");
}

#[test]
fn hoa_output() {
    let o = tamp(&["ltl", "hoa", "--formula", "a U b"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let h = stdout(&o);
    assert!(h.starts_with("HOA: v1\n"), "{h}");
    assert!(
        h.contains("States: 3\n") && h.contains("AP: 2 \"a\" \"b\"\n"),
        "{h}"
    );
    assert!(
        h.contains("\"accept\" {0}") && h.contains("\"reject\"") && h.contains("\"undecided\""),
        "{h}"
    );
    assert!(h.trim_end().ends_with("--END--"), "{h}");
}

#[test]
fn check_output() {
    let o = tamp(&["ltl", "check", "--formula", "G (a -> F b)"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = stdout(&o);
    for line in [
        "propositions: a, b",
        "states: 1",
        "safety: false",
        "co-safety: false",
        "monitorable: false",
    ] {
        assert!(s.contains(line), "missing `{line}` in\n{s}");
    }
    let s = stdout(&tamp(&[
        "ltl",
        "check",
        "--formula",
        "G (has_stopped_in_stop_region -> (in_stop_region | in_intersection))",
    ]));
    assert!(
        s.contains("safety: true") && s.contains("co-safety: false") && s.contains("monitorable: true"),
        "{s}"
    );
    let s = stdout(&tamp(&["ltl", "check", "--formula", "F a"]));
    assert!(
        s.contains("safety: false") && s.contains("co-safety: true"),
        "{s}"
    );
}

#[test]
fn bad_formula_exits_2_with_position() {
    let o = tamp(&["ltl", "hoa", "--formula", "G (a -> )"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("line 1, column 9") && e.contains('^') && e.contains("expected"),
        "{e}"
    );
    assert!(!e.contains("panicked"), "{e}");
    for args in [
        &["ltl", "check", "--formula", "a &"][..],
        &["ltl", "verdicts", "--formula", "(a", "--trace", "/nonexistent"][..],
    ] {
        let o = tamp(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn bad_trace_exits_2() {
    let missing = tamp(&[
        "ltl",
        "verdicts",
        "--formula",
        "a",
        "--trace",
        "/nonexistent/trace.txt",
    ]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(stderr(&missing).contains("cannot read trace file"));
    let t = trace_file("bad.txt", b"a\nB!\n");
    let o = tamp(&[
        "ltl",
        "verdicts",
        "--formula",
        "a",
        "--trace",
        t.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("line 2"), "{}", stderr(&o));
    let t = trace_file("binary.txt", &[0xff, 0xfe, b'\n']);
    let o = tamp(&[
        "ltl",
        "verdicts",
        "--formula",
        "a",
        "--trace",
        t.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!stderr(&o).contains("panicked"));
}

#[test]
fn missing_arguments_exit_2() {
    assert_eq!(
        tamp(&["ltl", "verdicts", "--formula", "a"]).status.code(),
        Some(2)
    );
    assert_eq!(tamp(&["ltl", "nope"]).status.code(), Some(2));
}

/// `--formula-file`: the same monitor as `--formula` (lines joined, `#` comments skipped);
/// a missing or empty file and both flags together are bad input.
#[test]
fn formula_from_a_file() {
    let f = trace_file(
        "stop.ltl",
        b"# the stop rule\nG (in_stop_region ->\n  (in_stop_region U has_stopped))\n",
    );
    let from_file = tamp(&["ltl", "hoa", "--formula-file", f.to_str().unwrap()]);
    let inline = tamp(&[
        "ltl",
        "hoa",
        "--formula",
        "G (in_stop_region -> (in_stop_region U has_stopped))",
    ]);
    assert!(from_file.status.success(), "{}", stderr(&from_file));
    assert_eq!(stdout(&from_file), stdout(&inline));
    let empty = trace_file("empty.ltl", b"# nothing\n\n");
    let o = tamp(&["ltl", "check", "--formula-file", empty.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("empty.ltl") && stderr(&o).contains("no formula"),
        "{}",
        stderr(&o)
    );
    let o = tamp(&["ltl", "check", "--formula-file", "/no/such/file.ltl"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/no/such/file.ltl"), "{}", stderr(&o));
    let o = tamp(&[
        "ltl",
        "check",
        "--formula",
        "G a",
        "--formula-file",
        f.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
}
