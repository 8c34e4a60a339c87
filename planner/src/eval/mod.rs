//! `tamp eval`: the paper's Table 1 (SPEC section 11) from one command.
//!
//! Every (environment, row) drives the same seeded worlds: world i of environment E is
//! `reset_world(0, i, 0)` of a one-world batch of E's scenario seeded with the split's seed
//! (`seed` for the test split, `validation_seed` for the validation split). The search runs
//! under one protocol for every row (`config::Protocol`: the paper's, or our tuned one).
//! Worlds run in parallel (rayon; each worker owns its batch and planner), and every world's
//! outcome depends only on (config, world index), so the output files are identical for any
//! thread count and any sharding (`--shard I/N` + `tamp eval merge`). Wall times go to
//! `timing.json` only. See `docs/eval.md`.

pub mod config;
mod files;
mod policy;
mod report;
pub mod run;
mod stats;

pub use files::{merge, output_files, policies_fingerprint, prepare_out, write_outputs};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use tamp_engine::{EngineConfig, Generator};

use crate::mcts::SearchConfig;
use crate::setup::{BadInput, build_options};
pub use config::{EnvSpec, EvalConfig, RowPolicy, RowSpec, Split};
use run::{Driver, Worker};
pub use stats::{RowStats, fnv1a, row_stats};

/// The format tag of the run files (2: protocol, split and seed in the header; failures
/// exclude timeouts).
pub const FORMAT: &str = "tamp-eval-3";

/// One world's outcome (the JSON record of `worlds.json` and the shard files).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldOutcome {
    pub env: String,
    pub row: String,
    /// World index i (`reset_world(0, i, 0)`).
    pub world: u64,
    /// The batch seed the world was generated with.
    pub seed: u64,
    /// Termination reason: goal, collision, violation, off_road, timeout (the time limit;
    /// not a failure).
    pub reason: String,
    pub ticks: u32,
    /// Episode (simulated) time, s.
    pub time_s: f32,
    pub reward: f32,
    /// For collisions: whether the ego was trapped (see `run::trapped`); null otherwise.
    pub trapped: Option<bool>,
    /// The world at reset and, for collisions, what was hit (for reading failures world by
    /// world, `docs/eval.md`).
    pub start: WorldStart,
    /// For collisions: the kind of the vehicle nearest the ego at the colliding tick
    /// ("stopped car" or "traffic"); null otherwise.
    pub hit: Option<String>,
    /// For violations: which formula was rejected ("rule 0", "rule 1": `[rules] global` of
    /// the engine config, in order; "option": the running option's phi_o); null otherwise.
    pub violated: Option<String>,
    /// The executed option of each planning step (empty for rows without search).
    pub options: Vec<String>,
    /// The same as one letter each (`DrivingOption::letter`).
    pub option_letters: String,
}

/// What a world looks like at reset (`worlds.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldStart {
    /// The ego's footprint-centre x, m, its speed, m/s, and its lane (0: right).
    pub ego_x: f32,
    pub ego_v: f32,
    pub ego_lane: u8,
    /// The stopped car's centre x, m, if the world has one.
    pub stopped_car_x: Option<f32>,
    /// Moving vehicles: on the main road in the ego's lane, in its other lane, and on the
    /// cross road.
    pub traffic_same_lane: u32,
    pub traffic_other_lane: u32,
    pub traffic_cross: u32,
}

impl WorldOutcome {
    /// A failure in the paper's sense (SPEC 11, `Reason::is_failure`): a collision, a
    /// violation or leaving the road; a timeout is not one.
    pub fn is_failure(&self) -> bool {
        tamp_engine::Reason::from_name(&self.reason).is_some_and(|r| r.is_failure())
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    /// Parses `I/N` (0 <= I < N).
    pub fn parse(s: &str) -> Result<Shard, BadInput> {
        let bad = || BadInput(format!("--shard {s:?}: expected I/N with 0 <= I < N, e.g. 0/4"));
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (u64, u64) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    pub fn holds(&self, world: u64) -> bool {
        world % self.count == self.index
    }
}

/// What a run evaluates; identical across the shards of one evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunHeader {
    pub format: String,
    /// The eval config's TOML text.
    pub config_toml: String,
    /// Worlds per environment (after `--worlds`).
    pub worlds: u64,
    /// Row ids evaluated (after `--rows`), in table order.
    pub rows: Vec<String>,
    /// The search protocol: "paper", "tuned" (`crate::config::Protocol`), or "custom" where
    /// the search settings are neither's (a `--planner-config` file or `--leaf`).
    pub protocol: String,
    /// Which worlds: the test or the validation split.
    pub split: Split,
    /// The split's batch seed (the config's `seed` or `validation_seed`).
    pub seed: u64,
    pub search: SearchConfig,
    /// FNV-1a of the engine and scenario config texts.
    pub engine_fnv: String,
    pub scenarios_fnv: String,
    /// FNV-1a of the shipped policies (every `*.safetensors` of `pretrained_dir()`, by name)
    /// and of the binary's version: what else determines the outcomes.
    pub policies_fnv: String,
    pub version: String,
    /// Only in shard files.
    pub shard: Option<Shard>,
    /// The run was stopped (SIGINT, SIGTERM, SIGHUP): `outcomes` hold only the worlds that
    /// finished before the stop, so its table is not Table 1 (merge refuses such shards).
    #[serde(default)]
    pub partial: bool,
}

/// Whether a row could run: `error` holds why not.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Availability {
    pub row: String,
    pub error: Option<String>,
}

