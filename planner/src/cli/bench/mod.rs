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

/// The median of `v` (the mean of the middle two for an even count; NaN if empty).
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_median_of_odd_even_and_empty_lists() {
        assert_eq!(super::median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(super::median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(super::median(&mut []).is_nan());
    }
}
