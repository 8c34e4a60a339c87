//! `tamp plan`: drive one episode with MCTS over options, replanning every second.

use std::path::PathBuf;
use std::sync::Arc;

use clap::{Args, ValueEnum};
use tamp_engine::{AutoReset, WorldBatch};

use crate::cli::BadInput;
use crate::cli::world_args::WorldArgs;
use crate::config::PlannerConfig;
use crate::episode::run_planned_episode;
use crate::mcts::Planner;
use crate::mcts::prior::{Manual, PriorSource, Softmax, Uniform};
use crate::options::learned::{learned_set, load_policy, policy_path, pretrained_dir};
use crate::options::OptionSet;
use crate::options::simple::simple_set;

/// The high-level prior P(s, o).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PriorKind {
    Learned,
    Manual,
    Uniform,
}

/// The low-level option set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LowLevel {
    Learned,
    Simple,
}

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// Scenario name (see configs/scenarios.toml).
    #[arg(long)]
    pub scenario: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Which world of the scenario (world index).
    #[arg(long, default_value_t = 0)]
    pub world: u64,
    /// Iterations per tree (default: configs/planner.toml).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Root-parallel trees (default: configs/planner.toml).
    #[arg(long)]
    pub trees: Option<usize>,
    #[arg(long, value_enum, default_value_t = PriorKind::Manual)]
    pub prior: PriorKind,
    #[arg(long, value_enum, default_value_t = LowLevel::Simple)]
    pub low_level: LowLevel,
    /// Planner config (TOML); default: the embedded configs/planner.toml.
    #[arg(long, value_name = "FILE")]
    pub planner_config: Option<PathBuf>,
    #[command(flatten)]
    pub world_args: WorldArgs,
}

/// The option set and prior for a (low level, prior) row.
pub fn build_options(low: LowLevel, prior: PriorKind, cfg: &PlannerConfig) -> anyhow::Result<(OptionSet, Arc<dyn PriorSource>)> {
    let options = match low {
        LowLevel::Simple => simple_set(),
        LowLevel::Learned => learned_set(&pretrained_dir()).map_err(|e| BadInput(format!("--low-level learned: {e:#}")))?,
    };
    let prior: Arc<dyn PriorSource> = match prior {
        PriorKind::Manual => Arc::new(Manual { default: options.default, default_weight: cfg.search.manual_default_weight }),
        PriorKind::Uniform => Arc::new(Uniform),
        PriorKind::Learned => {
            // The DQN trained over this very option set (high_level = learned options,
            // high_level_simple = the Simple set), from configs/pretrained/.
            let stem = if options.name == "learned" { "high_level" } else { "high_level_simple" };
            let path = policy_path(&pretrained_dir(), stem);
            let q = load_policy(&path, options.len()).map_err(|e| BadInput(format!("--prior learned: {e:#}")))?;
            let n = options.len();
            Arc::new(Softmax {
                q: move |f: &[f32], out: &mut [f32]| q.forward(f, &mut out[..n]),
                temperature: cfg.search.prior_temperature,
                name: format!("learned ({stem})"),
            })
        }
    };
    Ok((options, prior))
}

pub fn load_planner_config(path: &Option<PathBuf>) -> anyhow::Result<PlannerConfig> {
    match path {
        Some(p) => PlannerConfig::from_file(p).map_err(|e| BadInput(e.to_string()).into()),
        None => Ok(PlannerConfig::default()),
    }
}

pub fn run(args: PlanArgs) -> anyhow::Result<()> {
    let engine = args.world_args.engine()?;
    let generator = args.world_args.generator(&args.scenario)?;
    let mut cfg = load_planner_config(&args.planner_config)?;
    if let Some(i) = args.iterations {
        cfg.search.iterations = i;
    }
    if let Some(t) = args.trees {
        cfg.search.trees = t;
    }
    if cfg.search.iterations == 0 || cfg.search.trees == 0 {
        return Err(BadInput("--iterations and --trees must be at least 1".into()).into());
    }
    cfg.search.seed = args.seed;
    let (options, prior) = build_options(args.low_level, args.prior, &cfg)?;
    let mut world = WorldBatch::new(&engine, generator, 1, args.seed, AutoReset::Disabled)?;
    world.reset_world(0, args.world, 0);
    let formulas = options.register(&mut world)?;
    let mut planner = Planner::new(&engine, cfg.search.clone(), options, prior, &world.snapshot(0))?;
    println!(
        "plan: scenario {} seed {} world {}; {} trees x {} iterations, prior {:?}, options {} ({})",
        args.scenario,
        args.seed,
        args.world,
        cfg.search.trees,
        cfg.search.iterations,
        args.prior,
        planner.options.name,
        planner.options.letters()
    );
    println!("{:>6} {:<16} {:>7} {:>9} {:>8}  path", "t_s", "option", "visits", "value", "ms");
    let dt = engine.time.dt;
    let result = run_planned_episode(&mut world, 0, &mut planner, &formulas, &mut |_, _, _| {});
    for step in &result.steps {
        let r = &step.result;
        let path: String = r.path.iter().map(|&o| planner.options.options[o].letter()).collect();
        println!(
            "{:>6.1} {:<16} {:>7} {:>9.1} {:>8.2}  {}",
            step.tick as f32 * dt,
            planner.options.options[r.best].name(),
            r.visits[r.best],
            r.value(r.best),
            step.search_ms,
            path
        );
    }
    println!(
        "outcome {} after {:.1} s, reward {:.1}, {} planning steps",
        result.reason.name(),
        result.ticks as f32 * dt,
        result.reward,
        result.steps.len()
    );
    Ok(())
}
