//! `tamp eval`'s handling of bad input, end to end: every mistake exits with 2 and names the
//! problem (arguments, sizes, non-finite numbers, configs and their keys, output directories,
//! inconsistent shards), a closed pipe is not a panic, and an empty `TAMP_PRETRAINED` means the
//! shipped policies.

use std::path::Path;
use std::process::Command;

mod common;
use common::eval::*;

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
    std::fs::write(
        &cfg,
        text.replace("validation_seed = 1000003", "validation_seed = 0"),
    )
    .unwrap();
    bad(
        &["eval", "--config", cfg.to_str().unwrap(), "--out", o],
        "validation_seed",
    );
    bad(&["eval", "merge", "/nonexistent/dir"], "/nonexistent/dir");
    bad(
        &["eval", "--worlds", "1", "--protocol", "fast", "--out", o],
        "--protocol",
    );
    bad(
        &["eval", "--worlds", "1", "--split", "train", "--out", o],
        "--split",
    );
    bad(
        &[
            "eval",
            "--worlds",
            "1",
            "--protocol",
            "tuned",
            "--planner-config",
            concat!(env!("CARGO_MANIFEST_DIR"), "/configs/planner-tuned.toml"),
            "--out",
            o,
        ],
        "cannot be used with",
    );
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

/// An empty `TAMP_PRETRAINED` is unset (the shipped policies), not the current directory.
#[test]
fn empty_pretrained_dir_means_the_shipped_policies() {
    let cwd = dir("empty-pretrained");
    std::fs::create_dir_all(&cwd).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_tamp"))
        .args([
            "plan",
            "--scenario",
            "no-stopped-car",
            "--world",
            "1",
            "--iterations",
            "5",
        ])
        .env("TAMP_PRETRAINED", "")
        .current_dir(&cwd)
        .output()
        .unwrap();
    let stdout = ok(out);
    line_starting(&stdout, "outcome ");
}

