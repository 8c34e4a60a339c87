//! `tamp plot curves RUN_DIR`: training curves from the CSV files a training run writes
//! (`tamp_learners::write_curve_csv`: `step,updates,episodes,recent_return,loss,actor_loss`;
//! any CSV whose header starts with `step` works). One row of panels per CSV file, one panel
//! per column against `step` (counter columns `updates` and `episodes` are left out).

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};

use crate::cli::BadInput;
use tamp::record::draw;
use tamp::record::figures::{self, Curves};

#[derive(Args, Debug)]
pub struct PlotArgs {
    #[command(subcommand)]
    pub what: PlotCommand,
}

#[derive(Subcommand, Debug)]
pub enum PlotCommand {
    /// Training curves from a run directory's CSV files (or one CSV file).
    Curves(CurvesArgs),
}

#[derive(Args, Debug)]
pub struct CurvesArgs {
    /// A training run's directory (every *.csv of its curves/, or of itself) or one CSV file.
    pub run_dir: PathBuf,
    /// Output picture: .png or .svg.
    #[arg(long, value_name = "FIG.png|svg")]
    pub out: PathBuf,
}

pub fn run(args: PlotArgs) -> anyhow::Result<()> {
    match args.what {
        PlotCommand::Curves(a) => curves(a),
    }
}

/// Reads a `step,...` CSV.
pub fn read_csv(path: &Path) -> anyhow::Result<Curves> {
    let text = std::fs::read_to_string(path).map_err(|e| BadInput(format!("{}: {e}", path.display())))?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<String> = lines
        .next()
        .ok_or_else(|| BadInput(format!("{}: empty file", path.display())))?
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    if header.first().map(String::as_str) != Some("step") {
        return Err(BadInput(format!(
            "{}: the header must start with `step` (found `{}`)",
            path.display(),
            header.join(",")
        ))
        .into());
    }
    let columns: Vec<String> = header[1..].to_vec();
    let mut step = Vec::new();
    let mut values = vec![Vec::new(); columns.len()];
    for (i, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let s: f64 = cells[0].parse().map_err(|_| {
            BadInput(format!(
                "{}: line {}: step `{}` is not a number",
                path.display(),
                i + 2,
                cells[0]
            ))
        })?;
        step.push(s);
        for (c, col) in values.iter_mut().enumerate() {
            col.push(cells.get(c + 1).and_then(|x| x.parse().ok()).unwrap_or(f64::NAN));
        }
    }
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(Curves {
        name,
        columns,
        step,
        values,
    })
}

fn curves(args: CurvesArgs) -> anyhow::Result<()> {
    if !draw::supported(&args.out) {
        return Err(BadInput(format!("--out {}: must end in .png or .svg", args.out.display())).into());
    }
    // A training run writes its curves into `RUN_DIR/curves/`; a directory of CSV files works too.
    let dir = if args.run_dir.join("curves").is_dir() {
        args.run_dir.join("curves")
    } else {
        args.run_dir.clone()
    };
    let files: Vec<PathBuf> = if dir.is_dir() {
        let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
            .map_err(|e| BadInput(format!("{}: {e}", dir.display())))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "csv"))
            .collect();
        v.sort();
        v
    } else if args.run_dir.is_file() {
        vec![args.run_dir.clone()]
    } else {
        return Err(BadInput(format!("{}: no such file or directory", args.run_dir.display())).into());
    };
    if files.is_empty() {
        return Err(BadInput(format!("{}: no .csv files", dir.display())).into());
    }
    let sets: Vec<Curves> = files.iter().map(|f| read_csv(f)).collect::<anyhow::Result<_>>()?;
    figures::curves(&sets, &args.out)?;
    eprintln!("wrote {}", args.out.display());
    Ok(())
}
