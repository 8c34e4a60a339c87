//! `tamp export`: a training checkpoint to safetensors in PyTorch's layout.

use clap::Args;

#[derive(Args, Debug)]
pub struct ExportArgs {}

pub fn run(_args: ExportArgs) -> anyhow::Result<()> {
    anyhow::bail!("tamp export is not built yet")
}
