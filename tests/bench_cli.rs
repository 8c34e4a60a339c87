//! `tamp bench sim` end to end at a tiny size: its headline is the last line, and `--scaling`
//! measures one thread and two one-thread processes besides.

use std::process::Command;

fn bench_sim(extra: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_tamp"))
        .args([
            "bench",
            "sim",
            "--worlds",
            "64",
            "--steps",
            "20",
            "--repeats",
            "1",
        ])
        .args(extra)
        .output()
        .expect("tamp runs");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

fn rate(line: &str, prefix: &str) -> f64 {
    line.strip_prefix(prefix)
        .unwrap_or_else(|| panic!("`{line}` does not start with `{prefix}`"))
        .parse()
        .unwrap_or_else(|_| panic!("`{line}`: not a number"))
}

#[test]
fn bench_sim_ends_with_its_headline() {
    let out = bench_sim(&["--threads", "1"]);
    let last = out.lines().last().unwrap();
    assert!(rate(last, "world_steps_per_s: ") > 0.0);
    assert!(!out.contains("scaling"));
}

#[test]
fn scaling_compares_threads_with_independent_processes() {
    let out = bench_sim(&["--threads", "2", "--scaling"]);
    let lines: Vec<&str> = out.lines().collect();
    let last = lines.last().unwrap();
    assert!(rate(last, "world_steps_per_s: ") > 0.0, "{out}");
    for needle in [
        "1 thread:",
        "2 threads, this process:",
        "2 processes x 1 thread:",
        "2 threads / 2 processes:",
    ] {
        assert!(out.contains(needle), "no `{needle}` in\n{out}");
    }
    let ratio: f64 = lines
        .iter()
        .find_map(|l| l.trim().strip_prefix("2 threads / 2 processes:"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(ratio > 0.0 && ratio.is_finite(), "{out}");
}
