//! `tamp bench record`: what recording costs a one-world `tamp sim` episode (issue #8: an
//! unrecorded run pays nothing, a recorded one less than 2x).
//!
//! 1. Whole runs, as a user sees them: `tamp sim --worlds 1 --quiet` of each episode, with and
//!    without `--record`, as child processes of this same binary, alternated (unrecorded,
//!    recorded, unrecorded, ...) so that both see the same machine; medians of wall time and of
//!    the CPU time of all their threads (`getrusage` of the children). The CPU ratio is what
//!    the wall ratio becomes when the other cores are busy (the writer thread then runs on the
//!    same core as the simulation).
//! 2. In this process: an episode (batch creation included) unrecorded and recorded, wall
//!    and CPU time, and the recorder's time on the calling thread: creating the file (with the
//!    run info), each tick, and `finish` (which waits for the writer thread to write the rest).
//!
//! The last line is `record_overhead_ratio: R`, the largest recorded/unrecorded ratio of the
//! median wall times of part 1 over the episodes measured.

use super::median;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Args;
use tamp_engine::{AutoReset, EngineConfig, ScenarioSet, TrafficScenario, WorldBatch};

use crate::cli::BadInput;
use tamp::record::Recorder;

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

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// CPU time so far (user + system), in seconds, of this process (all threads) or of its
/// waited-for children: `getrusage`, to the microsecond.
#[cfg(unix)]
fn cpu_s(children: bool) -> Option<f64> {
    let who = if children {
        libc::RUSAGE_CHILDREN
    } else {
        libc::RUSAGE_SELF
    };
    // SAFETY: `getrusage` only writes the `rusage` it is given, which lives through the call.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(who, &mut usage) } != 0 {
        return None;
    }
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    Some(s(usage.ru_utime) + s(usage.ru_stime))
}

#[cfg(not(unix))]
fn cpu_s(_children: bool) -> Option<f64> {
    None
}

/// Mean CPU time per call of `f` over `n` calls, in ms (`None` where it cannot be read).
fn cpu_per_call(
    children: bool,
    n: usize,
    mut f: impl FnMut() -> anyhow::Result<()>,
) -> anyhow::Result<Option<f64>> {
    let before = cpu_s(children);
    for _ in 0..n {
        f()?;
    }
    Ok(before.zip(cpu_s(children)).map(|(a, b)| (b - a) * 1e3 / n as f64))
}

