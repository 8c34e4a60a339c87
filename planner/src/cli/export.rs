//! `tamp export`: a training checkpoint to safetensors in PyTorch's layout.
//!
//! `tamp export --checkpoint DIR --out FILE.safetensors [--feature-layout "a,b,c"]` writes the
//! DDPG actor (`actor.0.weight`, ...) or the DQN Q-network (`q.0.weight`, ...) of the checkpoint
//! in `DIR`, with metadata (network shape, activations, action scaling, feature layout, the
//! training config and this command line). See `learners/README.md` for loading it in Python.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use tamp_learners::{Ddpg, Dqn};

use super::BadInput;

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// Checkpoint directory written by a DDPG or DQN training run (holds `state.json`).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Output file (`.safetensors`); written atomically.
    #[arg(long)]
    out: PathBuf,
    /// Comma-separated names of the input features, stored in the metadata.
    #[arg(long, default_value = "")]
    feature_layout: String,
}

pub fn run(args: ExportArgs) -> anyhow::Result<()> {
    let state = args.checkpoint.join("state.json");
    let text = std::fs::read(&state).map_err(|e| BadInput(format!("{}: {e}", state.display())))?;
    let v: serde_json::Value = serde_json::from_slice(&text)
        .map_err(|e| BadInput(format!("checkpoint {}: corrupt state: {e}", state.display())))?;
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    let bad = |e: tamp_learners::Error| anyhow::Error::new(BadInput(e.to_string()));
    match v["algo"].as_str() {
        Some("ddpg") => {
            let agent = Ddpg::load_checkpoint(&args.checkpoint, None).map_err(bad)?;
            agent
                .export_actor(&args.out, &args.feature_layout, &command)
                .map_err(bad)?;
        }
        Some("dqn") => {
            let agent = Dqn::load_checkpoint(&args.checkpoint, None).map_err(bad)?;
            agent
                .export_q(&args.out, &args.feature_layout, &command)
                .map_err(bad)?;
        }
        other => {
            return Err(BadInput(format!(
                "checkpoint {}: unknown algo {other:?} (expected \"ddpg\" or \"dqn\")",
                state.display()
            ))
            .into());
        }
    }
    // Read it back so a broken export never goes unnoticed.
    tamp_learners::Mlp::from_safetensors(&args.out)
        .with_context(|| format!("re-reading {}", args.out.display()))?;
    println!("wrote {}", args.out.display());
    Ok(())
}
