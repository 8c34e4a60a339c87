//! `tamp bench plan`: wall time of one search (100 iterations to 10 s) on stopped-car worlds.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use tamp_engine::{AutoReset, WorldBatch};

use crate::cli::BadInput;
use crate::cli::plan::{SearchArgs, build_options, load_planner_config};
use crate::cli::world_args::{WorldArgs, with_threads};
use tamp::config::Protocol;
use tamp::mcts::Planner;

#[derive(Args, Debug)]
pub struct PlanBenchArgs {
    /// Searches to time (each from a different world's start).
    #[arg(long, default_value_t = 40)]
    pub searches: usize,
    #[arg(long)]
    pub threads: Option<usize>,
    /// Search protocol: tuned (the default here, embedded configs/planner-tuned.toml) | paper
    /// (embedded configs/planner.toml). Not together with --planner-config.
    #[arg(long, value_parser = crate::cli::choice::choice::<Protocol>(), conflicts_with = "planner_config")]
    pub protocol: Option<Protocol>,
    /// Planner config (TOML) instead of a protocol's embedded one. The search flags override
    /// either.
    #[arg(long, value_name = "FILE")]
    pub planner_config: Option<PathBuf>,
    #[command(flatten)]
    pub search: SearchArgs,
    #[command(flatten)]
    pub world: WorldArgs,
}

pub fn run(args: PlanBenchArgs) -> anyhow::Result<()> {
    if args.searches == 0 {
        return Err(BadInput("--searches must be at least 1".into()).into());
    }
    let engine = args.world.engine()?;
    let generator = args.world.generator("stopped-car")?;
    // The tuned protocol by default: what this benchmark measured before the paper's
    // protocol became the default of `tamp eval` and `tamp plan` (its figures in the README
    // stay comparable); `--protocol paper` times the paper's search.
    let mut cfg = load_planner_config(args.protocol, &args.planner_config, Protocol::Tuned)?;
    args.search.apply(&mut cfg)?;
    let threads = args.threads.unwrap_or_else(rayon::current_num_threads);
    let (options, prior) = build_options(args.search.low_level, args.search.prior, &cfg)?;
    let act_ns = ns_per_act(&engine, &options, generator.clone())?;
    println!(
        "bench plan: {} searches, protocol {}, {} x {} iterations to {} s, options {}, prior {:?}, leaf {:?}, threads {}",
        args.searches,
        Protocol::name_of(&cfg.search),
        tamp::mcts::trees_label(tamp::mcts::searched_trees(&cfg.search, prior.as_ref())),
        cfg.search.iterations,
        cfg.search.horizon,
        options.name,
        args.search.prior,
        cfg.search.leaf,
        threads
    );
    // The world's own speed before and after the searches, the better of the two (noise).
    let ns_before = crate::cli::bench::sim::ns_per_world_step(&args.world)?;
    let times = with_threads(Some(threads), || -> anyhow::Result<(Vec<f64>, u64)> {
        let world = WorldBatch::new(&engine, generator.clone(), args.searches, 7, AutoReset::Disabled)?;
        let mut planner = Planner::new(&engine, cfg.search.clone(), options, prior, &world.snapshot(0))?;
        // Warm-up search.
        planner.plan(&world.snapshot(0));
        let mut times = Vec::with_capacity(args.searches);
        let (mut nodes, mut ticks) = (0, 0u64);
        for w in 0..args.searches {
            // Each search starts from a different world's initial state (an episode's first search).
            let root = world.snapshot(w);
            let t = Instant::now();
            let r = planner.plan(&root);
            times.push(t.elapsed().as_secs_f64() * 1e3);
            nodes += r.nodes;
            ticks += r.ticks;
        }
        let n = args.searches as f64;
        println!(
            "  nodes per search {:.0}, world-ticks per search {:.0}",
            nodes as f64 / n,
            ticks as f64 / n
        );
        Ok((times, ticks))
    })??;
    let (mut times, ticks) = times;
    let total_ms: f64 = times.iter().sum();
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    println!(
        "  min {:.2} ms, median {:.2} ms, max {:.2} ms",
        times[0],
        median,
        times[times.len() - 1]
    );
    // The search's cost against the world's own: the ticks it simulated at the speed of
    // `tamp bench sim --threads 1`, measured now, over the searches' wall time (one thread
    // per tree group; 1 = the search costs only the world-steps it simulates).
    let ns = crate::cli::bench::sim::ns_per_world_step(&args.world)?.min(ns_before);
    let efficiency = ticks as f64 * ns * 1e-6 / total_ms;
    println!(
        "  {:.1} ns per world-step (bench sim, one core, the better of before and after): the ticks cost {:.2} ms per search at the world's speed",
        ns,
        ticks as f64 * ns * 1e-6 / args.searches as f64
    );
    // Where a tick of a one-tree search goes, measured now: the world step of its one live lane
    // (a whole chunk's SIMD work) and the running option's actor. Against them, the ceilings of
    // `search_efficiency`: with this step, and with a one-world step as cheap as a full chunk's
    // lane (`bench sim`), the actor still run once per tick.
    let lane_ns = crate::cli::bench::sim::ns_per_world_step_of(&args.world, 1, 20_000)?;
    println!(
        "  per tick: one-world step {lane_ns:.0} ns ({:.1}x a full chunk's lane), the option's actor {act_ns:.0} ns; \
         search_efficiency at most {:.2} with this step, {:.2} with a one-world step at the lane's cost",
        lane_ns / ns,
        ns / (lane_ns + act_ns),
        ns / (ns + act_ns)
    );
    println!("search_efficiency: {efficiency:.3}");
    println!("search_ms_median: {median:.3}");
    Ok(())
}

/// Mean ns of one `act` (what the search runs per lane and tick) over the set's options, on the
/// first world of `generator`: a learned option's actor forward and its mapping to the bounds.
/// Each option is timed on its own, called again and again, as a lane runs one option for up
/// to a second (its weights stay in cache); the best of three runs per option.
fn ns_per_act(
    engine: &tamp_engine::EngineConfig,
    options: &tamp::options::OptionSet,
    generator: std::sync::Arc<dyn tamp_engine::Generator>,
) -> anyhow::Result<f64> {
    let world = WorldBatch::new(engine, generator, 1, 7, AutoReset::Disabled)?;
    let obs = tamp::options::EgoObs::of(&world, 0);
    let calls = 5_000;
    let mut total = 0.0;
    for o in &options.options {
        let mut best = f64::INFINITY;
        for _ in 0..3 {
            let t = Instant::now();
            for _ in 0..calls {
                std::hint::black_box(o.act(std::hint::black_box(&obs)));
            }
            best = best.min(t.elapsed().as_secs_f64());
        }
        total += best * 1e9 / calls as f64;
    }
    Ok(total / options.options.len().max(1) as f64)
}
