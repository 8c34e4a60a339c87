//! Every config loader under hostile values: each shipped config with one or two of its
//! values replaced by NaN, infinities, huge or negative numbers, or values of the wrong type
//! must load or be refused with an error, never panic; a config that loads must then build
//! and step what it configures (the engine's worlds, the scenarios' worlds, the learners)
//! without a panic.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use proptest::prelude::*;
use tamp::config::PlannerConfig;
use tamp::eval::EvalConfig;
use tamp::train::TrainConfig;
use tamp_engine::{AutoReset, EngineConfig, ScenarioSet, TrafficScenario, WorldBatch};
use tamp_learners::{Ddpg, DdpgConfig, Dqn, DqnConfig};

const HOSTILE: &[&str] = &[
    "nan",
    "-nan",
    "inf",
    "-inf",
    "1e300",
    "-1e300",
    "1e-300",
    "-1",
    "0",
    "0.0",
    "1.5",
    "4294967296",
    "9223372036854775807",
    "-9223372036854775808",
    "18446744073709551615",
    "\"x\"",
    "\"\"",
    "true",
    "[]",
    "[nan, inf]",
    "[1e300, -1e300]",
    "{}",
    "{ a = 1 }",
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Line indices of `key = value` lines (the values a user edits).
fn value_lines(text: &str) -> Vec<usize> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| {
            let t = l.trim_start();
            let key: String = t
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            !key.is_empty() && t[key.len()..].trim_start().starts_with('=')
        })
        .map(|(i, _)| i)
        .collect()
}

