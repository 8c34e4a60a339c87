//! `tamp bench sim`: world-steps per second of the batched world, manual ego, 5 other
//! vehicles per world, everything included (policies, dynamics, predicates, collisions,
//! reward, LTL monitors, features, auto-reset).

use std::time::Instant;

use clap::Args;
use tamp_engine::{AutoReset, ScenarioConfig, TrafficScenario, WorldBatch};

use crate::cli::BadInput;
use crate::cli::world_args::{WorldArgs, with_threads};

#[derive(Args, Debug)]
pub struct SimBenchArgs {
    /// Worlds in the batch.
    #[arg(long, default_value_t = 4096)]
    pub worlds: usize,
    /// Ticks per measured run.
    #[arg(long, default_value_t = 600)]
    pub steps: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Measured runs; the best is reported (the machines are noisy).
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Step with one fork-join per tick (`WorldBatch::step`) instead of in-worker rollouts.
    #[arg(long)]
    pub per_tick: bool,
    /// Turn the LTL rules off (to measure what the monitors cost).
    #[arg(long)]
    pub no_rules: bool,
    /// Also measure the scaling: one thread in this process, and two independent one-thread
    /// processes side by side (this machine's two-core ceiling), against `--threads`.
    #[arg(long)]
    pub scaling: bool,
    /// With `--scaling`: paired rounds, each one run in this process followed at once by one
    /// run of both children together (kept waiting between rounds), so that each round's
    /// ratio compares measurements a fraction of a second apart and the machine's drift over
    /// the measurement cancels; their median is printed.
    #[arg(long, default_value_t = 10)]
    pub rounds: usize,
    /// Serve timed runs on request, one per `run` line on stdin (a `--scaling` child).
    #[arg(long, hide = true)]
    pub serve: bool,
    /// Print each timed run's wall-clock span (`run_ns: START END`, ns since the Unix epoch):
    /// how `--scaling` keeps only the child runs that overlapped the other child's.
    #[arg(long, hide = true)]
    pub run_spans: bool,
    #[command(flatten)]
    pub world: WorldArgs,
}

/// The world's own speed on this machine, now: ns per world-step of `tamp bench sim --threads
/// 1` (its scenario, manual ego, 4,096 worlds, best of 3 runs of 200 steps; about 0.6 s).
/// `search_efficiency` and `eval_efficiency` divide by it, measured in the same process.
pub fn ns_per_world_step(world: &WorldArgs) -> anyhow::Result<f64> {
    ns_per_world_step_of(world, 4096, 200)
}

/// [`ns_per_world_step`] for a batch of `worlds` stepped `steps` ticks per run: with one world,
/// what a tick costs a one-world search (one live lane of a chunk).
pub fn ns_per_world_step_of(world: &WorldArgs, worlds: usize, steps: usize) -> anyhow::Result<f64> {
    let cfg = world.engine()?;
    let generator = bench_generator(world)?;
    with_threads(Some(1), || -> anyhow::Result<f64> {
        let mut batch = WorldBatch::new(&cfg, generator, worlds, 1, AutoReset::SameStep)?;
        batch.rollout_manual(50);
        let mut best = f64::INFINITY;
        for _ in 0..3 {
            let t = Instant::now();
            batch.rollout_manual(steps);
            best = best.min(t.elapsed().as_secs_f64());
        }
        Ok(best * 1e9 / (worlds * steps) as f64)
    })?
}

/// The bench's worlds: the no-stopped-car scenario with exactly 5 other vehicles.
fn bench_generator(world: &WorldArgs) -> anyhow::Result<std::sync::Arc<TrafficScenario>> {
    let scenario = ScenarioConfig {
        description: "bench: 5 other vehicles".into(),
        cars: [5, 5],
        ..world.scenario("no-stopped-car")?
    };
    Ok(std::sync::Arc::new(TrafficScenario::new(scenario)))
}

