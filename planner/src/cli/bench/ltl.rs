//! `tamp bench ltl`: batched LTL monitor steps, the paper's three formulas bound to the
//! world's predicate bits, over synthetic but consistent predicate masks.
//!
//! Worlds are split into chunks (one rayon task each); a task runs every tick for its
//! chunk, each tick one `BoundMonitor::step_batch` per formula. Last line:
//! `formula_steps_per_s: N` (worlds x formulas x ticks / wall seconds).

use std::time::Instant;

use anyhow::Context;
use clap::Args;
use rayon::prelude::*;
use tamp_engine::ltl::BoundMonitor;
use tamp_engine::predicates::Predicate;

use crate::cli::BadInput;

/// SPEC section 5: the two global rules and the Wait option's rule.
pub const PAPER_FORMULAS: [&str; 3] = [
    "G (in_stop_region -> (in_stop_region U has_stopped_in_stop_region))",
    "G ((in_intersection -> intersection_is_clear) & (!in_intersection U higher_priority))",
    "G (has_stopped_in_stop_region -> (in_stop_region | in_intersection))",
];

#[derive(Args, Debug)]
pub struct LtlBenchArgs {
    /// Worlds stepped in parallel.
    #[arg(long, default_value_t = 4096)]
    worlds: usize,
    /// Ticks per world.
    #[arg(long, default_value_t = 100_000)]
    ticks: usize,
    /// Distinct mask rows (ticks cycle through them).
    #[arg(long, default_value_t = 64)]
    mask_rows: usize,
    /// Worlds per rayon task.
    #[arg(long, default_value_t = 512)]
    chunk: usize,
    /// Rayon threads (0: rayon's default, one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Seed of the synthetic masks.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn run(args: LtlBenchArgs) -> anyhow::Result<()> {
    if args.worlds == 0 || args.ticks == 0 || args.mask_rows == 0 || args.chunk == 0 {
        return Err(BadInput("--worlds, --ticks, --mask-rows and --chunk must be positive".into()).into());
    }
    let monitors = PAPER_FORMULAS
        .iter()
        .map(|f| BoundMonitor::compile(f).with_context(|| format!("compiling {f}")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let masks = synthetic_masks(args.worlds, args.mask_rows, args.seed);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .context("rayon pool")?;

    println!(
        "ltl bench: {} worlds x {} formulas x {} ticks",
        args.worlds,
        monitors.len(),
        args.ticks
    );
    for m in &monitors {
        println!("  formula ({} states): {}", m.num_states(), m.source());
    }
    println!(
        "  threads: {}, chunk: {} worlds, mask rows: {}",
        pool.current_num_threads(),
        args.chunk,
        args.mask_rows
    );

    // states[f][w], split into per-chunk slices [chunk][f].
    let mut states: Vec<Vec<u8>> = monitors.iter().map(|m| vec![m.initial(); args.worlds]).collect();
    let start = Instant::now();
    pool.install(|| {
        let mut chunks: Vec<Vec<&mut [u8]>> = Vec::new();
        for per_formula in states.iter_mut() {
            for (c, part) in per_formula.chunks_mut(args.chunk).enumerate() {
                if chunks.len() <= c {
                    chunks.push(Vec::new());
                }
                chunks[c].push(part);
            }
        }
        chunks.into_par_iter().enumerate().for_each(|(c, mut parts)| {
            let lo = c * args.chunk;
            for t in 0..args.ticks {
                let row = &masks[(t % args.mask_rows) * args.worlds..][lo..lo + parts[0].len()];
                for (m, s) in monitors.iter().zip(parts.iter_mut()) {
                    m.step_batch(s, row);
                }
            }
        });
    });
    let secs = start.elapsed().as_secs_f64();
    let steps = (args.worlds * monitors.len() * args.ticks) as f64;
    let rejected: Vec<usize> = states
        .iter()
        .zip(&monitors)
        .map(|(s, m)| s.iter().filter(|&&x| m.is_reject(x)).count())
        .collect();
    println!("  wall: {secs:.3} s, worlds rejected per formula: {rejected:?}");
    println!("formula_steps_per_s: {:.0}", steps / secs);
    Ok(())
}

/// `rows x worlds` masks (row-major) from a per-world approach/stop/cross episode, so the
/// predicates are mutually consistent (sticky bits stay set, `not_in_stop_region` is the
/// negation, priority holds while crossing) and the monitors see all their letters.
fn synthetic_masks(worlds: usize, rows: usize, seed: u64) -> Vec<u32> {
    use Predicate::*;
    let mut rng = seed ^ 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut out = vec![0u32; rows * worlds];
    for w in 0..worlds {
        // Phase boundaries (ticks) of this world's episode, then it repeats.
        let enter = (next() % 8) as usize;
        let stop = enter + (next() % 6) as usize;
        let cross = stop + 1 + (next() % 6) as usize;
        let leave = cross + 2 + (next() % 6) as usize;
        let careless = next() % 8 == 0; // leaves early or crosses without priority
        for r in 0..rows {
            let t = r % (leave + 4);
            let in_stop = t >= enter && t < cross;
            let stopped = t >= stop && !(careless && t < cross);
            let in_int = t >= cross && t < leave;
            let mut m = 0u32;
            let mut set = |p: Predicate, on: bool| {
                if on {
                    m |= p.bit();
                }
            };
            set(InStopRegion, in_stop);
            set(NotInStopRegion, !in_stop);
            set(HasEnteredStopRegion, t >= enter);
            set(HasStoppedInStopRegion, stopped);
            set(InIntersection, in_int);
            set(OverSpeedLimit, next() % 20 == 0);
            set(OnRoute, next() % 50 != 0);
            set(IntersectionIsClear, next() % 4 != 0 || !in_int);
            set(
                HigherPriority,
                (t > stop && t < leave && !careless) || next() % 10 == 0,
            );
            set(InInitialLane, next() % 2 == 0);
            set(InTargetLane, next() % 3 == 0);
            out[r * worlds + w] = m;
        }
    }
    out
}
