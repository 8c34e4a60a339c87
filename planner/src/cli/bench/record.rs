//! `tamp bench record`: what recording costs a one-world `tamp sim` episode (issue #8: an
//! unrecorded run pays nothing, a recorded one less than 2x).
//!
//! 1. Whole runs, as a user sees them: `tamp sim --worlds 1 --quiet` of each episode, with and
//!    without `--record`, as child processes of this same binary, alternated (unrecorded,
//!    recorded, unrecorded, ...) so that both see the same machine; medians of wall time.
//! 2. In this process: an episode's time unrecorded and recorded, and the recorder's share of
//!    it split into the per-file part (create, run info, finish) and the per-tick part.
//!
//! The last line is `record_overhead_ratio: R`, the largest recorded/unrecorded ratio of the
//! median wall times of part 1 over the episodes measured.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Args;
use tamp_engine::{AutoReset, EngineConfig, ScenarioSet, TrafficScenario, WorldBatch};

use crate::cli::BadInput;
use crate::record::Recorder;

#[derive(Args, Debug)]
pub struct RecordBenchArgs {
    /// Alternated pairs of whole runs (unrecorded, recorded) per episode.
    #[arg(long, default_value_t = 21)]
    pub runs: usize,
    /// Repetitions of the in-process measurements.
    #[arg(long, default_value_t = 50)]
    pub repeats: usize,
    /// `--threads` for the `tamp sim` runs (default: the command's own default, all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Directory for the recordings (default: the system's temporary directory).
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
}

/// The measured episodes: (scenario, seed); world 0 of each.
const EPISODES: [(&str, u64); 2] = [("stopped-car", 3), ("no-stopped-car", 2)];

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Wall time of one `tamp sim` run, in ms.
fn whole_run(
    exe: &Path,
    scenario: &str,
    seed: u64,
    threads: Option<usize>,
    record: Option<&Path>,
) -> anyhow::Result<f64> {
    let mut cmd = Command::new(exe);
    cmd.args([
        "sim",
        "--scenario",
        scenario,
        "--worlds",
        "1",
        "--quiet",
        "--seed",
    ])
    .arg(seed.to_string());
    if let Some(t) = threads {
        cmd.arg("--threads").arg(t.to_string());
    }
    if let Some(path) = record {
        cmd.arg("--record").arg(path);
    }
    cmd.stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let t = Instant::now();
    let status = cmd.status()?;
    let elapsed = ms(t.elapsed());
    anyhow::ensure!(status.success(), "{cmd:?} failed: {status}");
    Ok(elapsed)
}

/// Phase times of one in-process episode.
#[derive(Default)]
struct Phases {
    total: Duration,
    /// Recorder::create + record_info + finish.
    file: Duration,
    /// Every record_tick.
    ticks: Duration,
    n_ticks: u32,
}

/// One episode as `tamp sim` drives it (batch creation included), recorded to `record` or not.
fn episode(
    cfg: &EngineConfig,
    scenario: &Arc<TrafficScenario>,
    seed: u64,
    record: Option<&Path>,
) -> anyhow::Result<Phases> {
    let mut ph = Phases::default();
    let start = Instant::now();
    let mut batch = WorldBatch::new(cfg, scenario.clone(), 1, seed, AutoReset::Disabled)?;
    let mut rec = match record {
        Some(path) => {
            let t = Instant::now();
            let mut rec = Recorder::create(path, &batch)?;
            let s = seed.to_string();
            rec.record_info(&[("command", "bench record"), ("seed", &s)])?;
            ph.file += t.elapsed();
            let t = Instant::now();
            rec.record_tick(&batch, 0, None, None)?;
            ph.ticks += t.elapsed();
            Some(rec)
        }
        None => None,
    };
    for _ in 0..cfg.max_ticks() {
        batch.step(None);
        if let Some(rec) = rec.as_mut() {
            let t = Instant::now();
            rec.record_tick(&batch, 0, None, None)?;
            ph.ticks += t.elapsed();
        }
        if batch.status(0).done {
            break;
        }
    }
    if let Some(rec) = rec {
        ph.n_ticks = rec.ticks();
        let t = Instant::now();
        rec.finish()?;
        ph.file += t.elapsed();
    }
    ph.total = start.elapsed();
    std::hint::black_box(&batch);
    Ok(ph)
}