pub fn run(args: SimBenchArgs) -> anyhow::Result<()> {
    if args.worlds == 0 || args.steps == 0 || args.repeats == 0 || args.rounds == 0 {
        return Err(BadInput("--worlds, --steps, --repeats and --rounds must be at least 1".into()).into());
    }
    let mut cfg = args.world.engine()?;
    if args.no_rules {
        cfg.rules.global.clear();
    }
    if args.serve {
        return serve(&args, &cfg);
    }
    let threads = args.threads.unwrap_or_else(rayon::current_num_threads);
    let generator = bench_generator(&args.world)?;
    println!(
        "bench sim: worlds {} steps {} threads {} repeats {}",
        args.worlds, args.steps, threads, args.repeats
    );
    println!(
        "  ego manual, 5 other vehicles, rules {}, mode {}, auto-reset same-step",
        cfg.rules.global.len(),
        if args.per_tick {
            "per-tick fork-join"
        } else {
            "in-worker rollout"
        }
    );
    let before = CpuTicks::now();
    let runs = timed_runs(&args, &cfg, &generator, threads)?;
    let best = runs.best;
    let steal = steal_pct(before, CpuTicks::now());
    let world_steps = (args.worlds * args.steps) as f64;
    let rate = world_steps / best;
    println!(
        "  best run {:.3} s; {:.1} ns per world-step per core",
        best,
        best * 1e9 * threads as f64 / world_steps
    );
    if args.scaling {
        scaling(&args, &cfg, &generator, threads, runs, steal)?;
    }
    println!("world_steps_per_s: {rate:.0}");
    Ok(())
}

/// `--repeats` timed runs: the best and the sum of their times, seconds.
#[derive(Clone, Copy, Debug)]
struct Runs {
    best: f64,
    total: f64,
    n: usize,
}

/// `--repeats` timed runs on `threads` threads.
fn timed_runs(
    args: &SimBenchArgs,
    cfg: &tamp_engine::EngineConfig,
    generator: &std::sync::Arc<TrafficScenario>,
    threads: usize,
) -> anyhow::Result<Runs> {
    with_threads(Some(threads), || -> anyhow::Result<Runs> {
        let mut bench = Bench::new(args, cfg, generator)?;
        let mut runs = Runs {
            best: f64::INFINITY,
            total: 0.0,
            n: 0,
        };
        for _ in 0..args.repeats {
            let run = bench.run();
            runs.best = runs.best.min(run.secs);
            runs.total += run.secs;
            runs.n += 1;
            if args.run_spans {
                println!("run_ns: {} {}", run.start_ns, run.end_ns);
            }
        }
        Ok(runs)
    })?
}

/// Wall-clock now, ns since the Unix epoch: comparable across processes, unlike `Instant`.
fn unix_ns() -> u128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos())
}

/// One `--run-spans` child's timed runs, `(start_ns, end_ns)`.
fn parse_spans(text: &str) -> Vec<(u128, u128)> {
    text.lines()
        .filter_map(|l| l.strip_prefix("run_ns: "))
        .filter_map(|l| {
            let (a, b) = l.split_once(' ')?;
            Some((a.parse().ok()?, b.parse().ok()?))
        })
        .collect()
}

/// The shortest of `runs` (s) that lie inside `other`'s busy span, from its first run's start
/// to its last run's end: a run the other process was stepping worlds beside the whole time.
/// `None` if none did.
fn best_overlapped(runs: &[(u128, u128)], other: &[(u128, u128)]) -> Option<f64> {
    let busy_from = other.iter().map(|r| r.0).min()?;
    let busy_to = other.iter().map(|r| r.1).max()?;
    runs.iter()
        .filter(|r| r.0 >= busy_from && r.1 <= busy_to)
        .map(|r| (r.1 - r.0) as f64 * 1e-9)
        .min_by(f64::total_cmp)
}

/// The machine's CPU time, in clock ticks, from `/proc/stat`'s first line: `busy` (user,
/// nice, system, irq, softirq) and `steal`, time this virtual machine's CPUs wanted to run
/// while the host ran something else.
#[derive(Clone, Copy, Debug, PartialEq)]
struct CpuTicks {
    busy: u64,
    steal: u64,
}

