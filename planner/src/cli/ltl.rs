//! `tamp ltl ...`: verdicts over a trace file, HOA export, formula checks.

use clap::{Args, Subcommand};

#[derive(Args, Debug)]
pub struct LtlArgs {
    #[command(subcommand)]
    which: Which,
}

#[derive(Subcommand, Debug)]
enum Which {}

pub fn run(args: LtlArgs) -> anyhow::Result<()> {
    match args.which {}
}
