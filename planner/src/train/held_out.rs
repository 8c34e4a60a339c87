//! Policies judged on held-out worlds (`EVAL_SEED`, never used for training): each option on
//! its own generator's worlds, each high level greedily (and Uniform) on the full task.

use std::path::Path;
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use tamp_engine::FEATURES;
use tamp_engine::config::EngineConfig;
use tamp_learners::Mlp;

use super::env::OptionEnv;
use super::{EVAL_SEED, HIGH_LEVEL_SETS, full_task_generator, high_level_set, high_level_stem};
use crate::mcts::road::allowed_options;
use crate::options::learned::{load_policy, policy_path, specs};
use crate::options::training::{Control, OptionSpec, Outcome};
use crate::options::{EgoObs, MAX_OPTIONS, OptionSet, reached_goal};
use tamp_engine::WorldBatch;
use tamp_engine::rng::Rng;

/// Success / violation / collision / other counts over held-out worlds.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Rates {
    pub worlds: usize,
    pub success: usize,
    pub violation: usize,
    pub collision: usize,
    pub other: usize,
    pub mean_return: f64,
    /// Lane keeping of an option (None for the high levels): the ego's distance from the
    /// nearest lane centre (the reward's e_y), m, averaged over every tick of every episode,
    /// and each episode's largest, averaged over the episodes.
    #[serde(default)]
    pub lane_offset_mean_m: Option<f64>,
    #[serde(default)]
    pub lane_offset_max_m: Option<f64>,
    /// Episodes in which the ego stood (v <= the engine's `stop_speed`) with its wheel turned
    /// at least `WOUND_STEER` of `psi_max`: a standing car's steering moves nothing, so an
    /// actor may turn it to the stop, and the next option then starts swerving.
    #[serde(default)]
    pub wound: usize,
}

/// The share of `psi_max` at or above which a standing ego's steering counts as wound.
pub const WOUND_STEER: f32 = 0.8;

/// Whether world `w`'s ego stands with its wheel wound (`Rates::wound`).
fn wound_now(batch: &WorldBatch, w: usize) -> bool {
    let v = &batch.config().vehicle;
    batch
        .vehicle(w, 0)
        .is_some_and(|e| e.v <= v.stop_speed && e.psi.abs() >= WOUND_STEER * v.psi_max)
}

impl Rates {
    fn add(&mut self, o: Outcome, ret: f64) {
        self.worlds += 1;
        self.mean_return += ret;
        match o {
            Outcome::Success => self.success += 1,
            Outcome::Violation => self.violation += 1,
            Outcome::Collision => self.collision += 1,
            Outcome::Other => self.other += 1,
        }
    }
    fn finish(&mut self) {
        if self.worlds > 0 {
            self.mean_return /= self.worlds as f64;
        }
    }
    pub fn pct(&self, k: usize) -> f64 {
        100.0 * k as f64 / self.worlds.max(1) as f64
    }
}

