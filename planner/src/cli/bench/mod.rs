//! `tamp bench ...`: benchmarks whose LAST printed line is `name: value`.

use clap::{Args, Subcommand};

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    which: Which,
}

#[derive(Subcommand, Debug)]
enum Which {}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    match args.which {}
}