/// `text` with the value of line `line` replaced by `value` (comments dropped).
fn with_value(text: &str, line: usize, value: &str) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            if i == line {
                let key = l.split('=').next().unwrap_or("");
                format!("{key}= {value}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// A loader: reads the file and uses what it loaded; `Err` is a refusal (fine), a panic is
/// the defect.
type Loader = fn(&Path) -> Result<(), String>;

fn engine(path: &Path) -> Result<(), String> {
    let cfg = EngineConfig::from_file(path).map_err(|e| e.to_string())?;
    let sc = ScenarioSet::default().get("full-task").unwrap().clone();
    let mut b = WorldBatch::new(
        &cfg,
        Arc::new(TrafficScenario::new(sc)),
        9,
        1,
        AutoReset::NextStep,
    )
    .map_err(|e| e.to_string())?;
    for _ in 0..30 {
        b.step(None);
    }
    Ok(())
}

fn scenarios(path: &Path) -> Result<(), String> {
    let set = ScenarioSet::from_file(path).map_err(|e| e.to_string())?;
    for name in ["no-stopped-car", "stopped-car", "full-task"] {
        let Ok(sc) = set.get(name) else { continue };
        let mut b = WorldBatch::new(
            &EngineConfig::default(),
            Arc::new(TrafficScenario::new(sc.clone())),
            9,
            2,
            AutoReset::NextStep,
        )
        .map_err(|e| e.to_string())?;
        for _ in 0..20 {
            b.step(None);
        }
    }
    Ok(())
}

fn planner(path: &Path) -> Result<(), String> {
    let cfg = PlannerConfig::from_file(path).map_err(|e| e.to_string())?;
    match PlannerConfig::size_error(&cfg.search) {
        Some((key, m)) => panic!("loaded a config its own size check refuses: {key}: {m}"),
        None => Ok(()),
    }
}

fn eval(path: &Path) -> Result<(), String> {
    EvalConfig::from_file(path)
        .map(|_| ())
        .map_err(|e| format!("{e:#}"))
}

fn train(path: &Path) -> Result<(), String> {
    let tc = TrainConfig::from_file(path).map_err(|e| format!("{e:#}"))?;
    Ddpg::new(tc.option_ddpg.clone(), 4, 2, &[-1.0, -1.0], &[1.0, 1.0], 0).map_err(|e| e.to_string())?;
    Dqn::new(tc.high_level_dqn.clone(), 4, 8, 0).map_err(|e| e.to_string())?;
    Ok(())
}

fn ddpg(path: &Path) -> Result<(), String> {
    let cfg = DdpgConfig::from_toml_file(path).map_err(|e| e.to_string())?;
    Ddpg::new(cfg, 4, 2, &[-1.0, -1.0], &[1.0, 1.0], 0).map_err(|e| e.to_string())?;
    Ok(())
}

fn dqn(path: &Path) -> Result<(), String> {
    let cfg = DqnConfig::from_toml_file(path).map_err(|e| e.to_string())?;
    Dqn::new(cfg, 4, 3, 0).map_err(|e| e.to_string())?;
    Ok(())
}

const LOADERS: &[(&str, Loader)] = &[
    ("configs/engine.toml", engine),
    ("configs/scenarios.toml", scenarios),
    ("configs/planner.toml", planner),
    ("configs/planner-tuned.toml", planner),
    ("configs/eval/table1.toml", eval),
    ("configs/train/paper.toml", train),
    ("configs/learners/ddpg.toml", ddpg),
    ("configs/learners/dqn.toml", dqn),
];

/// Loads `file` with `edits` (value line, hostile value); whether it loaded.
fn check(file: &str, load: Loader, edits: &[(usize, usize)], case: &str) -> bool {
    let text = std::fs::read_to_string(root().join(file)).unwrap();
    let lines = value_lines(&text);
    assert!(!lines.is_empty(), "{file}: no values found");
    let mut edited = text.clone();
    let mut what = Vec::new();
    for &(l, v) in edits {
        let line = lines[l % lines.len()];
        let value = HOSTILE[v % HOSTILE.len()];
        what.push(format!(
            "line {}: `{}` -> {value}",
            line + 1,
            text.lines().nth(line).unwrap().trim()
        ));
        edited = with_value(&edited, line, value);
    }
    let dir = std::env::temp_dir().join(format!("tamp-config-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!(
        "{case}-{}",
        Path::new(file).file_name().unwrap().to_string_lossy()
    ));
    std::fs::write(&path, &edited).unwrap();
    let result = catch_unwind(AssertUnwindSafe(|| load(&path)));
    assert!(result.is_ok(), "{file} panicked with {}", what.join(", "));
    match result {
        Ok(Err(e)) => {
            assert!(
                !e.trim().is_empty(),
                "{file}: an empty error for {}",
                what.join(", ")
            );
            false
        }
        _ => true,
    }
}

#[test]
fn shipped_configs_load() {
    for (file, load) in LOADERS {
        let path = root().join(file);
        load(&path).unwrap_or_else(|e| panic!("{file}: {e}"));
    }
}

#[test]
fn every_value_of_every_config_under_every_hostile_value() {
    // Exhaustive over one edit: each value line of each config with each hostile value.
    for (file, load) in LOADERS {
        let text = std::fs::read_to_string(root().join(file)).unwrap();
        let (mut loaded, mut refused) = (0, 0);
        for l in 0..value_lines(&text).len() {
            for v in 0..HOSTILE.len() {
                if check(file, *load, &[(l, v)], "one") {
                    loaded += 1;
                } else {
                    refused += 1;
                }
            }
        }
        // Both paths ran: some edits are legal values that must then work, most are refused.
        assert!(
            loaded > 0 && refused > 0,
            "{file}: {loaded} loaded, {refused} refused"
        );
        println!("{file}: {loaded} loaded and used, {refused} refused");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    /// Two edits at once (combinations the one-edit sweep cannot reach, such as a size with a
    /// huge value next to another size).
    #[test]
    fn two_hostile_values_never_panic(which in 0..LOADERS.len(), a in 0usize..10_000, b in 0usize..10_000,
                                      va in 0usize..1_000, vb in 0usize..1_000) {
        let (file, load) = LOADERS[which];
        check(file, load, &[(a, va), (b, vb)], "two");
    }
}
