//! `tamp bench ...`: benchmarks whose LAST printed line is `name: value`.

use clap::{Args, Subcommand};

mod learn;
mod ltl;
mod plan;
mod record;
pub mod sim;

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    which: Which,
}

#[derive(Subcommand, Debug)]
enum Which {
    /// One MCTS search; last line `search_ms_median: N`.
    Plan(plan::PlanBenchArgs),
    /// Batched world steps; last line `world_steps_per_s: N`.
    Sim(sim::SimBenchArgs),
    /// LTL monitor steps for many worlds x formulas; last line `formula_steps_per_s: N`.
    Ltl(ltl::LtlBenchArgs),
    /// DDPG / DQN update throughput; last line `ddpg_updates_per_s: N`.
    Learn(learn::LearnBenchArgs),
    /// What recording costs a one-world `tamp sim`; last line `record_overhead_ratio: R`.
    Record(record::RecordBenchArgs),
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    match args.which {
        Which::Plan(a) => plan::run(a),
        Which::Sim(a) => sim::run(a),
        Which::Ltl(a) => ltl::run(a),
        Which::Learn(a) => learn::run(a),
        Which::Record(a) => record::run(a),
    }
}