impl CpuTicks {
    /// `None` where there is no `/proc/stat` (not Linux) or it does not parse.
    fn now() -> Option<CpuTicks> {
        let text = std::fs::read_to_string("/proc/stat").ok()?;
        CpuTicks::parse(text.lines().next()?)
    }

    /// `cpu  user nice system idle iowait irq softirq steal ...`.
    fn parse(line: &str) -> Option<CpuTicks> {
        let mut f = line.split_whitespace();
        if f.next()? != "cpu" {
            return None;
        }
        let v: Vec<u64> = f.take(8).map(str::parse).collect::<Result<_, _>>().ok()?;
        let [user, nice, system, _idle, _iowait, irq, softirq, steal] = v[..] else {
            return None;
        };
        Some(CpuTicks {
            busy: user + nice + system + irq + softirq,
            steal,
        })
    }
}

/// Stolen share of the CPU time wanted between two readings, % (`None` without readings or
/// ticks between them).
fn steal_pct(from: Option<CpuTicks>, to: Option<CpuTicks>) -> Option<f64> {
    let (a, b) = (from?, to?);
    let (busy, steal) = (b.busy.checked_sub(a.busy)?, b.steal.checked_sub(a.steal)?);
    (busy + steal > 0).then(|| 100.0 * steal as f64 / (busy + steal) as f64)
}

fn pct(p: Option<f64>) -> String {
    p.map_or("n/a".into(), |p| format!("{p:.1}%"))
}

/// `--scaling`: one thread here, then two `tamp bench sim --threads 1` children at once (the
/// same worlds and runs), against the `threads`-thread rate measured above (with the steal
/// share of its runs).
fn scaling(
    args: &SimBenchArgs,
    cfg: &tamp_engine::EngineConfig,
    generator: &std::sync::Arc<TrafficScenario>,
    threads: usize,
    runs: Runs,
    steal_threads: Option<f64>,
) -> anyhow::Result<()> {
    let world_steps = (args.worlds * args.steps) as f64;
    let rate = world_steps / runs.best;
    let before = CpuTicks::now();
    let one = world_steps / timed_runs(args, cfg, generator, 1)?.best;
    let steal_one = steal_pct(before, CpuTicks::now());
    let before = CpuTicks::now();
    let exe = std::env::current_exe()?;
    let mut child_args: Vec<String> = ["bench", "sim", "--threads", "1", "--run-spans"]
        .map(String::from)
        .to_vec();
    for (flag, v) in [
        ("--worlds", args.worlds),
        ("--steps", args.steps),
        ("--repeats", args.repeats),
    ] {
        child_args.extend([flag.to_string(), v.to_string()]);
    }
    if args.per_tick {
        child_args.push("--per-tick".into());
    }
    if args.no_rules {
        child_args.push("--no-rules".into());
    }
    for (flag, path) in [
        ("--engine-config", &args.world.engine_config),
        ("--scenarios", &args.world.scenarios),
    ] {
        if let Some(p) = path {
            child_args.extend([flag.to_string(), p.display().to_string()]);
        }
    }
    let (spans, best_whenever) = two_children(&exe, &child_args)?;
    // Each child's best run counts only if the other child was running beside it: a best-of
    // over runs that need not overlap lets a child's best be one it ran alone (while the other
    // was still setting up or had finished), which inflates the two-process ceiling.
    let mut together = 0.0;
    let mut overlapped = 0;
    for i in 0..2 {
        match best_overlapped(&spans[i], &spans[1 - i]) {
            Some(best) => {
                together += world_steps / best;
                overlapped += 1;
            }
            None => together += best_whenever[i],
        }
    }
    let steal_children = steal_pct(before, CpuTicks::now());
    let whenever: f64 = best_whenever.iter().sum();
    let ns = |rate: f64, cores: usize| 1e9 * cores as f64 / rate;
    println!(
        "  scaling ({} worlds, {} steps, best of {}):",
        args.worlds, args.steps, args.repeats
    );
    println!(
        "    1 thread:                  {:.3} M world-steps/s, {:.1} ns per world-step per core",
        one / 1e6,
        ns(one, 1)
    );
    println!(
        "    {threads} threads, this process:   {:.3} M world-steps/s, {:.1} ns per world-step per core ({:.2}x one thread)",
        rate / 1e6,
        ns(rate, threads),
        rate / one
    );
    println!(
        "    2 processes x 1 thread:    {:.3} M world-steps/s together ({:.2}x one thread; each child's best run beside the other's{}; the best runs whenever: {:.3} M)",
        together / 1e6,
        together / one,
        if overlapped == 2 {
            String::new()
        } else {
            format!(
                ", {} of 2 children had none, their best overall counted",
                2 - overlapped
            )
        },
        whenever / 1e6
    );
    println!(
        "    steal (the host's share of the CPU time this machine wanted, over each phase): 1 thread {}, {threads} threads {}, 2 processes {}",
        pct(steal_one),
        pct(steal_threads),
        pct(steal_children)
    );
    println!("    {threads} threads / 2 processes:   {:.3}", rate / together);
    // The best-of figures above are not like for like: the in-process best is the best of the
    // runs' combined rates, the two-process one the sum of each child's own best, and under
    // noise a sum of maxima exceeds the maximum of the sums. Means over every run (in-process)
    // and over the window where both children ran (two processes) compare the same thing.
    let mean_threads = world_steps * runs.n as f64 / runs.total;
    match window_rate(&spans[0], &spans[1], world_steps) {
        Some(mean_children) => println!(
            "    means (every run here; the two children over the span both ran): {:.3} M against {:.3} M world-steps/s, {threads} threads / 2 processes {:.3}",
            mean_threads / 1e6,
            mean_children / 1e6,
            mean_threads / mean_children
        ),
        None => println!("    means: the two children's runs never overlapped"),
    }
    paired_rounds(args, cfg, generator, threads, &exe, &child_args)?;
    Ok(())
}

