//! `tamp eval`: Table 1 (SPEC section 11); `tamp eval merge`: combine shard outputs.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, Subcommand};
use tamp_engine::config::{DEFAULT_ENGINE_TOML, DEFAULT_SCENARIOS_TOML};

use crate::cli::BadInput;
use crate::cli::choice::choice;
use crate::cli::plan::load_planner_config;
use crate::cli::world_args::{WorldArgs, with_threads};
use tamp::config::Protocol;
use tamp::eval::config::{DEFAULT_EVAL_FILE, DEFAULT_EVAL_TOML};
use tamp::eval::{
    EvalConfig, EvalSetup, FORMAT, RunHeader, Shard, Split, evaluate, fnv1a, merge, select, write_outputs,
};

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct EvalArgs {
    #[command(subcommand)]
    pub command: Option<EvalCommand>,
    #[command(flatten)]
    pub run: RunArgs,
}

#[derive(Subcommand, Debug)]
pub enum EvalCommand {
    /// Combine shard outputs (`--shard I/N` runs) into the table and files of an unsharded run.
    Merge(MergeArgs),
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Directories holding shard-I-of-N.json files (or the files themselves).
    #[arg(required = true, value_name = "DIR")]
    pub inputs: Vec<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "runs/eval")]
    pub out: PathBuf,
    /// Replace the results of an earlier run in --out (without it, such files are an error).
    #[arg(long)]
    pub force: bool,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    /// Eval config (TOML); default: the embedded configs/eval/table1.toml.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Worlds per environment (default: the config's, 100).
    #[arg(long)]
    pub worlds: Option<u64>,
    /// Output directory.
    #[arg(long, default_value = "runs/eval")]
    pub out: PathBuf,
    /// Replace the results of an earlier run in --out (without it, such files are an error).
    #[arg(long)]
    pub force: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Evaluate only shard I of N (worlds with index % N == I), writing shard-I-of-N.json.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Rows to evaluate (ids, comma-separated; default: all), e.g. manual-policy,simple-manual.
    #[arg(long, value_delimiter = ',')]
    pub rows: Vec<String>,
    /// Search protocol of every search row [default: paper]. paper: the paper's (SPEC 10,
    /// the embedded configs/planner.toml): one tree, 100 iterations to 10 s, rollouts
    /// sampling the row's prior, a new tree every second, no early stop. tuned: ours (the
    /// embedded configs/planner-tuned.toml): value leaves where the prior has a Q-function,
    /// subtree reuse (one tree, every iteration, as the paper's). Not together with
    /// --planner-config (an error).
    #[arg(long, value_parser = choice::<Protocol>(), conflicts_with = "planner_config")]
    pub protocol: Option<Protocol>,
    /// Which worlds: test (the config's `seed`; the reported table) or validation (its
    /// `validation_seed`: the same scenarios, other worlds).
    #[arg(long, value_parser = choice::<Split>(), default_value = "test")]
    pub split: Split,
    /// Planner config (TOML) instead of a protocol's embedded one (not together with
    /// --protocol). The run is labelled with the protocol whose settings the file has, or
    /// "custom".
    #[arg(long, value_name = "FILE")]
    pub planner_config: Option<PathBuf>,
    /// How the search evaluates new leaves, overriding the protocol or the planner config:
    /// rollout | value (a change makes the run's protocol "custom").
    #[arg(long, value_parser = choice::<tamp::mcts::Leaf>())]
    pub leaf: Option<tamp::mcts::Leaf>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Run one-tree search rows world by world instead of a world per lane of the search's
    /// batched world (the outcomes are the same, bit for bit; for measuring what the lane
    /// batching gains).
    #[arg(long)]
    pub world_by_world: bool,
    #[command(flatten)]
    pub world_args: WorldArgs,
}

fn text_of(path: &Option<PathBuf>, default: &str) -> anyhow::Result<String> {
    match path {
        Some(p) => std::fs::read_to_string(p).map_err(|e| BadInput(format!("{}: {e}", p.display())).into()),
        None => Ok(default.to_string()),
    }
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    match args.command {
        Some(EvalCommand::Merge(m)) => run_merge(m),
        None => run_eval(args.run),
    }
}