/// Each of `n` held-out worlds of the spec's generator, first episode, under `actor`.
pub fn eval_option(
    engine: &EngineConfig,
    spec: Arc<dyn OptionSpec>,
    actor: &Mlp,
    n: usize,
) -> anyhow::Result<Rates> {
    let mut env = OptionEnv::new(engine, spec, n, EVAL_SEED)?;
    let mut out = tamp_learners::StepOut::new(n, FEATURES);
    let mut obs = env.batch().features().to_vec();
    let mut act = vec![0.0f32; 2 * n];
    let mut ret = vec![0.0f64; n];
    let mut rates = Rates::default();
    let mut recorded = vec![false; n];
    let limit = engine.time.max_time / engine.time.dt + 10.0;
    // The feature `e_y_lane` (the offset from the nearest lane centre over half a lane width)
    // at each tick's end, before a finished world is reset.
    let k = tamp_engine::features::names()
        .iter()
        .position(|f| f == "e_y_lane")
        .expect("the ego features include e_y_lane");
    let offset_m = |row: &[f32]| f64::from(row[k].abs() * 0.5 * engine.road.lane_width);
    let (mut offset_sum, mut offset_ticks, mut max_sum) = (0.0f64, 0u64, 0.0f64);
    let mut episode_max = vec![0.0f64; n];
    let mut wound = vec![false; n];
    for _ in 0..(limit as usize) {
        actor.forward_batch(&obs, n, &mut act);
        tamp_learners::VecEnv::step(&mut env, tamp_learners::Actions::Continuous(&act), &mut out);
        for w in 0..n {
            if recorded[w] {
                continue;
            }
            // A world that finished this step holds its next episode already: its last
            // tick is not read (a wheel wound while standing stays wound for many ticks).
            if env.finished[w] == 0 && wound_now(env.batch(), w) {
                wound[w] = true;
            }
            ret[w] += out.reward[w] as f64;
            let e = offset_m(&out.final_obs[w * FEATURES..(w + 1) * FEATURES]);
            offset_sum += e;
            offset_ticks += 1;
            episode_max[w] = episode_max[w].max(e);
            if env.finished[w] > 0 {
                recorded[w] = true;
                max_sum += episode_max[w];
                rates.add(env.last_outcome[w].unwrap_or(Outcome::Other), ret[w]);
                rates.wound += usize::from(wound[w]);
            }
        }
        std::mem::swap(&mut obs, &mut out.obs);
        if recorded.iter().all(|r| *r) {
            break;
        }
    }
    rates.finish();
    rates.lane_offset_mean_m = Some(offset_sum / offset_ticks.max(1) as f64);
    rates.lane_offset_max_m = Some(max_sum / rates.worlds.max(1) as f64);
    Ok(rates)
}

/// How the high level picks the next option when driving without search.
pub enum HighPolicy<'a> {
    /// argmax of the Q-function over the allowed options.
    Greedy(&'a Mlp),
    /// Uniformly among the allowed options.
    Uniform,
}

/// `n` held-out full-task worlds driven by options chosen by `policy`, each option running
/// `option_ticks` ticks or to its goal (one world batch; every world has its own option clock).
pub fn eval_high_level(
    engine: &EngineConfig,
    set: &OptionSet,
    policy: HighPolicy,
    option_ticks: u32,
    n: usize,
) -> anyhow::Result<Rates> {
    let mut batch = WorldBatch::new(
        engine,
        full_task_generator(),
        n,
        EVAL_SEED,
        tamp_engine::AutoReset::Disabled,
    )?;
    let formulas = set.register(&mut batch)?;
    let mut current = vec![0usize; n];
    let mut left = vec![0u32; n];
    let mut done = vec![false; n];
    let mut ret = vec![0.0f64; n];
    let mut controls = vec![[0.0f32; 2]; n];
    let mut rng = Rng::new(EVAL_SEED ^ 0x5EED);
    let mut q = [0.0f32; MAX_OPTIONS];
    let mut rates = Rates::default();
    let mut wound = vec![false; n];
    let limit = (engine.time.max_time / engine.time.dt) as usize + 2;
    for _ in 0..limit {
        for w in 0..n {
            if done[w] {
                continue;
            }
            if left[w] == 0 {
                let allowed = allowed_options(set, &batch, w);
                let allowed = if allowed == 0 { 1 << set.default } else { allowed };
                let o = match &policy {
                    HighPolicy::Greedy(mlp) => {
                        mlp.forward(
                            &batch.features()[w * FEATURES..(w + 1) * FEATURES],
                            &mut q[..set.len()],
                        );
                        (0..set.len()).filter(|o| allowed & (1 << o) != 0).fold(
                            None,
                            |b: Option<usize>, o| match b {
                                Some(b) if q[b] >= q[o] => Some(b),
                                _ => Some(o),
                            },
                        )
                    }
                    HighPolicy::Uniform => {
                        let k = rng.below(allowed.count_ones());
                        (0..set.len()).filter(|o| allowed & (1 << o) != 0).nth(k as usize)
                    }
                }
                .unwrap_or(set.default);
                current[w] = o;
                left[w] = option_ticks;
                batch.begin_option(w, formulas[o]);
            }
            controls[w] = set.options[current[w]].act(&EgoObs::of(&batch, w));
        }
        batch.step(Some(&controls));
        for w in 0..n {
            if done[w] {
                continue;
            }
            ret[w] += batch.rewards()[w] as f64;
            wound[w] |= wound_now(&batch, w);
            if batch.terminated()[w] || batch.truncated()[w] {
                done[w] = true;
                rates.wound += usize::from(wound[w]);
                let o = match batch.reasons()[w] {
                    tamp_engine::Reason::Goal => Outcome::Success,
                    tamp_engine::Reason::Violation => Outcome::Violation,
                    tamp_engine::Reason::Collision => Outcome::Collision,
                    _ => Outcome::Other,
                };
                rates.add(o, ret[w]);
                continue;
            }
            left[w] -= 1;
            if reached_goal(set.options[current[w]].as_ref(), &batch, w) {
                left[w] = 0;
            }
        }
        if done.iter().all(|d| *d) {
            break;
        }
    }
    for w in 0..n {
        if !done[w] {
            rates.add(Outcome::Other, ret[w]);
            rates.wound += usize::from(wound[w]);
        }
    }
    rates.finish();
    Ok(rates)
}

