//! The `tamp` command line. Each subcommand lives in its own file and owns its arguments.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bench;
pub mod choice;
mod eval;
mod export;
mod ltl;
pub mod plan;
mod plot;
mod progress;
mod render;
mod signals;
mod sim;
mod train;
mod world_args;

#[derive(Parser, Debug)]
#[command(
    name = "tamp",
    version,
    about = "Task and motion planning with learned options, LTL rules and tree search"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Drive worlds with the manual ego policy and print each world's outcome.
    Sim(sim::SimArgs),
    /// Pictures from a recording: the episode top-down, or a planning step's search tree.
    Render(render::RenderArgs),
    /// Plots: training curves from a run's CSV files.
    Plot(plot::PlotArgs),
    /// Drive one episode with MCTS over options, replanning every second.
    Plan(plan::PlanArgs),
    /// Table 1: every row of the paper on both test environments (sharded: `--shard I/N`, `eval merge`).
    Eval(eval::EvalArgs),
    /// LTL formulas: verdicts over a trace, HOA export, formula checks.
    Ltl(ltl::LtlArgs),
    /// Export a training checkpoint to safetensors (PyTorch layout) with metadata.
    Export(export::ExportArgs),
    /// Training: learned options, the high-level DQN, end-to-end baselines; their evaluation.
    Train(train::TrainArgs),
    /// Benchmarks; each prints its headline figure as its last line (`name: value`).
    Bench(bench::BenchArgs),
}

/// Exit codes: 0 success, 1 runtime failure, 2 bad input (arguments, configs, formulas, files),
/// 130 / 143 / 129 stopped by SIGINT / SIGTERM / SIGHUP after finishing what it wrote.
pub fn main() -> ExitCode {
    // A closed pipe (`tamp sim ... | head`) ends the process quietly, as it does any Unix
    // filter, instead of a panic at the next print.
    #[cfg(unix)]
    // SAFETY: called first thing on the main thread, before any other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap prints help/version to stdout with exit 0, usage errors to stderr with exit 2.
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    let result = match cli.command {
        Command::Sim(args) => sim::run(args),
        Command::Render(args) => render::run(args),
        Command::Plot(args) => plot::run(args),
        Command::Plan(args) => plan::run(args),
        Command::Ltl(args) => ltl::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Train(args) => train::run(args),
        Command::Export(args) => export::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(exit_code_of(&e))
        }
    }
}

/// Errors caused by the user's input exit with 2, interrupted runs with 128 + the signal's
/// number; everything else with 1.
pub use tamp::setup::BadInput;

fn exit_code_of(e: &anyhow::Error) -> u8 {
    if e.chain().any(|c| c.is::<tamp::setup::Interrupted>()) {
        signals::interrupted_exit_code()
    } else if e.chain().any(|c| c.is::<BadInput>()) {
        2
    } else {
        1
    }
}
