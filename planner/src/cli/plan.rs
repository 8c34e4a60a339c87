//! `tamp plan`: drive one episode with MCTS over options, replanning every second.

use std::path::PathBuf;

use clap::Args;
use tamp_engine::{AutoReset, WorldBatch};

use crate::cli::BadInput;
use crate::cli::choice::choice;
use crate::cli::world_args::WorldArgs;
use tamp::config::{PlannerConfig, Protocol};
use tamp::episode::{EpisodeObserver, PlanStep, run_observed_episode};
use tamp::mcts::Leaf;
use tamp::mcts::Planner;
use tamp::record::{Recorder, TreeRecord};
pub use tamp::setup::{LowLevel, PriorKind, build_options};

/// The search settings a command may override, and the option set and prior it plans with.
#[derive(Args, Debug, Clone)]
pub struct SearchArgs {
    /// Iterations per tree (default: configs/planner.toml).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Root-parallel trees (default: configs/planner.toml).
    #[arg(long)]
    pub trees: Option<usize>,
    /// How new leaves are evaluated (default: configs/planner.toml): rollout | value.
    #[arg(long, value_parser = choice::<Leaf>())]
    pub leaf: Option<Leaf>,
    /// The high-level prior.
    #[arg(long, value_parser = choice::<PriorKind>(), default_value = "learned")]
    pub prior: PriorKind,
    /// The low-level option set.
    #[arg(long, value_parser = choice::<LowLevel>(), default_value = "pure")]
    pub low_level: LowLevel,
}

impl SearchArgs {
    /// Applies the overrides to `cfg`; zero iterations or trees is bad input.
    pub fn apply(&self, cfg: &mut PlannerConfig) -> anyhow::Result<()> {
        if let Some(i) = self.iterations {
            cfg.search.iterations = i;
        }
        if let Some(t) = self.trees {
            cfg.search.trees = t;
        }
        if let Some(l) = self.leaf {
            cfg.search.leaf = l;
        }
        if let Some((key, message)) = PlannerConfig::size_error(&cfg.search) {
            return Err(BadInput(format!("--{key}: {message}")).into());
        }
        Ok(())
    }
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
    #[command(flatten)]
    pub search: SearchArgs,
    /// Record the episode (scene, per-tick channels, every search tree) as MCAP.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Write the search tree of planning step `--tree-step` as Graphviz DOT (.dot) or JSON (.json).
    #[arg(long, value_name = "FILE")]
    pub tree: Option<PathBuf>,
    /// Which planning step `--tree` writes (0 = the first search).
    #[arg(long, default_value_t = 0)]
    pub tree_step: usize,
    /// Also print every root option's visits and mean value at each planning step.
    #[arg(long)]
    pub verbose: bool,
    /// Search protocol: paper (the default, embedded configs/planner.toml) | tuned (embedded
    /// configs/planner-tuned.toml). Not together with --planner-config.
    #[arg(long, value_parser = choice::<Protocol>(), conflicts_with = "planner_config")]
    pub protocol: Option<Protocol>,
    /// Planner config (TOML) instead of a protocol's embedded one. The search flags
    /// (--iterations, --trees, --leaf) override either.
    #[arg(long, value_name = "FILE")]
    pub planner_config: Option<PathBuf>,
    #[command(flatten)]
    pub world_args: WorldArgs,
}

/// The planner config of a command: `--planner-config FILE` if given, else `--protocol`'s
/// embedded config, else `default`'s. A file's error is bad input.
pub fn load_planner_config(
    protocol: Option<Protocol>,
    path: &Option<PathBuf>,
    default: Protocol,
) -> anyhow::Result<PlannerConfig> {
    PlannerConfig::load(protocol, path.as_deref(), default).map_err(|e| BadInput(e.to_string()).into())
}

/// Collects the search trees and records the episode.
struct Watch {
    recorder: Option<Recorder>,
    keep_trees: bool,
    trees: Vec<TreeRecord>,
    /// The ego's planned path (rear axle, m) of the current plan.
    path: Vec<(f32, f32)>,
    dt: f32,
    option_names: Vec<String>,
    error: Option<anyhow::Error>,
    /// Set by Ctrl-C / SIGTERM while recording: the episode stops and the file is finished.
    cancel: Option<tamp::cancel::Cancel>,
}

impl EpisodeObserver for Watch {
    fn stop(&self) -> bool {
        self.cancel.as_ref().is_some_and(|c| c.is_cancelled())
    }

    fn on_plan(&mut self, planner: &Planner, step: &PlanStep) {
        if !self.keep_trees {
            return;
        }
        let tree = planner.tree(step.result.path_tree);
        let record = tamp::mcts::export::tree_record(tree, &planner.options);
        self.path = record
            .chosen_path
            .iter()
            .map(|&n| {
                let (x, y, _, _) = tree.snapshot[n].ego_pose();
                (x, y)
            })
            .collect();
        if let Some(r) = self.recorder.as_mut()
            && let Err(e) = r.record_plan(f64::from(step.tick) * f64::from(self.dt), &record)
        {
            self.error.get_or_insert(e.into());
        }
        self.trees.push(record);
    }

    fn on_tick(&mut self, world: &WorldBatch, w: usize, step: &PlanStep) {
        if let Some(r) = self.recorder.as_mut() {
            let option = self.option_names[step.result.best].as_str();
            if let Err(e) = r.record_tick(world, w, Some(option), Some(&self.path)) {
                self.error.get_or_insert(e.into());
            }
        }
    }
}