/// A copy in `out` of the shipped config `rel` with its first `from` replaced by `to`; its path.
fn edited_config(out: &Path, rel: &str, from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(format!("{}/{rel}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    assert!(text.contains(from), "{rel} has no {from:?}");
    let path = out.join(rel.replace('/', "_"));
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    path.to_str().unwrap().to_string()
}

/// Sizes past their caps and numbers that are not finite are bad input (exit 2, naming the
/// flag or the key), checked before any allocation or work: never an abort, a runaway
/// allocation or a silent NaN.
#[test]
fn sizes_and_non_finite_numbers_are_bad_input() {
    let out = dir("caps");
    std::fs::create_dir_all(&out).unwrap();
    let o = out.to_str().unwrap();
    let plan = |extra: &[&str], needle: &str| {
        let mut args = vec!["plan", "--scenario", "no-stopped-car"];
        args.extend_from_slice(extra);
        bad(&args, needle);
    };
    plan(&["--iterations", "4000000000"], "--iterations");
    plan(&["--trees", "1000000"], "--trees");
    plan(&["--trees", "4096", "--iterations", "100000"], "tree nodes");
    bad(
        &["sim", "--scenario", "no-stopped-car", "--worlds", "99999999"],
        "--worlds",
    );
    bad(
        &[
            "sim",
            "--scenario",
            "no-stopped-car",
            "--worlds",
            "2",
            "--threads",
            "10000",
        ],
        "--threads",
    );
    bad(&["eval", "--worlds", "99999999", "--out", o], "--worlds");
    // Config files: a file of each kind with one value replaced.
    let edited = |rel: &str, from: &str, to: &str| edited_config(&out, rel, from, to);
    let planner = edited(
        "configs/planner.toml",
        "widening_alpha = 0.5",
        "widening_alpha = nan",
    );
    plan(&["--planner-config", &planner], "search.widening_alpha");
    let engine = edited("configs/engine.toml", "w_speed = 0.0578", "w_speed = nan");
    bad(
        &["sim", "--scenario", "no-stopped-car", "--engine-config", &engine],
        "reward.w_speed",
    );
    let engine = edited("configs/engine.toml", "stop_bonus = 200.0", "stop_bonus = inf");
    bad(
        &["sim", "--scenario", "no-stopped-car", "--engine-config", &engine],
        "reward.stop_bonus",
    );
    let engine = edited("configs/engine.toml", "min_gap = 6.0", "min_gap = -1.0");
    bad(
        &["sim", "--scenario", "no-stopped-car", "--engine-config", &engine],
        "traffic.min_gap",
    );
    for (from, to, key) in [
        (
            "total_steps = 1_000_000\nou_sigma",
            "total_steps = 1_000_000\nactor_lr = nan\nou_sigma",
            "actor_lr",
        ),
        (
            "total_steps = 1_000_000\nou_sigma",
            "total_steps = 1_000_000\nreplay_capacity = 100_000_000_000\nou_sigma",
            "replay_capacity",
        ),
    ] {
        let train = edited("configs/train/paper.toml", from, to);
        bad(&["train", "option", "Left", "--config", &train, "--out", o], key);
    }
}

/// `tamp ... | head`: a reader that closes the pipe early ends the process without a panic.
#[cfg(unix)]
#[test]
fn a_closed_pipe_is_not_a_panic() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_tamp"))
        .args(["sim", "--scenario", "stopped-car", "--worlds", "3000"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert!(first.contains("world"), "{first}");
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// `--out` is checked before any work: an earlier run's results there are kept unless
/// `--force`, and a directory that cannot be made fails at once.
#[test]
fn out_is_checked_before_the_run() {
    let out = dir("occupied");
    eval_worlds(&out, "1", &[]);
    let before = std::fs::read(out.join("worlds.json")).unwrap();
    let o = out.to_str().unwrap();
    bad(
        &["eval", "--worlds", "2", "--rows", ROWS, "--quiet", "--out", o],
        "--force",
    );
    assert_eq!(std::fs::read(out.join("worlds.json")).unwrap(), before, "kept");
    eval_worlds(&out, "2", &["--force"]);
    assert_ne!(
        std::fs::read(out.join("worlds.json")).unwrap(),
        before,
        "replaced"
    );
    let file = out.join("worlds.json");
    let under_a_file = file.join("sub");
    bad(
        &[
            "eval",
            "--worlds",
            "1",
            "--rows",
            ROWS,
            "--out",
            under_a_file.to_str().unwrap(),
        ],
        "--out",
    );
    // Training and `plan --tree` too: at once, not after a million steps or an episode.
    let start = std::time::Instant::now();
    bad(
        &["train", "option", "Left", "--out", under_a_file.to_str().unwrap()],
        "--out",
    );
    bad(
        &[
            "plan",
            "--scenario",
            "no-stopped-car",
            "--tree",
            under_a_file.with_extension("json").to_str().unwrap(),
        ],
        "--tree",
    );
    assert!(start.elapsed().as_secs() < 20, "failed only after the work");
}

/// `eval merge` refuses shards that no single run could have produced: made with other policy
/// files, or with a world dropped, duplicated or foreign to its shard.
#[test]
fn merge_refuses_inconsistent_shards() {
    let a = dir("merge-a");
    eval(&a, &["--shard", "0/2"]);
    eval(&a, &["--shard", "1/2"]);
    let merged = dir("merge-out");
    let merge = |inputs: &[&Path], needle: &str| {
        let mut args = vec!["eval".to_string(), "merge".to_string()];
        args.extend(inputs.iter().map(|p| p.to_str().unwrap().to_string()));
        args.extend(["--out".into(), merged.to_str().unwrap().into(), "--force".into()]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        bad(&args, needle);
    };
    // Shard 1 again with one policy file changed (a row need not even load it).
    let policies = dir("merge-policies");
    std::fs::create_dir_all(&policies).unwrap();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/pretrained");
    for e in std::fs::read_dir(&shipped).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, policies.join(p.file_name().unwrap())).unwrap();
    }
    let mut pass = std::fs::read(policies.join("pass.safetensors")).unwrap();
    pass.push(b' ');
    std::fs::write(policies.join("pass.safetensors"), pass).unwrap();
    let b = dir("merge-b");
    let out = Command::new(env!("CARGO_BIN_EXE_tamp"))
        .args([
            "eval", "--worlds", "4", "--rows", ROWS, "--quiet", "--shard", "1/2",
        ])
        .args(["--out", b.to_str().unwrap()])
        .env("TAMP_PRETRAINED", &policies)
        .output()
        .unwrap();
    ok(out);
    merge(&[&a.join("shard-0-of-2.json"), &b], "policy files");
    // Shard 1 edited: a world dropped, a world twice, a world of shard 0.
    let shard1 = a.join("shard-1-of-2.json");
    let text = std::fs::read_to_string(&shard1).unwrap();
    type Edit = dyn Fn(&mut Vec<serde_json::Value>);
    let edits: [(&str, &Edit); 3] = [
        ("3 of its 4 worlds", &|o| {
            o.remove(0);
        }),
        ("twice", &|o| {
            let first = o[0].clone();
            o.push(first);
        }),
        ("not one of shard 1/2's worlds", &|o| o[0]["world"] = 0.into()),
    ];
    for (needle, edit) in edits {
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        edit(v["outcomes"].as_array_mut().unwrap());
        let c = dir("merge-edited");
        std::fs::create_dir_all(&c).unwrap();
        std::fs::write(c.join("shard-1-of-2.json"), v.to_string()).unwrap();
        merge(
            &[&a.join("shard-0-of-2.json"), &c.join("shard-1-of-2.json")],
            needle,
        );
    }
}

/// A typo in the engine config's LTL rules is that file's error: exit 2 with the file and
/// the rule's key.
#[test]
fn a_bad_rule_names_the_config_file_and_key() {
    let out = dir("bad-rule");
    std::fs::create_dir_all(&out).unwrap();
    let sim = |flag: &str, path: &str, needle: &str| {
        bad(&["sim", "--scenario", "no-stopped-car", flag, path], needle);
    };
    let engine = edited_config(
        &out,
        "configs/engine.toml",
        "(in_stop_region U",
        "(in_stop_regon U",
    );
    sim("--engine-config", &engine, "configs_engine.toml: rules.global[0]");
    // A range of three values is not a range.
    let scenarios = edited_config(
        &out,
        "configs/scenarios.toml",
        "cars = [0, 5]",
        "cars = [0, 5, 7]",
    );
    sim("--scenarios", &scenarios, "invalid length 3");
}