/// One timed run: its wall-clock span (ns since the Unix epoch, comparable across processes)
/// and its duration (s, from the monotonic clock).
struct TimedRun {
    start_ns: u128,
    end_ns: u128,
    secs: f64,
}

/// A batch of `args.worlds` worlds, warmed up, stepped `args.steps` ticks per [`Bench::run`].
struct Bench {
    batch: WorldBatch,
    steps: usize,
    per_tick: bool,
}

impl Bench {
    fn new(
        args: &SimBenchArgs,
        cfg: &tamp_engine::EngineConfig,
        generator: &std::sync::Arc<TrafficScenario>,
    ) -> anyhow::Result<Bench> {
        let mut batch = WorldBatch::new(cfg, generator.clone(), args.worlds, 1, AutoReset::SameStep)?;
        batch.rollout_manual(50);
        Ok(Bench {
            batch,
            steps: args.steps,
            per_tick: args.per_tick,
        })
    }

    fn run(&mut self) -> TimedRun {
        let start_ns = unix_ns();
        let t = Instant::now();
        if self.per_tick {
            for _ in 0..self.steps {
                self.batch.step(None);
            }
        } else {
            self.batch.rollout_manual(self.steps);
        }
        let secs = t.elapsed().as_secs_f64();
        TimedRun {
            start_ns,
            end_ns: unix_ns(),
            secs,
        }
    }
}

/// `--serve`: one thread, the bench's batch, `ready` once warm, then one timed run per `run`
/// line on stdin, each answered with its `run_ns: START END`; ends at the end of stdin.
fn serve(args: &SimBenchArgs, cfg: &tamp_engine::EngineConfig) -> anyhow::Result<()> {
    use std::io::{BufRead, Write};
    let generator = bench_generator(&args.world)?;
    with_threads(Some(1), || -> anyhow::Result<()> {
        let mut bench = Bench::new(args, cfg, &generator)?;
        let mut out = std::io::stdout().lock();
        writeln!(out, "ready")?;
        out.flush()?;
        for line in std::io::stdin().lock().lines() {
            if line?.trim() == "run" {
                let run = bench.run();
                writeln!(out, "run_ns: {} {}", run.start_ns, run.end_ns)?;
                out.flush()?;
            }
        }
        Ok(())
    })?
}

