//! `tamp plot curves RUN_DIR`: training curves from the CSV files a training run writes
//! (`tamp_learners::write_curve_csv`: `step,updates,episodes,recent_return,loss,actor_loss`;
//! any CSV whose header starts with `step` works). One row of panels per CSV file, one panel
//! per column against `step` (counter columns `updates` and `episodes` are left out).

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};

use crate::cli::BadInput;
use tamp::record::draw::{self, BLACK_, Rgba};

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

/// One CSV file: its columns (after `step`) and rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Curves {
    pub name: String,
    pub columns: Vec<String>,
    pub step: Vec<f64>,
    /// `values[c][row]`; unparsable cells are NaN.
    pub values: Vec<Vec<f64>>,
}

const SKIP: [&str; 2] = ["updates", "episodes"];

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

fn fmt_num(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if !(1e-2..1e4).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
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
    let panels: Vec<Vec<usize>> = sets
        .iter()
        .map(|s| {
            (0..s.columns.len())
                .filter(|&c| !SKIP.contains(&s.columns[c].as_str()))
                .collect()
        })
        .collect();
    let ncols = panels.iter().map(Vec::len).max().unwrap_or(1).max(1);
    let (pw, ph) = (380.0f32, 230.0f32);
    let w = (ncols as f32 * pw) as u32;
    let h = (sets.len() as f32 * ph) as u32;
    let line = Rgba(0.12, 0.42, 0.95, 1.0);
    let frame = Rgba(0.3, 0.3, 0.3, 1.0);
    let grid = Rgba(0.88, 0.88, 0.88, 1.0);
    draw::save(&args.out, (w, h), |c| {
        for (row, set) in sets.iter().enumerate() {
            for (k, &col) in panels[row].iter().enumerate() {
                let (ox, oy) = (k as f32 * pw, row as f32 * ph);
                let (l, t, r, b) = (ox + 64.0, oy + 30.0, ox + pw - 16.0, oy + ph - 34.0);
                c.text(
                    &format!("{}: {}", set.name, set.columns[col]),
                    (ox + 10.0, oy + 8.0),
                    2.0,
                    BLACK_,
                )?;
                let pts: Vec<(f64, f64)> = set
                    .step
                    .iter()
                    .zip(&set.values[col])
                    .filter(|(s, v)| s.is_finite() && v.is_finite())
                    .map(|(&s, &v)| (s, v))
                    .collect();
                for q in 1..4 {
                    let y = t + (b - t) * q as f32 / 4.0;
                    c.polyline(&[(l, y), (r, y)], grid, 1)?;
                }
                c.polyline(&[(l, t), (r, t), (r, b), (l, b), (l, t)], frame, 1)?;
                if pts.is_empty() {
                    c.text_centred("no data", (0.5 * (l + r), 0.5 * (t + b)), 2.0, frame)?;
                    continue;
                }
                let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
                let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
                for &(x, y) in &pts {
                    x0 = x0.min(x);
                    x1 = x1.max(x);
                    y0 = y0.min(y);
                    y1 = y1.max(y);
                }
                if x1 <= x0 {
                    x1 = x0 + 1.0;
                }
                if y1 <= y0 {
                    let pad = y0.abs().max(1.0) * 0.05;
                    y0 -= pad;
                    y1 += pad;
                }
                let map = |x: f64, y: f64| {
                    (
                        l + ((x - x0) / (x1 - x0)) as f32 * (r - l),
                        b - ((y - y0) / (y1 - y0)) as f32 * (b - t),
                    )
                };
                let poly: Vec<(f32, f32)> = pts.iter().map(|&(x, y)| map(x, y)).collect();
                if poly.len() == 1 {
                    c.circle(poly[0], 3.0, line)?;
                } else {
                    c.polyline(&poly, line, 2)?;
                }
                let ytop = fmt_num(y1);
                let ybot = fmt_num(y0);
                c.text(
                    &ytop,
                    (l - 6.0 - tamp::record::font::width(&ytop) as f32, t),
                    1.0,
                    BLACK_,
                )?;
                c.text(
                    &ybot,
                    (l - 6.0 - tamp::record::font::width(&ybot) as f32, b - 7.0),
                    1.0,
                    BLACK_,
                )?;
                c.text(&fmt_num(x0), (l, b + 6.0), 1.0, BLACK_)?;
                let xr = fmt_num(x1);
                c.text(
                    &xr,
                    (r - tamp::record::font::width(&xr) as f32, b + 6.0),
                    1.0,
                    BLACK_,
                )?;
                c.text_centred("step", (0.5 * (l + r), b + 20.0), 1.0, frame)?;
            }
        }
        Ok(())
    })?;
    eprintln!("wrote {}", args.out.display());
    Ok(())
}