/// `worlds.json` / `shard-I-of-N.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunFile {
    pub header: RunHeader,
    pub availability: Vec<Availability>,
    pub outcomes: Vec<WorldOutcome>,
}

/// Wall times (`timing.json`), kept apart so the other files compare exactly.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Timing {
    pub total_s: f64,
    pub threads: usize,
    /// Per (env/row): wall time of the row, s.
    pub rows_s: BTreeMap<String, f64>,
    /// Per (env/row/world): wall time of the world, ms (with lane batching, from the world's
    /// start to its end while it shared its lanes' ticks with other worlds).
    pub worlds_ms: BTreeMap<String, f64>,
    /// World-ticks simulated: every search's expansions and rollouts and every executed tick.
    #[serde(default)]
    pub world_ticks: u64,
    /// The world's own speed, measured in the same process before and after the run (the
    /// better of the two; `tamp bench sim --threads 1`'s figure): ns per world-step on one core.
    #[serde(default)]
    pub ns_per_world_step: f64,
    /// world_ticks x ns_per_world_step / (total_s x threads): the share of the machine's time
    /// the evaluation spent at the world's own speed (1 = all of it).
    #[serde(default)]
    pub eval_efficiency: f64,
}

/// Everything the evaluation needs, resolved from the arguments.
pub struct EvalSetup {
    pub config: EvalConfig,
    pub header: RunHeader,
    pub engine: EngineConfig,
    pub generators: Vec<Arc<dyn Generator>>,
}

/// Worlds per environment at most (the eval config's own cap too).
pub const MAX_WORLDS: u64 = 1_000_000;

/// Restricts `config` to `rows` (ids, comma-separated lists allowed) and overrides `worlds`.
pub fn select(config: &mut EvalConfig, rows: &[String], worlds: Option<u64>) -> Result<(), BadInput> {
    if let Some(w) = worlds {
        if w == 0 || w > MAX_WORLDS {
            return Err(BadInput(format!("--worlds must be in 1..={MAX_WORLDS}, got {w}")));
        }
        config.worlds = w;
    }
    let wanted: Vec<&str> = rows
        .iter()
        .flat_map(|r| r.split(','))
        .map(str::trim)
        .filter(|r| !r.is_empty())
        .collect();
    if wanted.is_empty() {
        return Ok(());
    }
    let known: Vec<&str> = config.rows.iter().map(|r| r.id.as_str()).collect();
    for w in &wanted {
        if !known.contains(w) {
            return Err(BadInput(format!(
                "--rows: unknown row {w:?}; known rows: {}",
                known.join(", ")
            )));
        }
    }
    config.rows.retain(|r| wanted.contains(&r.id.as_str()));
    Ok(())
}

/// Builds a row's driver, or says why the row is not available.
pub fn driver(
    row: &RowSpec,
    search: &SearchConfig,
    planner_cfg: &crate::config::PlannerConfig,
) -> Result<Driver, String> {
    match row.policy {
        RowPolicy::ManualPolicy => Ok(Driver::ManualPolicy),
        RowPolicy::Search { low, prior } => match build_options(low, prior, planner_cfg) {
            Ok((options, prior)) => Ok(Driver::Search {
                options,
                prior,
                search: search.clone(),
            }),
            Err(e) => Err(format!("{e:#}")),
        },
        RowPolicy::EndToEnd { hidden } => match policy::end_to_end_policy(hidden) {
            Ok(p) => Ok(Driver::EndToEnd(Arc::new(p))),
            Err(e) => Err(format!("{e:#}")),
        },
    }
}

