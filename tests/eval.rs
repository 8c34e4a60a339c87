//! `tamp eval` end to end at small scale: deterministic across thread counts (both search
//! protocols), shard + merge reproduces the unsharded files, the title names the protocol and
//! the split, failures exclude timeouts, bad input exits with 2.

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
    eval_worlds(out, "4", extra)
}

fn eval_worlds(out: &Path, worlds: &str, extra: &[&str]) -> String {
    let out = out.to_str().unwrap();
    let mut args = vec![
        "eval", "--worlds", worlds, "--rows", ROWS, "--quiet", "--out", out,
    ];
    args.extend_from_slice(extra);
    ok(tamp(&args))
}

fn worlds_json(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("worlds.json")).unwrap()).unwrap()
}

/// The line of `text` that starts with `start`.
fn line_starting<'a>(text: &'a str, start: &str) -> &'a str {
    text.lines()
        .find(|l| l.starts_with(start))
        .unwrap_or_else(|| panic!("no line starts with {start:?} in\n{text}"))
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
    let title = line_starting(&stdout, "Beyond the paper (tuned protocol): value leaves");
    assert!(
        title.contains("8 root-parallel trees")
            && title.contains("subtree reuse, early stop")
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
        (h["search"]["trees"].as_u64(), h["search"]["reuse_tree"].as_bool()),
        (Some(8), Some(true))
    );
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
