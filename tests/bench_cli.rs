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
    let out = bench_sim(&["--threads", "2", "--scaling", "--rounds", "3"]);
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
    // The paired rounds: three ratios, each a finite positive number, and their median.
    let paired = lines
        .iter()
        .find_map(|l| l.trim().strip_prefix("paired rounds ("))
        .unwrap_or_else(|| panic!("no paired rounds in\n{out}"));
    let (list, median) = paired
        .split_once("2 threads / 2 processes ")
        .and_then(|(_, rest)| rest.split_once("; median "))
        .unwrap_or_else(|| panic!("`{paired}`"));
    let ratios: Vec<f64> = list.split(", ").map(|r| r.parse().unwrap()).collect();
    assert_eq!(ratios.len(), 3, "{paired}");
    let median: f64 = median.parse().unwrap();
    assert!(ratios.iter().all(|r| *r > 0.0 && r.is_finite()), "{paired}");
    let mut sorted = ratios.clone();
    sorted.sort_by(f64::total_cmp);
    assert!((median - sorted[1]).abs() < 1e-3, "{paired}");
}