/// Runs the evaluation (the worlds of `shard`, or all) on the current rayon pool.
///
/// When `cancel` is set, the worlds that have not started are skipped (each running one
/// finishes, well under a second) and the run comes back with `header.partial` set.
///
/// With `lanes`, each one-tree search row runs its worlds through `run::LaneWorker`s (a
/// world per lane of the search's batched world); the outcomes are those of the world-by-world
/// run, bit for bit (`tests/eval.rs`).
pub fn evaluate(
    setup: &EvalSetup,
    planner_cfg: &crate::config::PlannerConfig,
    progress: &dyn crate::progress::Progress,
    cancel: &crate::cancel::Cancel,
    lanes: bool,
) -> anyhow::Result<(RunFile, Timing)> {
    let start = Instant::now();
    let cfg = &setup.config;
    let shard = setup.header.shard;
    let worlds: Vec<u64> = (0..cfg.worlds)
        .filter(|&i| shard.is_none_or(|s| s.holds(i)))
        .collect();
    let drivers: Vec<Result<Driver, String>> = cfg
        .rows
        .iter()
        .map(|r| driver(r, &setup.header.search, planner_cfg))
        .collect();
    let availability = cfg
        .rows
        .iter()
        .zip(&drivers)
        .map(|(r, d)| Availability {
            row: r.id.clone(),
            error: d.as_ref().err().cloned(),
        })
        .collect();
    let mut timing = Timing {
        threads: rayon::current_num_threads(),
        ..Timing::default()
    };
    let mut outcomes = Vec::new();
    let ticks = AtomicU64::new(0);
    let width = cfg.envs.iter().map(|e| e.label.len()).max().unwrap_or(0)
        + cfg.rows.iter().map(|r| r.label.len()).max().unwrap_or(0)
        + 3;
    for (env, generator) in cfg.envs.iter().zip(&setup.generators) {
        for (row, driver) in cfg.rows.iter().zip(&drivers) {
            let Ok(driver) = driver else { continue };
            if cancel.is_cancelled() {
                break;
            }
            let row_start = Instant::now();
            // Fails here (bad input, before any world runs) rather than inside the workers.
            let seed = setup.header.seed;
            Worker::new(&setup.engine, generator.clone(), seed, driver)?;
            let bar = progress.task(
                &format!("{:<width$}", format!("{} | {}", env.label, row.label)),
                worlds.len() as u64,
            );
            let results: Vec<(WorldOutcome, f64)> = if lanes && run::one_tree(driver) {
                let next = AtomicUsize::new(0);
                let take = || worlds.get(next.fetch_add(1, Ordering::Relaxed)).copied();
                let found: Mutex<Vec<(WorldOutcome, f64)>> = Mutex::new(Vec::new());
                (0..rayon::current_num_threads()).into_par_iter().try_for_each(
                    |_| -> anyhow::Result<()> {
                        let mut w = run::LaneWorker::new(&setup.engine, generator.clone(), seed, driver)?;
                        let mut local = Vec::new();
                        w.run(&env.id, &row.id, &take, cancel, &mut |o, ms| {
                            bar.inc(1);
                            local.push((o, ms));
                        })?;
                        ticks.fetch_add(w.ticks, Ordering::Relaxed);
                        found.lock().expect("results").extend(local);
                        Ok(())
                    },
                )?;
                let mut found = found.into_inner().expect("results");
                found.sort_by_key(|(o, _)| o.world);
                found
            } else {
                worlds
                    .par_iter()
                    .map_init(
                        || {
                            Worker::new(&setup.engine, generator.clone(), seed, driver)
                                .expect("the same worker was built above")
                        },
                        |worker, &i| {
                            if cancel.is_cancelled() {
                                return None;
                            }
                            let r = worker.run(driver, &env.id, &row.id, i);
                            ticks.fetch_add(std::mem::take(&mut worker.ticks), Ordering::Relaxed);
                            bar.inc(1);
                            Some(r)
                        },
                    )
                    .flatten()
                    .collect()
            };
            bar.finish();
            for (o, ms) in results {
                timing
                    .worlds_ms
                    .insert(format!("{}/{}/{}", o.env, o.row, o.world), ms);
                outcomes.push(o);
            }
            timing.rows_s.insert(
                format!("{}/{}", env.id, row.id),
                row_start.elapsed().as_secs_f64(),
            );
        }
    }
    timing.total_s = start.elapsed().as_secs_f64();
    timing.world_ticks = ticks.into_inner();
    let mut header = setup.header.clone();
    header.partial = cancel.is_cancelled();
    Ok((
        RunFile {
            header,
            availability,
            outcomes,
        },
        timing,
    ))
}

/// The statistics of every (env, row) of a complete run, in table order; `Err` holds why a
/// row is not available.
pub fn table(config: &EvalConfig, run: &RunFile) -> Vec<(usize, usize, Result<RowStats, String>)> {
    let mut out = Vec::new();
    for (e, env) in config.envs.iter().enumerate() {
        for (r, row) in config.rows.iter().enumerate() {
            let avail = run
                .availability
                .iter()
                .find(|a| a.row == row.id)
                .and_then(|a| a.error.clone());
            let stats = match avail {
                Some(why) => Err(why),
                None => {
                    let o: Vec<&WorldOutcome> = run
                        .outcomes
                        .iter()
                        .filter(|o| o.env == env.id && o.row == row.id)
                        .collect();
                    Ok(row_stats(
                        &o,
                        config.bootstrap_resamples,
                        config.bootstrap_seed,
                        &env.id,
                        &row.id,
                    ))
                }
            };
            out.push((e, r, stats));
        }
    }
    out
}