pub fn run(args: PlanArgs) -> anyhow::Result<()> {
    let engine = args.world_args.engine()?;
    let generator = args.world_args.generator(&args.scenario)?;
    let mut cfg = load_planner_config(args.protocol, &args.planner_config, Protocol::Paper)?;
    args.search.apply(&mut cfg)?;
    // The tree seed `tamp eval` gives this world, so that an episode of its worlds.json
    // replays here.
    cfg.search.seed = tamp::eval::run::search_seed(cfg.search.seed, args.world);
    let (options, prior) = build_options(args.search.low_level, args.search.prior, &cfg)?;
    let mut world = WorldBatch::new(&engine, generator, 1, args.seed, AutoReset::Disabled)?;
    world.reset_world(0, args.world, 0);
    let formulas = options.register(&mut world)?;
    let mut planner = Planner::new(&engine, cfg.search.clone(), options, prior, &world.snapshot(0))?;
    println!(
        "plan: scenario {} seed {} world {}; protocol {}, {} x {} iterations, prior {:?}, options {} ({})",
        args.scenario,
        args.seed,
        args.world,
        Protocol::name_of(&cfg.search),
        tamp::mcts::trees_label(planner.trees()),
        cfg.search.iterations,
        args.search.prior,
        planner.options.name,
        planner.options.letters()
    );
    println!(
        "{:>6} {:<16} {:>7} {:>9} {:>8} {:>5}  path",
        "t_s", "option", "visits", "value", "ms", "kept"
    );
    let dt = engine.time.dt;
    if let Some(t) = &args.tree {
        let ext = t.extension().and_then(|e| e.to_str()).unwrap_or("");
        if ext != "dot" && ext != "json" {
            return Err(BadInput(format!(
                "--tree {}: the file must end in .dot or .json",
                t.display()
            ))
            .into());
        }
        // Before the episode: a path that cannot be written fails now (opened without
        // truncating, so an existing file is only replaced once the tree is there).
        std::fs::OpenOptions::new()
            .append(true)
            .create(true)
            .open(t)
            .map_err(|e| BadInput(format!("--tree {}: {e}", t.display())))?;
    }
    let cancel = args
        .record
        .as_ref()
        .map(|_| crate::cli::signals::cancel_on_signal());
    let recorder = match &args.record {
        Some(path) => {
            let mut r = tamp::record::Recorder::create(path, &world)
                .map_err(|e| BadInput(format!("--record {}: {e}", path.display())))?;
            r.record_info(&[
                ("command", "plan"),
                ("scenario", &args.scenario),
                ("seed", &args.seed.to_string()),
                ("world", &args.world.to_string()),
            ])?;
            r.record_tick(&world, 0, None, None)?;
            Some(r)
        }
        None => None,
    };
    let mut watch = Watch {
        recorder,
        keep_trees: args.record.is_some() || args.tree.is_some(),
        trees: Vec::new(),
        path: Vec::new(),
        dt,
        option_names: planner
            .options
            .options
            .iter()
            .map(|o| o.name().to_string())
            .collect(),
        error: None,
        cancel,
    };
    let result = run_observed_episode(&mut world, 0, &mut planner, &formulas, &mut watch);
    let record_error = watch.error.take();
    if let Some(e) = record_error {
        return Err(e);
    }
    if let Some(r) = watch.recorder.take() {
        let path = r.path().to_path_buf();
        r.finish()?;
        println!("recorded {}", path.display());
        if watch.stop() {
            return Err(tamp::setup::Interrupted(format!(
                "the recording {} was finished after {} planning steps",
                path.display(),
                result.steps.len()
            ))
            .into());
        }
    }
    if let Some(t) = &args.tree {
        let Some(tree) = watch.trees.get(args.tree_step) else {
            return Err(BadInput(format!(
                "--tree-step {}: the episode had {} planning steps",
                args.tree_step,
                watch.trees.len()
            ))
            .into());
        };
        let text = if t.extension().and_then(|e| e.to_str()) == Some("dot") {
            tamp::mcts::export::to_dot(tree, &planner.options)
        } else {
            serde_json::to_string_pretty(tree)?
        };
        std::fs::write(t, text).map_err(|e| anyhow::anyhow!("{}: {e}", t.display()))?;
        println!(
            "wrote the search tree of planning step {} to {}",
            args.tree_step,
            t.display()
        );
    }
    for step in &result.steps {
        let r = &step.result;
        let path: String = r
            .path
            .iter()
            .map(|&o| planner.options.options[o].letter())
            .collect();
        println!(
            "{:>6.1} {:<16} {:>7} {:>9.1} {:>8.2} {:>5}  {}",
            step.tick as f32 * dt,
            planner.options.options[r.best].name(),
            r.visits[r.best],
            r.value(r.best),
            step.search_ms,
            r.kept_trees,
            path
        );
        if args.verbose {
            for (o, opt) in planner.options.options.iter().enumerate() {
                if r.visits[o] > 0 {
                    println!(
                        "{:>24} {:<16} {:>7} {:>9.1}",
                        "",
                        opt.name(),
                        r.visits[o],
                        r.value(o)
                    );
                }
            }
        }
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