fn run_eval(args: RunArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    let config_toml = text_of(&args.config, DEFAULT_EVAL_TOML)?;
    let file = args
        .config
        .as_ref()
        .map_or(DEFAULT_EVAL_FILE.to_string(), |p| p.display().to_string());
    let mut config = EvalConfig::parse(&config_toml, &file).map_err(|e| BadInput(format!("{e:#}")))?;
    select(&mut config, &args.rows, args.worlds)?;
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    if args.threads == Some(0) {
        return Err(BadInput("--threads must be at least 1".into()).into());
    }
    let engine = args.world_args.engine()?;
    let generators = config
        .envs
        .iter()
        .map(|e| {
            args.world_args
                .generator(&e.scenario)
                .map(|g| g as std::sync::Arc<dyn tamp_engine::Generator>)
                .map_err(|err| anyhow::anyhow!(BadInput(format!("{file}: environment {:?}: {err:#}", e.id))))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut planner_cfg = load_planner_config(args.protocol, &args.planner_config, Protocol::Paper)?;
    if let Some(leaf) = args.leaf {
        planner_cfg.search.leaf = leaf;
    }
    let header = RunHeader {
        format: FORMAT.into(),
        config_toml,
        worlds: config.worlds,
        rows: config.rows.iter().map(|r| r.id.clone()).collect(),
        protocol: Protocol::name_of(&planner_cfg.search).into(),
        split: args.split,
        seed: config.seed_of(args.split),
        search: planner_cfg.search.clone(),
        engine_fnv: format!(
            "{:016x}",
            fnv1a(text_of(&args.world_args.engine_config, DEFAULT_ENGINE_TOML)?.as_bytes())
        ),
        scenarios_fnv: format!(
            "{:016x}",
            fnv1a(text_of(&args.world_args.scenarios, DEFAULT_SCENARIOS_TOML)?.as_bytes())
        ),
        policies_fnv: tamp::eval::policies_fingerprint(&tamp::options::learned::pretrained_dir()),
        version: env!("CARGO_PKG_VERSION").into(),
        shard,
        partial: false,
    };
    let setup = EvalSetup {
        config,
        header,
        engine,
        generators,
    };
    println!(
        "eval: {} environments x {} rows x {} worlds{}; protocol {}, {} split (seed {})",
        setup.config.envs.len(),
        setup.config.rows.len(),
        setup.config.worlds,
        shard.map_or(String::new(), |s| format!(" (shard {}/{})", s.index, s.count)),
        setup.header.protocol,
        setup.header.split.name(),
        setup.header.seed
    );
    // Before any work: a bad or occupied --out fails now, not after the whole run.
    tamp::eval::prepare_out(&args.out, shard, args.force)?;
    let progress: Box<dyn tamp::progress::Progress> = if args.quiet {
        Box::new(tamp::progress::Silent)
    } else {
        Box::new(crate::cli::progress::Bars::worlds())
    };
    // The world's own speed, before and after the run (the better of the two: the machine is
    // noisy, and a slow moment would flatter the efficiency).
    let ns_before = crate::cli::bench::sim::ns_per_world_step(&args.world_args)?;
    let cancel = crate::cli::signals::cancel_on_signal();
    let (run, mut timing) = with_threads(args.threads, || {
        evaluate(
            &setup,
            &planner_cfg,
            progress.as_ref(),
            &cancel,
            !args.world_by_world,
        )
    })??;
    timing.total_s = start.elapsed().as_secs_f64();
    timing.ns_per_world_step = crate::cli::bench::sim::ns_per_world_step(&args.world_args)?.min(ns_before);
    timing.eval_efficiency = timing.world_ticks as f64 * timing.ns_per_world_step * 1e-9
        / (timing.total_s * timing.threads as f64);
    let table = write_outputs(&setup.config, &run, &timing, &args.out)?;
    print!("{table}");
    report_files(&args.out, shard);
    println!(
        "wall time: {:.1} s on {} threads; {:.3e} world-ticks simulated at {:.1} ns per world-step (one core, the better of before and after the run)",
        timing.total_s, timing.threads, timing.world_ticks as f64, timing.ns_per_world_step
    );
    println!("eval_efficiency: {:.3}", timing.eval_efficiency);
    if run.header.partial {
        return Err(tamp::setup::Interrupted(format!(
            "the partial results of {} world episodes are in {}",
            run.outcomes.len(),
            args.out.display()
        ))
        .into());
    }
    Ok(())
}

fn report_files(out: &Path, shard: Option<Shard>) {
    match shard {
        Some(s) => println!(
            "wrote {}/shard-{}-of-{}.json (+ .timing.json)",
            out.display(),
            s.index,
            s.count
        ),
        None => println!(
            "wrote {0}/table1.md, {0}/table1.csv, {0}/worlds.json, {0}/timing.json",
            out.display()
        ),
    }
}

fn run_merge(args: MergeArgs) -> anyhow::Result<()> {
    tamp::eval::prepare_out(&args.out, None, args.force)?;
    let (config, run, timing) = merge(&args.inputs)?;
    let table = write_outputs(&config, &run, &timing, &args.out)?;
    print!("{table}");
    report_files(&args.out, None);
    Ok(())
}
