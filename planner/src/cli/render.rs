//! `tamp render`: pictures from a recording. The episode top-down with each vehicle's
//! footprint at intervals in fading colour (the paper's Figure 2), or with `--tree STEP` one
//! planning step's search tree (the paper's Figure 3).

use std::path::PathBuf;

use clap::Args;

use crate::cli::BadInput;
use tamp::record::{Recording, draw, figures};

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// The recording (.mcap) to draw.
    pub file: PathBuf,
    /// Output picture: .png or .svg.
    #[arg(long, value_name = "FIG.png|svg")]
    pub out: PathBuf,
    /// Draw the search tree of planning step STEP (0-based) instead of the episode.
    #[arg(long, value_name = "STEP")]
    pub tree: Option<usize>,
    /// Seconds between drawn footprints.
    #[arg(long, default_value_t = 1.0)]
    pub every: f32,
    /// Pixels per metre.
    #[arg(long, default_value_t = 10.0)]
    pub scale: f32,
}

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    if !draw::supported(&args.out) {
        return Err(BadInput(format!("--out {}: must end in .png or .svg", args.out.display())).into());
    }
    let every_ok = args.every > 0.0 && args.every.is_finite();
    let scale_ok = (1.0..=100.0).contains(&args.scale);
    if !(every_ok && scale_ok) {
        return Err(BadInput("--every must be > 0 and --scale in [1, 100]".into()).into());
    }
    let rec = Recording::open(&args.file).map_err(|e| BadInput(e.to_string()))?;
    if let Some(t) = &rec.truncated {
        eprintln!(
            "warning: {} is cut short ({t}); drawing what was read",
            args.file.display()
        );
    }
    match args.tree {
        Some(step) => {
            let Some((time_s, tree)) = rec.trees.get(step) else {
                return Err(BadInput(format!(
                    "{}: no planning step {step} (the recording has {} search trees)",
                    args.file.display(),
                    rec.trees.len()
                ))
                .into());
            };
            if tree.nodes.is_empty() {
                return Err(BadInput(format!(
                    "{}: planning step {step} has an empty tree",
                    args.file.display()
                ))
                .into());
            }
            figures::tree(step, *time_s, tree, &args.out)
        }
        None => {
            if rec.frames.is_empty() {
                return Err(BadInput(format!(
                    "{}: no {} messages to draw",
                    args.file.display(),
                    tamp::record::topics::VEHICLE_STATES
                ))
                .into());
            }
            figures::episode(&rec, args.every, args.scale, &args.out)
        }
    }?;
    eprintln!("wrote {}", args.out.display());
    Ok(())
}