/// Greedy and Uniform rows (`tamp train eval`) for each high level found in `dir`: over the
/// learned options (`high_level`) and over the Simple set (`high_level_simple`).
pub fn eval_high_levels(
    engine: &EngineConfig,
    dir: &Path,
    option_ticks: u32,
    n: usize,
) -> anyhow::Result<Vec<(String, Rates)>> {
    let mut rows = Vec::new();
    for which in HIGH_LEVEL_SETS {
        let qpath = policy_path(dir, high_level_stem(which));
        if !qpath.is_file() {
            continue;
        }
        let (set, _) = high_level_set(which, dir)?;
        let q = load_policy(&qpath, set.len())?;
        let label = if which == "learned" {
            "HighLevel".to_string()
        } else {
            format!("HighLevel {which}")
        };
        rows.push((
            format!("{label} greedy"),
            eval_high_level(engine, &set, HighPolicy::Greedy(&q), option_ticks, n)?,
        ));
        rows.push((
            format!("{label} uniform"),
            eval_high_level(engine, &set, HighPolicy::Uniform, option_ticks, n)?,
        ));
    }
    Ok(rows)
}

/// Evaluates every option policy in `dir` on `n` held-out worlds of its own generator: the
/// pure options (all eight required), then those of the residual ablation if present.
pub fn eval_options(engine: &EngineConfig, dir: &Path, n: usize) -> anyhow::Result<Vec<(String, Rates)>> {
    let mut rows = Vec::new();
    for control in [Control::Pure, Control::Residual] {
        for spec in specs(control) {
            let path = policy_path(dir, &control.stem(spec.name()));
            if control == Control::Residual && !path.is_file() {
                continue;
            }
            let actor = load_policy(&path, 2)?;
            let name = match control {
                Control::Pure => spec.name().to_string(),
                _ => format!("{} {}", spec.name(), control.name()),
            };
            rows.push((name, eval_option(engine, spec, &actor, n)?));
        }
    }
    Ok(rows)
}

/// A table of rates, one row per policy.
pub fn rates_table(rows: &[(String, Rates)]) -> String {
    let mut s = format!(
        "{:<26} {:>6} {:>9} {:>10} {:>10} {:>8} {:>9} {:>11} {:>10} {:>7}\n",
        "policy",
        "worlds",
        "success%",
        "violation%",
        "collision%",
        "other%",
        "return",
        "|e_y| mean",
        "|e_y| max",
        "wound%"
    );
    let m = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
    for (name, r) in rows {
        s.push_str(&format!(
            "{:<26} {:>6} {:>9.1} {:>10.1} {:>10.1} {:>8.1} {:>9.1} {:>11} {:>10} {:>7.1}\n",
            name,
            r.worlds,
            r.pct(r.success),
            r.pct(r.violation),
            r.pct(r.collision),
            r.pct(r.other),
            r.mean_return,
            m(r.lane_offset_mean_m),
            m(r.lane_offset_max_m),
            r.pct(r.wound)
        ));
    }
    s
}