fn cpu_text(what: &str, without: Option<f64>, with: Option<f64>) -> String {
    match (without, with) {
        (Some(a), Some(b)) if a > 0.0 => format!(
            "; CPU (all threads, {what}) {a:.2} ms vs {b:.2} ms, ratio {:.2}",
            b / a
        ),
        _ => String::new(),
    }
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

/// Phase times of one in-process episode (the recorder's on the calling thread).
#[derive(Default)]
struct Phases {
    total: Duration,
    /// Recorder::create + record_info.
    create: Duration,
    /// Every record_tick.
    ticks: Duration,
    /// Recorder::finish.
    finish: Duration,
    n_ticks: u32,
    /// Whether the recording had a writer thread (`WriterMode::Auto` decides per recording).
    threaded: bool,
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
            ph.threaded = rec.writer_thread();
            let s = seed.to_string();
            rec.record_info(&[("command", "bench record"), ("seed", &s)])?;
            ph.create += t.elapsed();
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
        ph.finish += t.elapsed();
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
    println!(
        "  recording to {}, writer {:?} (TAMP_RECORD_WRITER; the runs inherit it)",
        file.display(),
        tamp::record::WriterMode::from_env()?
    );

    let cfg = EngineConfig::default();
    let set = ScenarioSet::default();

    // The fixed cost of a recording: create, run info, tick 0, finish.
    let sc = Arc::new(TrafficScenario::new(
        set.get("stopped-car").cloned().map_err(BadInput)?,
    ));
    let batch = WorldBatch::new(&cfg, sc, 1, 3, AutoReset::Disabled)?;
    let one = || -> anyhow::Result<()> {
        let mut rec = Recorder::create(&file, &batch)?;
        rec.record_info(&[("command", "bench record")])?;
        rec.record_tick(&batch, 0, None, None)?;
        Ok(rec.finish()?)
    };
    one()?;
    let mut fixed = Vec::with_capacity(args.repeats);
    for _ in 0..args.repeats {
        let t = Instant::now();
        one()?;
        fixed.push(ms(t.elapsed()));
    }
    let cpu_fixed = cpu_per_call(false, args.repeats, one)?;
    println!(
        "  a one-tick recording (create, run info, tick 0, finish): median wall {:.3} ms{}",
        median(&mut fixed),
        cpu_fixed.map_or(String::new(), |c| format!(", CPU (all threads, mean) {c:.3} ms"))
    );

    let mut worst: f64 = 0.0;
    let mut rows = Vec::new();
    for (scenario, seed) in EPISODES {
        let sc = Arc::new(TrafficScenario::new(
            set.get(scenario).cloned().map_err(BadInput)?,
        ));
        // Part 2 first: it also tells the episode's length.
        let (mut plain, mut recorded) = (Vec::new(), Vec::new());
        let (mut create, mut per_tick, mut finish) = (Vec::new(), Vec::new(), Vec::new());
        let mut ticks = 0;
        let mut threaded = 0;
        episode(&cfg, &sc, seed, None)?; // warm-up
        episode(&cfg, &sc, seed, Some(&file))?;
        for _ in 0..args.repeats {
            plain.push(ms(episode(&cfg, &sc, seed, None)?.total));
            let ph = episode(&cfg, &sc, seed, Some(&file))?;
            recorded.push(ms(ph.total));
            create.push(ms(ph.create));
            per_tick.push(ms(ph.ticks) * 1e3 / f64::from(ph.n_ticks.max(1)));
            finish.push(ms(ph.finish));
            ticks = ph.n_ticks;
            threaded += usize::from(ph.threaded);
        }
        let cpu_plain = cpu_per_call(false, args.repeats, || episode(&cfg, &sc, seed, None).map(drop))?;
        let cpu_recorded = cpu_per_call(false, args.repeats, || {
            episode(&cfg, &sc, seed, Some(&file)).map(drop)
        })?;
        let (plain, recorded) = (median(&mut plain), median(&mut recorded));
        let (create, per_tick, finish) = (median(&mut create), median(&mut per_tick), median(&mut finish));

        // Part 1: whole runs, alternated, after one warm-up pair.
        whole_run(&exe, scenario, seed, args.threads, None)?;
        whole_run(&exe, scenario, seed, args.threads, Some(&file))?;
        let (mut without, mut with) = (Vec::new(), Vec::new());
        let (mut cpu_without, mut cpu_with) = (Vec::new(), Vec::new());
        for _ in 0..args.runs {
            let c = cpu_s(true);
            without.push(whole_run(&exe, scenario, seed, args.threads, None)?);
            let d = cpu_s(true);
            with.push(whole_run(&exe, scenario, seed, args.threads, Some(&file))?);
            let e = cpu_s(true);
            if let (Some(c), Some(d), Some(e)) = (c, d, e) {
                cpu_without.push((d - c) * 1e3);
                cpu_with.push((e - d) * 1e3);
            }
        }
        let cpu_median = |v: &mut Vec<f64>| (!v.is_empty()).then(|| median(v));
        let (cpu_without, cpu_with) = (cpu_median(&mut cpu_without), cpu_median(&mut cpu_with));
        let (without, with) = (median(&mut without), median(&mut with));
        let ratio = with / without;
        worst = worst.max(ratio);
        println!("  {scenario} seed {seed} ({ticks} ticks recorded):");
        println!(
            "    tamp sim, whole run: median wall unrecorded {without:.2} ms, recorded {with:.2} ms, ratio {ratio:.2}{}",
            cpu_text("median", cpu_without, cpu_with)
        );
        println!(
            "    in process: median wall episode unrecorded {plain:.3} ms, recorded {recorded:.3} ms, ratio {:.2}{}",
            recorded / plain,
            cpu_text("mean", cpu_plain, cpu_recorded)
        );
        println!(
            "    recorder on the calling thread (median): create + run info {create:.3} ms, \
             per tick {per_tick:.2} us, finish (waits for the writer thread) {finish:.3} ms; \
             a writer thread in {threaded} of {} recordings",
            args.repeats
        );
        let cpu_ratio = cpu_without
            .zip(cpu_with)
            .and_then(|(a, b)| (a > 0.0).then(|| b / a));
        rows.push((scenario, ratio, cpu_ratio));
    }
    let _ = std::fs::remove_file(&file);
    let cpu: Vec<String> = rows
        .iter()
        .filter_map(|(s, _, c)| c.map(|c| format!("{s} {c:.2}")))
        .collect();
    if !cpu.is_empty() {
        println!(
            "  CPU-time ratios of whole runs (the wall ratio when the other cores are busy): {}",
            cpu.join(", ")
        );
    }
    let names: Vec<String> = rows.iter().map(|(s, r, _)| format!("{s} {r:.2}")).collect();
    println!(
        "  ratios of whole runs: {}; headline = the largest",
        names.join(", ")
    );
    println!("record_overhead_ratio: {worst:.2}");
    Ok(())
}
