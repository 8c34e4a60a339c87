//! `tamp bench learn`: DDPG / DQN update throughput (one thread), and with `--check` the
//! textbook validation runs (DDPG on Pendulum-v1, double DQN on CartPole-v1).
//!
//! Last line: `ddpg_updates_per_s: N` (batch 32, 32 hidden units, the default `fast` engine).

use std::path::PathBuf;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use tamp_engine::features::FEATURES;
use tamp_learners::bench::{OBS_DIM, Rate, ddpg_updates_per_s, dqn_updates_per_s, mlp_inference_per_s};
use tamp_learners::textbook::{self, CheckResult};
use tamp_learners::{DdpgConfig, DqnConfig, Engine, Progress, TrainHook};

use crate::cli::BadInput;

#[derive(Args, Debug)]
pub struct LearnBenchArgs {
    /// Also train DDPG on Pendulum-v1 and DQN on CartPole-v1 and check the scores.
    #[arg(long)]
    check: bool,
    /// Seconds per throughput measurement.
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// Config of the Pendulum check.
    #[arg(long, default_value = "configs/learners/ddpg_pendulum.toml")]
    ddpg_config: PathBuf,
    /// Config of the CartPole check.
    #[arg(long, default_value = "configs/learners/dqn_cartpole.toml")]
    dqn_config: PathBuf,
    /// Environment steps of the Pendulum check.
    #[arg(long, default_value_t = 20_000)]
    ddpg_steps: u64,
    /// Environment steps of the CartPole check.
    #[arg(long, default_value_t = 50_000)]
    dqn_steps: u64,
    /// Evaluation episodes per check.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Seed of the checks.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Directory for the learning curves (`ddpg_pendulum.csv`, `dqn_cartpole.csv`).
    #[arg(long)]
    curves: Option<PathBuf>,
    /// Skip the burn-engine throughput figures.
    #[arg(long)]
    no_burn: bool,
}

/// Draws an indicatif bar (steps, steps/s, recent return) and keeps the curve rows.
struct Bar {
    bar: ProgressBar,
    rows: Vec<tamp_learners::CurveRow>,
}

impl Bar {
    fn new(name: &str, steps: u64) -> Self {
        let bar = ProgressBar::new(steps);
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} steps {per_sec} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_prefix(name.to_string());
        Self {
            bar,
            rows: Vec::new(),
        }
    }
}

impl TrainHook for Bar {
    fn on_step(&mut self, p: &Progress) {
        if p.step % 100 < 8 || p.step == p.target_step {
            self.bar.set_position(p.step);
            if let Some(r) = p.recent_return {
                self.bar.set_message(format!("return {r:.1}"));
            }
        }
    }
    fn on_log(&mut self, row: &tamp_learners::CurveRow) {
        self.rows.push(row.clone());
    }
}

fn report(r: &CheckResult) {
    println!(
        "{}: mean return {:.1} +/- {:.1} over {} episodes after {} steps ({} updates, {:.1} s): {} (threshold {})",
        r.name,
        r.mean_return,
        r.std_return,
        r.episodes,
        r.train_steps,
        r.updates,
        r.train_seconds,
        if r.passed { "PASS" } else { "FAIL" },
        r.threshold
    );
}

pub fn run(args: LearnBenchArgs) -> anyhow::Result<()> {
    let bad = |e: tamp_learners::Error| anyhow::Error::new(BadInput(e.to_string()));
    let mut failed = Vec::new();
    if args.check {
        let dcfg = DdpgConfig::from_toml_file(&args.ddpg_config).map_err(bad)?;
        let qcfg = DqnConfig::from_toml_file(&args.dqn_config).map_err(bad)?;
        if let Some(dir) = &args.curves {
            std::fs::create_dir_all(dir)?;
        }
        let mut bar = Bar::new("ddpg pendulum", args.ddpg_steps);
        let r = textbook::ddpg_pendulum(&dcfg, args.ddpg_steps, args.episodes, args.seed, -200.0, &mut bar)?;
        bar.bar.finish_and_clear();
        report(&r);
        if let Some(dir) = &args.curves {
            tamp_learners::write_curve_csv(&bar.rows, &dir.join("ddpg_pendulum.csv"))?;
        }
        if !r.passed {
            failed.push(r.name);
        }
        let mut bar = Bar::new("dqn cartpole", args.dqn_steps);
        let r = textbook::dqn_cartpole(&qcfg, args.dqn_steps, args.episodes, args.seed, 475.0, &mut bar)?;
        bar.bar.finish_and_clear();
        report(&r);
        if let Some(dir) = &args.curves {
            tamp_learners::write_curve_csv(&bar.rows, &dir.join("dqn_cartpole.csv"))?;
        }
        if !r.passed {
            failed.push(r.name);
        }
    }
    let s = args.seconds;
    let fmt = |r: Rate| match r.cpu {
        Some(c) => format!("{:.0} (per on-CPU second: {c:.0})", r.wall),
        None => format!("{:.0}", r.wall),
    };
    let (single, batched) = mlp_inference_per_s(&[10, 32, 2], s.min(1.0));
    println!(
        "mlp_forward_us (10-32-2): single {:.3}, batched(256) {:.3} per sample",
        1e6 / single.wall,
        1e6 / batched.wall
    );
    if !args.no_burn {
        let b32 = ddpg_updates_per_s(Engine::Burn, 32, OBS_DIM, &[32], s);
        println!("burn ddpg_updates_per_s batch 32: {}", fmt(b32));
        let b256 = ddpg_updates_per_s(Engine::Burn, 256, OBS_DIM, &[32], s);
        println!("burn ddpg_updates_per_s batch 256: {}", fmt(b256));
        let q = dqn_updates_per_s(Engine::Burn, 32, OBS_DIM, &[32], s);
        println!("burn dqn_updates_per_s batch 32: {}", fmt(q));
    }
    let q = dqn_updates_per_s(Engine::Fast, 32, OBS_DIM, &[32], s);
    println!("dqn_updates_per_s batch 32: {}", fmt(q));
    // The driving task's shapes (`tamp train`): 96 features, batch 32; options and the high
    // level have 32 hidden units, the end-to-end baselines 32 and 256.
    let q = dqn_updates_per_s(Engine::Fast, 32, FEATURES, &[32], s);
    println!("dqn_updates_per_s task (obs {FEATURES}, 32 hidden): {}", fmt(q));
    for h in [32, 256] {
        let d = ddpg_updates_per_s(Engine::Fast, 32, FEATURES, &[h], s);
        println!("ddpg_updates_per_s task (obs {FEATURES}, {h} hidden): {}", fmt(d));
    }
    let d256 = ddpg_updates_per_s(Engine::Fast, 256, OBS_DIM, &[32], s);
    println!("ddpg_updates_per_s batch 256: {}", fmt(d256));
    let headline = ddpg_updates_per_s(Engine::Fast, 32, OBS_DIM, &[32], s);
    println!("ddpg_updates_per_s batch 32: {}", fmt(headline));
    // The headline is the wall-clock rate (conservative on a loaded machine).
    println!("ddpg_updates_per_s: {:.0}", headline.wall);
    if !failed.is_empty() {
        anyhow::bail!("textbook checks failed: {}", failed.join(", "));
    }
    Ok(())
}
