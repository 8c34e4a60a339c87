//! `tamp bench ltl`.

use clap::Args;

#[derive(Args, Debug)]
pub struct LtlBenchArgs {}

pub fn run(_args: LtlBenchArgs) -> anyhow::Result<()> {
    anyhow::bail!("tamp bench ltl is not built yet")
}