/// `--rounds` paired rounds: a run on `threads` threads here, then one run of two `--serve`
/// children at once; each round's in-process rate over the two children's together (each
/// child's own rate, summed: their runs start within microseconds of each other), and the
/// median of those ratios.
fn paired_rounds(
    args: &SimBenchArgs,
    cfg: &tamp_engine::EngineConfig,
    generator: &std::sync::Arc<TrafficScenario>,
    threads: usize,
    exe: &std::path::Path,
    child_args: &[String],
) -> anyhow::Result<()> {
    use std::io::{BufRead, BufReader, Write};
    let world_steps = (args.worlds * args.steps) as f64;
    let mut serve_args: Vec<String> = child_args
        .iter()
        .filter(|a| *a != "--run-spans")
        .cloned()
        .collect();
    serve_args.push("--serve".into());
    let spawn = || {
        std::process::Command::new(exe)
            .args(&serve_args)
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
    };
    let mut children = [spawn()?, spawn()?];
    let mut pipes: Vec<Pipe> = Vec::new();
    for c in &mut children {
        let stdin = c
            .stdin
            .take()
            .ok_or_else(|| anyhow::anyhow!("a `--serve` child has no stdin"))?;
        let stdout = BufReader::new(
            c.stdout
                .take()
                .ok_or_else(|| anyhow::anyhow!("a `--serve` child has no stdout"))?,
        );
        pipes.push((stdin, stdout.lines()));
    }
    type Pipe = (
        std::process::ChildStdin,
        std::io::Lines<BufReader<std::process::ChildStdout>>,
    );
    fn next_line(pipe: &mut Pipe) -> anyhow::Result<String> {
        pipe.1
            .next()
            .ok_or_else(|| anyhow::anyhow!("a `--serve` child ended early"))?
            .map_err(Into::into)
    }
    for pipe in &mut pipes {
        let line = next_line(pipe)?;
        anyhow::ensure!(
            line == "ready",
            "a `--serve` child printed {line:?} instead of `ready`"
        );
    }
    let mut ratios = Vec::with_capacity(args.rounds);
    with_threads(Some(threads), || -> anyhow::Result<()> {
        let mut here = Bench::new(args, cfg, generator)?;
        for _ in 0..args.rounds {
            let rate_here = world_steps / here.run().secs;
            for (stdin, _) in &mut pipes {
                writeln!(stdin, "run")?;
                stdin.flush()?;
            }
            let mut together = 0.0;
            for pipe in &mut pipes {
                let spans = parse_spans(&next_line(pipe)?);
                let &[(a, b)] = &spans[..] else {
                    anyhow::bail!("a `--serve` child answered without its run's span");
                };
                together += world_steps / ((b - a) as f64 * 1e-9);
            }
            ratios.push(rate_here / together);
        }
        Ok(())
    })??;
    drop(pipes);
    for mut c in children {
        c.wait()?;
    }
    let listed: Vec<String> = ratios.iter().map(|r| format!("{r:.3}")).collect();
    println!(
        "    paired rounds ({threads} threads here, then the two children together, {} times): {threads} threads / 2 processes {}; median {:.3}",
        args.rounds,
        listed.join(", "),
        super::median(&mut ratios)
    );
    Ok(())
}

/// One child's timed runs, `(start_ns, end_ns)` each.
type Spans = Vec<(u128, u128)>;

/// Two `child_args` children of `exe` at once: each one's run spans and its printed rate.
fn two_children(exe: &std::path::Path, child_args: &[String]) -> anyhow::Result<(Vec<Spans>, Vec<f64>)> {
    let spawn = || {
        std::process::Command::new(exe)
            .args(child_args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
    };
    let children = [spawn()?, spawn()?];
    let mut spans = Vec::new();
    let mut rates = Vec::new();
    for c in children {
        let out = c.wait_with_output()?;
        let text = String::from_utf8_lossy(&out.stdout);
        let r: f64 = text
            .lines()
            .last()
            .and_then(|l| l.strip_prefix("world_steps_per_s: "))
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| anyhow::anyhow!("a `bench sim --threads 1` child printed no rate:\n{text}"))?;
        spans.push(parse_spans(&text));
        rates.push(r);
    }
    Ok((spans, rates))
}

