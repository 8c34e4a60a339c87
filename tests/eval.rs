//! `tamp eval` end to end at small scale: deterministic across thread counts (both search
//! protocols), shard + merge reproduces the unsharded files, the title names the protocol and
//! the split, failures exclude timeouts (bad input: tests/eval_input.rs).

use std::path::Path;

mod common;
use common::eval::*;

#[test]
fn threads_and_shards_give_identical_files() {
    let one = dir("t1");
    let stdout = eval(&one, &["--threads", "1"]);
    assert!(
        stdout.contains("Manual policy / None") && stdout.contains("Simple / Manual"),
        "{stdout}"
    );
    // The default is the paper's protocol on the test split; the title line says so, above
    // the console table and in table1.md.
    let title = line_starting(
        &stdout,
        "Table 1, paper protocol (SPEC 10): one tree, 100 iterations",
    );
    assert!(
        title.contains("no subtree reuse, no early stop") && title.ends_with("; test split, seed 0"),
        "{title}"
    );
    let md = std::fs::read_to_string(one.join("table1.md")).unwrap();
    assert_eq!(line_starting(&md, "Table 1, paper protocol"), title);
    assert!(
        line_starting(&stdout, "env ").contains(" fail  tout "),
        "{stdout}"
    );
    let two = dir("t2");
    eval(&two, &["--threads", "2"]);
    same_files(&one, &two);

    let worlds = worlds_json(&one);
    assert_eq!(worlds["header"]["protocol"], "paper");
    assert_eq!(worlds["header"]["split"], "test");
    assert_eq!(worlds["header"]["search"]["trees"], 1);
    assert_eq!(worlds["header"]["search"]["leaf"], "rollout");
    let outcomes = worlds["outcomes"].as_array().unwrap();
    assert_eq!(outcomes.len(), 2 * 2 * 4, "2 envs x 2 rows x 4 worlds");
    for o in outcomes {
        for key in [
            "env", "row", "world", "seed", "reason", "time_s", "reward", "options",
        ] {
            assert!(o.get(key).is_some(), "outcome lacks {key}: {o}");
        }
        let reason = o["reason"].as_str().unwrap();
        assert!(
            ["goal", "collision", "violation", "off_road", "timeout"].contains(&reason),
            "{o}"
        );
        assert_eq!(o["seed"], 0, "the test split's seed");
        // The world at reset (SPEC 3: the ego in the first 20 m, below the limit on the
        // curve) and, per end, what a reader needs to explain it.
        let x = o["start"]["ego_x"].as_f64().unwrap();
        let v = o["start"]["ego_v"].as_f64().unwrap();
        assert!((0.0..=20.0).contains(&x) && v > 6.0 && v < 11.2, "{o}");
        let stopped = o["start"]["stopped_car_x"].as_f64();
        assert_eq!(stopped.is_some(), o["env"] == "stopped-car", "{o}");
        assert_eq!(o["hit"].is_null(), reason != "collision", "{o}");
        assert_eq!(o["violated"].is_null(), reason != "violation", "{o}");
        let letters = o["option_letters"].as_str().unwrap();
        assert_eq!(
            letters.chars().count(),
            o["options"].as_array().unwrap().len(),
            "{o}"
        );
    }
    failures_match_reasons(&one);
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

/// table1.csv's failures are the collision, violation and off-road ends of worlds.json, its
/// timeouts the timeout ends (not failures).
/// One-tree search rows run a world per lane of the search's batched world (`LaneWorker`):
/// the files are those of the world-by-world run, bit for bit, for any thread count, shard
/// split and protocol. 9 worlds per row, so one worker's 8 lanes hand over to a new world.
#[test]
fn lane_batching_gives_the_world_by_world_files() {
    let rows = ["--rows", "simple-learned,learned-learned,residual-learned"];
    for protocol in ["paper", "tuned"] {
        let args = |extra: &[&'static str]| {
            let mut a = vec!["--protocol", protocol];
            a.extend_from_slice(&rows);
            a.extend_from_slice(extra);
            a
        };
        let alone = dir(&format!("wbw-{protocol}"));
        let stdout = eval_worlds(&alone, "9", &args(&["--world-by-world", "--threads", "2"]));
        assert!(
            stdout.lines().last().unwrap().starts_with("eval_efficiency: "),
            "{stdout}"
        );
        for threads in ["1", "2"] {
            let lanes = dir(&format!("lanes-{protocol}-{threads}"));
            eval_worlds(&lanes, "9", &args(&["--threads", threads]));
            same_files(&alone, &lanes);
        }
        let shards = dir(&format!("lane-shards-{protocol}"));
        eval_worlds(&shards, "9", &args(&["--shard", "0/2"]));
        eval_worlds(&shards, "9", &args(&["--shard", "1/2", "--threads", "1"]));
        let merged = dir(&format!("lane-merged-{protocol}"));
        ok(tamp(&[
            "eval",
            "merge",
            shards.to_str().unwrap(),
            "--out",
            merged.to_str().unwrap(),
        ]));
        same_files(&alone, &merged);
        let timing: serde_json::Value =
            serde_json::from_slice(&std::fs::read(alone.join("timing.json")).unwrap()).unwrap();
        assert!(timing["world_ticks"].as_u64().unwrap() > 0, "{timing}");
        assert!(timing["ns_per_world_step"].as_f64().unwrap() > 0.0, "{timing}");
    }
}

fn failures_match_reasons(dir: &Path) {
    let worlds = worlds_json(dir);
    let outcomes = worlds["outcomes"].as_array().unwrap();
    let csv = std::fs::read_to_string(dir.join("table1.csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let mut checked = 0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let count = |reasons: &[&str]| {
            outcomes
                .iter()
                .filter(|o| {
                    o["env"] == f[col("env")]
                        && o["row"] == f[col("row")]
                        && reasons.contains(&o["reason"].as_str().unwrap())
                })
                .count()
                .to_string()
        };
        assert_eq!(
            f[col("failures")],
            count(&["collision", "violation", "off_road"]),
            "{line}"
        );
        assert_eq!(f[col("timeouts")], count(&["timeout"]), "{line}");
        checked += 1;
    }
    assert_eq!(checked, 4, "{csv}");
}

#[test]
fn tuned_protocol_is_deterministic_and_titled() {
    let one = dir("tuned1");
    let stdout = eval_worlds(&one, "3", &["--protocol", "tuned", "--threads", "1"]);
    let title = line_starting(
        &stdout,
        "Beyond the paper (tuned protocol): one tree, value leaves",
    );
    assert!(
        title.contains("where the prior has a Q-function (rollouts elsewhere)")
            && title.contains("subtree reuse, no early stop")
            && title.ends_with("; test split, seed 0"),
        "{title}"
    );
    let md = std::fs::read_to_string(one.join("table1.md")).unwrap();
    assert_eq!(line_starting(&md, "Beyond the paper"), title);
    let two = dir("tuned2");
    eval_worlds(&two, "3", &["--protocol", "tuned", "--threads", "2"]);
    same_files(&one, &two);
    let h = &worlds_json(&one)["header"];
    assert_eq!(h["protocol"], "tuned");
    assert_eq!(
        (
            h["search"]["trees"].as_u64(),
            h["search"]["reuse_tree"].as_bool(),
            h["search"]["stop_when_decided"].as_bool()
        ),
        (Some(1), Some(true), Some(false))
    );
    // Root-parallel trees (the tuned protocol's until session 20) with early stop: the same
    // files at 1 and 2 threads too.
    let config = dir("eight-trees-config");
    std::fs::create_dir_all(&config).unwrap();
    let tuned =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/planner-tuned.toml")).unwrap();
    let eight = tuned
        .lines()
        .map(|l| match l.split_whitespace().next() {
            Some("trees") => "trees = 8".to_string(),
            Some("stop_when_decided") => "stop_when_decided = true".to_string(),
            _ => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    let file = config.join("eight.toml");
    std::fs::write(&file, eight).unwrap();
    let file = file.to_str().unwrap();
    let (a, b) = (dir("eight1"), dir("eight2"));
    eval_worlds(&a, "3", &["--planner-config", file, "--threads", "1"]);
    eval_worlds(&b, "3", &["--planner-config", file, "--threads", "2"]);
    same_files(&a, &b);
    assert_eq!(worlds_json(&a)["header"]["search"]["trees"], 8);
    // The paper's shards and the tuned protocol's do not merge.
    let mixed = dir("mixed");
    eval_worlds(&mixed, "2", &["--shard", "0/2"]);
    eval_worlds(&mixed, "2", &["--shard", "1/2", "--protocol", "tuned"]);
    bad(
        &[
            "eval",
            "merge",
            mixed.to_str().unwrap(),
            "--out",
            dir("mixed-out").to_str().unwrap(),
        ],
        "protocol (paper vs tuned)",
    );
}

#[test]
fn validation_split_drives_other_worlds() {
    let test = dir("split-test");
    eval_worlds(&test, "3", &[]);
    let val = dir("split-val");
    let stdout = eval_worlds(&val, "3", &["--split", "validation"]);
    let title = line_starting(&stdout, "Table 1, paper protocol");
    assert!(title.ends_with("; validation split, seed 1000003"), "{title}");
    let (t, v) = (worlds_json(&test), worlds_json(&val));
    assert_eq!(
        (v["header"]["split"].as_str(), v["header"]["seed"].as_u64()),
        (Some("validation"), Some(1000003))
    );
    let (to, vo) = (
        t["outcomes"].as_array().unwrap(),
        v["outcomes"].as_array().unwrap(),
    );
    assert_eq!(to.len(), vo.len());
    for (a, b) in to.iter().zip(vo) {
        assert_eq!(
            (&a["env"], &a["row"], &a["world"]),
            (&b["env"], &b["row"], &b["world"])
        );
        assert_eq!((a["seed"].as_u64(), b["seed"].as_u64()), (Some(0), Some(1000003)));
    }
    assert!(
        to.iter().zip(vo).any(|(a, b)| a["reward"] != b["reward"]),
        "the validation worlds are other worlds"
    );
    failures_match_reasons(&val);
    // Test and validation shards do not merge.
    let mixed = dir("split-mixed");
    eval_worlds(&mixed, "2", &["--shard", "0/2"]);
    eval_worlds(&mixed, "2", &["--shard", "1/2", "--split", "validation"]);
    bad(
        &[
            "eval",
            "merge",
            mixed.to_str().unwrap(),
            "--out",
            dir("split-mixed-out").to_str().unwrap(),
        ],
        "split (test seed 0 vs validation seed 1000003)",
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
    // Where a tick goes: the one-world step and the option's actor, and the ceilings they set.
    assert!(
        o.contains("per tick: one-world step ")
            && o.contains("'s lane), the option's actor ")
            && o.contains("search_efficiency at most "),
        "{o}"
    );
    assert!(
        o.lines().last().unwrap_or("").starts_with("search_ms_median: "),
        "{o}"
    );
    // The search flags override the file.
    let o = bench(&["--iterations", "30"]);
    assert!(o.contains(" x 30 iterations"), "{o}");
    // Without a file: the tuned protocol (what the benchmark always measured), or --protocol's.
    let o = ok(tamp(&["bench", "plan", "--searches", "1", "--iterations", "10"]));
    assert!(o.contains("protocol custom, 1 tree x 10 iterations"), "{o}");
    let o = ok(tamp(&["bench", "plan", "--searches", "1"]));
    assert!(o.contains("protocol tuned, 1 tree x 100 iterations"), "{o}");
    assert!(
        o.lines().last().unwrap_or("").starts_with("search_ms_median: "),
        "{o}"
    );
    let o = ok(tamp(&[
        "bench",
        "plan",
        "--searches",
        "1",
        "--protocol",
        "paper",
        "--iterations",
        "20",
    ]));
    assert!(
        o.contains("protocol custom, 1 tree x 20 iterations") && o.contains("leaf Rollout"),
        "{o}"
    );
}

/// A world of an evaluation replays with `tamp plan`: the same world and the same tree seed
/// give the same episode (its end, length and reward), so a failure in worlds.json can be
/// studied, recorded and drawn on its own.
#[test]
fn plan_replays_an_eval_world() {
    let out = dir("replay");
    eval_worlds(&out, "3", &["--split", "validation"]);
    let json = worlds_json(&out);
    let mut replayed = 0;
    for o in json["outcomes"].as_array().unwrap() {
        if o["row"] != "simple-manual" {
            continue;
        }
        let (env, world) = (o["env"].as_str().unwrap(), o["world"].as_u64().unwrap());
        let seed = o["seed"].as_u64().unwrap();
        let stdout = ok(tamp(&[
            "plan",
            "--scenario",
            env,
            "--seed",
            &seed.to_string(),
            "--world",
            &world.to_string(),
            "--low-level",
            "simple",
            "--prior",
            "manual",
        ]));
        let want = format!(
            "outcome {} after {:.1} s, reward {:.1},",
            o["reason"].as_str().unwrap(),
            o["time_s"].as_f64().unwrap(),
            o["reward"].as_f64().unwrap()
        );
        assert!(
            line_starting(&stdout, "outcome ").starts_with(&want),
            "{env} world {world}: eval says {want:?}, plan printed\n{stdout}"
        );
        replayed += 1;
    }
    assert_eq!(replayed, 6, "3 worlds x 2 environments");
}