pub fn run(args: RecordBenchArgs) -> anyhow::Result<()> {
    if args.runs == 0 || args.repeats == 0 {
        return Err(BadInput("--runs and --repeats must be at least 1".into()).into());
    }
    let exe = std::env::current_exe()?;
    let dir = args.dir.clone().unwrap_or_else(std::env::temp_dir);
    let file = dir.join(format!("tamp-bench-record-{}.mcap", std::process::id()));
    println!(
        "bench record: one-world `tamp sim` episodes, {} alternated run pairs, {} in-process repeats, threads {}",
        args.runs,
        args.repeats,
        args.threads.map_or("default".to_string(), |t| t.to_string())
    );
    println!("  recording to {}", file.display());

    let cfg = EngineConfig::default();
    let set = ScenarioSet::default();
    let mut worst: f64 = 0.0;
    let mut rows = Vec::new();
    for (scenario, seed) in EPISODES {
        let sc = Arc::new(TrafficScenario::new(
            set.get(scenario).cloned().map_err(BadInput)?,
        ));
        // Part 2 first: it also tells the episode's length.
        let mut plain = Vec::with_capacity(args.repeats);
        let mut recorded = Vec::with_capacity(args.repeats);
        let mut per_file = Vec::with_capacity(args.repeats);
        let mut per_tick = Vec::with_capacity(args.repeats);
        let mut ticks = 0;
        episode(&cfg, &sc, seed, None)?; // warm-up
        episode(&cfg, &sc, seed, Some(&file))?;
        for _ in 0..args.repeats {
            plain.push(ms(episode(&cfg, &sc, seed, None)?.total));
            let ph = episode(&cfg, &sc, seed, Some(&file))?;
            recorded.push(ms(ph.total));
            per_file.push(ms(ph.file));
            per_tick.push(ms(ph.ticks) * 1e3 / f64::from(ph.n_ticks.max(1)));
            ticks = ph.n_ticks;
        }
        let (plain, recorded) = (median(&mut plain), median(&mut recorded));
        let (per_file, per_tick) = (median(&mut per_file), median(&mut per_tick));

        // Part 1: whole runs, alternated, after one warm-up pair.
        whole_run(&exe, scenario, seed, args.threads, None)?;
        whole_run(&exe, scenario, seed, args.threads, Some(&file))?;
        let mut without = Vec::with_capacity(args.runs);
        let mut with = Vec::with_capacity(args.runs);
        for _ in 0..args.runs {
            without.push(whole_run(&exe, scenario, seed, args.threads, None)?);
            with.push(whole_run(&exe, scenario, seed, args.threads, Some(&file))?);
        }
        let (without, with) = (median(&mut without), median(&mut with));
        let ratio = with / without;
        worst = worst.max(ratio);
        println!("  {scenario} seed {seed} ({ticks} ticks recorded):");
        println!(
            "    tamp sim (whole run, median wall): unrecorded {without:.2} ms, recorded {with:.2} ms, ratio {ratio:.2}"
        );
        println!(
            "    in process (median): episode unrecorded {plain:.3} ms, recorded {recorded:.3} ms; \
             recorder per file {per_file:.3} ms, per tick {per_tick:.2} us"
        );
        rows.push((scenario, ratio));
    }
    let _ = std::fs::remove_file(&file);
    let names: Vec<String> = rows.iter().map(|(s, r)| format!("{s} {r:.2}")).collect();
    println!("  ratios: {}; headline = the largest", names.join(", "));
    println!("record_overhead_ratio: {worst:.2}");
    Ok(())
}