/// Both children's combined world-steps per second over the span in which both were running
/// their timed runs (from the later first start to the earlier last end), each run counted
/// by the share of it inside that span (a run steps at an even rate). `None` where the spans
/// do not overlap.
fn window_rate(a: &[(u128, u128)], b: &[(u128, u128)], steps_per_run: f64) -> Option<f64> {
    let from = a.first()?.0.max(b.first()?.0);
    let to = a.last()?.1.min(b.last()?.1);
    if to <= from {
        return None;
    }
    let inside = |runs: &[(u128, u128)]| -> f64 {
        runs.iter()
            .filter(|r| r.1 > r.0)
            .map(|&(s, e)| {
                let overlap = e.min(to).saturating_sub(s.max(from));
                steps_per_run * overlap as f64 / (e - s) as f64
            })
            .sum()
    };
    Some((inside(a) + inside(b)) / ((to - from) as f64 * 1e-9))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_rate_counts_what_both_children_stepped_while_both_ran() {
        let s = 1_000_000_000u128;
        // Child a: runs of 1 s from 0 to 3 s; child b: runs of 2 s from 2 to 6 s. Both ran
        // from 2 to 3 s: a's last run (100 steps) and half of b's first (50).
        let a = [(0, s), (s, 2 * s), (2 * s, 3 * s)];
        let b = [(2 * s, 4 * s), (4 * s, 6 * s)];
        let r = window_rate(&a, &b, 100.0).unwrap();
        assert!((r - 150.0).abs() < 1e-9, "{r}");
        assert_eq!(window_rate(&b, &a, 100.0), Some(r));
        // Disjoint spans, or a child with no runs.
        assert_eq!(window_rate(&a, &[(4 * s, 5 * s)], 100.0), None);
        assert_eq!(window_rate(&a, &[], 100.0), None);
    }

    #[test]
    fn only_runs_beside_the_other_process_count() {
        // Three runs of 0.01, 0.05 and 0.08 s, starting at 90, 110 and 120 ns.
        let runs = [(90, 10_000_090), (110, 50_000_110), (120, 80_000_120)];
        let s = |ns: u128| ns as f64 * 1e-9;
        let busy = [(0, 100_000_000)];
        assert_eq!(best_overlapped(&runs, &busy), Some(s(10_000_000)));
        // The other child starts at 100 ns: the 0.01 s run began before it, so it is out.
        let late = [(100, 100_000_000)];
        assert_eq!(best_overlapped(&runs, &late), Some(s(50_000_000)));
        // The other child finished long before any run ended.
        let other = [(100, 200), (200, 300)];
        assert_eq!(best_overlapped(&runs, &other), None);
        assert_eq!(best_overlapped(&runs, &[]), None);
    }

    #[test]
    fn steal_is_the_stolen_share_of_the_wanted_cpu_time() {
        let a = CpuTicks::parse("cpu  100 5 20 900 3 1 4 10 0 0").unwrap();
        assert_eq!(a, CpuTicks { busy: 130, steal: 10 });
        let b = CpuTicks::parse("cpu  160 5 30 910 3 1 4 40 0 0").unwrap();
        // 70 busy ticks and 30 stolen between the readings.
        assert_eq!(steal_pct(Some(a), Some(b)), Some(30.0));
        assert_eq!(steal_pct(Some(a), Some(a)), None);
        assert_eq!(steal_pct(None, Some(b)), None);
        assert_eq!(CpuTicks::parse("cpu0 1 2 3 4 5 6 7 8"), None);
        assert_eq!(CpuTicks::parse("cpu  1 2 3"), None);
    }

    #[test]
    fn run_spans_parse_from_a_childs_output() {
        let text = "bench sim: ...\nrun_ns: 5 9\nnoise\nrun_ns: 10 20\nworld_steps_per_s: 1\n";
        assert_eq!(parse_spans(text), vec![(5, 9), (10, 20)]);
    }
}
