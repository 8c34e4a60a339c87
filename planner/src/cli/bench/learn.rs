//! `tamp bench learn`.

use clap::Args;

#[derive(Args, Debug)]
pub struct LearnBenchArgs {}

pub fn run(_args: LearnBenchArgs) -> anyhow::Result<()> {
    anyhow::bail!("tamp bench learn is not built yet")
}
