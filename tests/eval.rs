//! `tamp eval` end to end at small scale: deterministic across thread counts, shard + merge
//! reproduces the unsharded files, bad input exits with 2.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const ROWS: &str = "manual-policy,simple-manual";
const FILES: [&str; 3] = ["worlds.json", "table1.md", "table1.csv"];

fn tamp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tamp"))
        .args(args)
        .output()
        .expect("tamp runs")
}

fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("eval-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn ok(out: Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "stdout:\n{stdout}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

fn eval(out: &Path, extra: &[&str]) -> String {
    let out = out.to_str().unwrap();
    let mut args = vec!["eval", "--worlds", "4", "--rows", ROWS, "--quiet", "--out", out];
    args.extend_from_slice(extra);
    ok(tamp(&args))
}

fn same_files(a: &Path, b: &Path) {
    for f in FILES {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
        );
        assert!(x == y, "{f} differs between {} and {}", a.display(), b.display());
    }
}

#[test]
fn threads_and_shards_give_identical_files() {
    let one = dir("t1");
    let stdout = eval(&one, &["--threads", "1"]);
    assert!(
        stdout.contains("Manual policy / None") && stdout.contains("Simple / Manual"),
        "{stdout}"
    );
    let two = dir("t2");
    eval(&two, &["--threads", "2"]);
    same_files(&one, &two);

    let worlds: serde_json::Value =
        serde_json::from_slice(&std::fs::read(one.join("worlds.json")).unwrap()).unwrap();
    let outcomes = worlds["outcomes"].as_array().unwrap();
    assert_eq!(outcomes.len(), 2 * 2 * 4, "2 envs x 2 rows x 4 worlds");
    for o in outcomes {
        for key in [
            "env", "row", "world", "seed", "reason", "time_s", "reward", "options",
        ] {
            assert!(o.get(key).is_some(), "outcome lacks {key}: {o}");
        }
    }
    let timing = std::fs::read_to_string(one.join("timing.json")).unwrap();
    assert!(timing.contains("total_s"));

    let shards = dir("shards");
    eval(&shards, &["--shard", "0/3", "--threads", "2"]);
    eval(&shards, &["--shard", "1/3", "--threads", "1"]);
    let third = dir("shard2");
    eval(&third, &["--shard", "2/3"]);
    assert!(shards.join("shard-0-of-3.json").exists() && shards.join("shard-1-of-3.timing.json").exists());
    assert!(
        !shards.join("table1.md").exists(),
        "a shard writes only its shard files"
    );

    // A missing shard is bad input.
    let merged = dir("merged");
    let out = tamp(&[
        "eval",
        "merge",
        shards.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing shard(s) 2 of 3"));

    ok(tamp(&[
        "eval",
        "merge",
        shards.to_str().unwrap(),
        third.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]));
    same_files(&one, &merged);
}

fn bad(args: &[&str], needle: &str) {
    let out = tamp(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(
        stderr.contains(needle),
        "{args:?}: expected {needle:?} in {stderr}"
    );
}

#[test]
fn bad_input_exits_with_2() {
    let out = dir("bad");
    let o = out.to_str().unwrap();
    bad(
        &["eval", "--worlds", "1", "--shard", "3/2", "--out", o],
        "--shard \"3/2\"",
    );
    bad(&["eval", "--worlds", "1", "--shard", "x", "--out", o], "--shard");
    bad(
        &[
            "eval",
            "--worlds",
            "1",
            "--rows",
            "manual-policy,nope",
            "--out",
            o,
        ],
        "unknown row \"nope\"",
    );
    bad(&["eval", "--worlds", "0", "--out", o], "--worlds");
    bad(
        &["eval", "--worlds", "1", "--threads", "0", "--out", o],
        "--threads",
    );
    std::fs::create_dir_all(&out).unwrap();
    let cfg = out.join("broken.toml");
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/eval/table1.toml")).unwrap();
    std::fs::write(&cfg, text.replace("kind = \"search\"", "kind = \"serach\"")).unwrap();
    bad(
        &["eval", "--config", cfg.to_str().unwrap(), "--out", o],
        "rows[1].kind",
    );
    std::fs::write(&cfg, "seed = [").unwrap();
    bad(
        &["eval", "--config", cfg.to_str().unwrap(), "--out", o],
        "broken.toml",
    );
    bad(
        &["eval", "--config", "/nonexistent/eval.toml", "--out", o],
        "/nonexistent/eval.toml",
    );
    bad(&["eval", "merge", "/nonexistent/dir"], "/nonexistent/dir");
    bad(
        &[
            "bench",
            "plan",
            "--searches",
            "1",
            "--planner-config",
            "/nonexistent/planner.toml",
        ],
        "/nonexistent/planner.toml",
    );
}

#[test]
fn bench_plan_takes_a_planner_config() {
    let out = dir("bench-plan");
    std::fs::create_dir_all(&out).unwrap();
    let cfg = out.join("planner.toml");
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/planner.toml")).unwrap();
    let text: String = text
        .lines()
        .map(|l| {
            if l.starts_with("iterations =") {
                "iterations = 20"
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&cfg, text).unwrap();
    let bench = |extra: &[&str]| {
        let mut args = vec![
            "bench",
            "plan",
            "--searches",
            "2",
            "--planner-config",
            cfg.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        ok(tamp(&args))
    };
    let o = bench(&[]);
    assert!(o.contains(" x 20 iterations"), "{o}");
    assert!(
        o.lines().last().unwrap_or("").starts_with("search_ms_median: "),
        "{o}"
    );
    // The search flags override the file.
    let o = bench(&["--iterations", "30"]);
    assert!(o.contains(" x 30 iterations"), "{o}");
}
