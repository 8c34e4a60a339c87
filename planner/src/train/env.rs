//! Training environments over `WorldBatch`: one option's training worlds as a continuous
//! `VecEnv` (also the end-to-end task), and the high-level semi-MDP over an option set.

use std::sync::Arc;

use serde_json::{Value, json};
use tamp_engine::config::EngineConfig;
use tamp_engine::world::{EngineError, WorldSnapshot};
use tamp_engine::{AutoReset, FEATURES, Generator, Reason, ScenarioSet, TrafficScenario, WorldBatch};
use tamp_learners::{ActionSpace, Actions, StepOut, VecEnv};

use crate::mcts::road::allowed_options;
use crate::options::training::{OptionSpec, Outcome, compose};
use crate::options::{EgoObs, OptionSet, reached_goal};

/// The whole task as one "option": the full-task worlds (0-6 cars, 50% stopped car ahead),
/// success = leaving the section at its end, the world's own 60 s limit (end-to-end DDPG).
pub struct WholeTask {
    pub generator: Arc<dyn Generator>,
}

impl WholeTask {
    /// On the embedded scenario set's `full-task` worlds.
    pub fn full_task() -> WholeTask {
        let sc = ScenarioSet::default()
            .get("full-task")
            .cloned()
            .expect("embedded full-task scenario");
        WholeTask {
            generator: Arc::new(TrafficScenario::new(sc)),
        }
    }
}

impl OptionSpec for WholeTask {
    fn name(&self) -> &'static str {
        "EndToEnd"
    }
    fn letter(&self) -> char {
        'N'
    }
    fn generator(&self) -> Arc<dyn Generator> {
        self.generator.clone()
    }
    fn max_ticks(&self) -> u32 {
        u32::MAX
    }
    fn residual_scale(&self) -> f32 {
        1.0
    }
}

/// How a finished world's episode is classified.
fn outcome_of(reason: Reason) -> Outcome {
    match reason {
        Reason::Goal => Outcome::Success,
        Reason::Violation => Outcome::Violation,
        Reason::Collision => Outcome::Collision,
        _ => Outcome::Other,
    }
}

// ---------------------------------------------------------------------------------------
// Checkpoint state: what a training checkpoint stores of an environment, so a resumed run
// steps on to the same bits (`VecEnv::save_state`). Floats are stored as their bits.

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(s.get(i..i + 2)?, 16).ok())
        .collect()
}

/// Every world of the batch, one hex string of `WorldSnapshot::to_bytes` each.
fn save_worlds(batch: &WorldBatch) -> Value {
    let mut bytes = Vec::new();
    let worlds: Vec<String> = (0..batch.len())
        .map(|w| {
            bytes.clear();
            batch.snapshot(w).to_bytes(&mut bytes);
            hex(&bytes)
        })
        .collect();
    json!(worlds)
}

fn load_worlds(batch: &mut WorldBatch, v: &Value) -> Result<(), String> {
    let worlds = v.as_array().ok_or("`worlds` is not a list")?;
    if worlds.len() != batch.len() {
        return Err(format!(
            "{} worlds saved, the environment has {}",
            worlds.len(),
            batch.len()
        ));
    }
    let snaps = worlds
        .iter()
        .enumerate()
        .map(|(w, s)| {
            s.as_str()
                .and_then(unhex)
                .and_then(|b| WorldSnapshot::from_bytes(&b))
                .ok_or_else(|| format!("world {w}: not a world snapshot of this engine build"))
        })
        .collect::<Result<Vec<_>, String>>()?;
    batch.restore_many(snaps.iter().enumerate());
    Ok(())
}

/// An outcome as a byte (0: none yet): checkpoints store it, the Python package reports it.
pub fn outcome_code(o: Option<Outcome>) -> u8 {
    match o {
        None => 0,
        Some(Outcome::Success) => 1,
        Some(Outcome::Violation) => 2,
        Some(Outcome::Collision) => 3,
        Some(Outcome::Other) => 4,
    }
}

fn outcome_of_code(c: u64) -> Result<Option<Outcome>, String> {
    Ok(match c {
        0 => None,
        1 => Some(Outcome::Success),
        2 => Some(Outcome::Violation),
        3 => Some(Outcome::Collision),
        4 => Some(Outcome::Other),
        _ => return Err(format!("unknown outcome code {c}")),
    })
}

/// `v[key]` as a list of `n` values read by `f`.
fn list<T>(v: &Value, key: &str, n: usize, f: impl Fn(&Value) -> Option<T>) -> Result<Vec<T>, String> {
    let a = v[key].as_array().ok_or_else(|| format!("`{key}` is missing"))?;
    if a.len() != n {
        return Err(format!("`{key}` has {} entries, expected {n}", a.len()));
    }
    a.iter()
        .map(|x| f(x).ok_or_else(|| format!("`{key}`: bad entry {x}")))
        .collect()
}

fn u32_of(x: &Value) -> Option<u32> {
    x.as_u64().and_then(|v| u32::try_from(v).ok())
}

fn f32_bits(xs: &[f32]) -> Value {
    json!(xs.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
}

fn f32_of_bits(x: &Value) -> Option<f32> {
    u32_of(x).map(f32::from_bits)
}

/// `waiting` of a saved state (absent in checkpoints written before the reset modes: none).
fn waiting_of(v: &Value, n: usize) -> Result<Vec<bool>, String> {
    if v.get("waiting").is_none() {
        return Ok(vec![false; n]);
    }
    list(v, "waiting", n, Value::as_bool)
}

/// The outputs of a world that waits for its reset: `NextStep` resets it now (`reset` returns
/// the new episode's first observation), `Disabled` keeps reporting the terminal observation.
fn wait_or_reset<'a>(mode: AutoReset, w: usize, out: &mut StepOut, reset: impl FnOnce() -> &'a [f32]) {
    let row = w * FEATURES..(w + 1) * FEATURES;
    if mode == AutoReset::NextStep {
        let first = reset();
        out.obs[row.clone()].copy_from_slice(first);
        out.final_obs[row].copy_from_slice(first);
    }
    out.reward[w] = 0.0;
    out.terminated[w] = false;
    out.truncated[w] = false;
    out.duration[w] = 0.0;
}

fn check_seed(v: &Value, seed: u64) -> Result<(), String> {
    match v["seed"].as_u64() {
        Some(s) if s == seed => Ok(()),
        other => Err(format!(
            "saved for seed {other:?}, the environment has seed {seed}"
        )),
    }
}

/// `N` worlds of one option's training generator as a `VecEnv`: observation the ego features,
/// action `[a, psi_dot]` within the engine's bounds. An episode ends on the option's goal
/// (terminal, + goal reward), a training failure (terminal, + penalty), a world termination
/// (collision, violation of the global rules or phi_o, off road, exit: the world's penalties
/// and bonuses), or the option's time limit / the world's 60 s (truncations). Finished worlds
/// are regenerated as (seed, world index, next episode): in the same step by default (what
/// training uses), or as `with_auto_reset` says.
pub struct OptionEnv {
    spec: Arc<dyn OptionSpec>,
    cfg: EngineConfig,
    batch: WorldBatch,
    formula: Option<u8>,
    seed: u64,
    episode: Vec<u32>,
    start_x: Vec<f32>,
    controls: Vec<[f32; 2]>,
    auto_reset: AutoReset,
    /// Worlds whose episode ended and that wait for their reset (see `with_auto_reset`).
    waiting: Vec<bool>,
    /// Outcome of each world's most recent finished episode, and how many it finished.
    pub last_outcome: Vec<Option<Outcome>>,
    pub finished: Vec<u32>,
}

impl OptionEnv {
    pub fn new(
        cfg: &EngineConfig,
        spec: Arc<dyn OptionSpec>,
        n: usize,
        seed: u64,
    ) -> Result<OptionEnv, EngineError> {
        let (batch, formula) = Self::make_batch(cfg, spec.as_ref(), n, seed)?;
        let mut env = OptionEnv {
            spec,
            cfg: cfg.clone(),
            batch,
            formula,
            seed,
            episode: vec![0; n],
            start_x: vec![0.0; n],
            controls: vec![[0.0; 2]; n],
            auto_reset: AutoReset::SameStep,
            waiting: vec![false; n],
            last_outcome: vec![None; n],
            finished: vec![0; n],
        };
        env.begin_all();
        Ok(env)
    }

    fn make_batch(
        cfg: &EngineConfig,
        spec: &dyn OptionSpec,
        n: usize,
        seed: u64,
    ) -> Result<(WorldBatch, Option<u8>), EngineError> {
        let mut batch = WorldBatch::new(cfg, spec.generator(), n, seed, AutoReset::Disabled)?;
        let formula = spec.formula().map(|f| batch.add_option_formula(f)).transpose()?;
        Ok((batch, formula))
    }

    fn begin(&mut self, w: usize) {
        self.batch.begin_option(w, self.formula);
        self.start_x[w] = self.batch.vehicle(w, 0).map_or(0.0, |v| v.cx);
    }

    fn begin_all(&mut self) {
        for w in 0..self.batch.len() {
            self.begin(w);
        }
    }

    pub fn batch(&self) -> &WorldBatch {
        &self.batch
    }

    /// When a finished world starts its next episode (gymnasium's modes): `SameStep` (the
    /// default) in the step that ended it, `out.obs` the new episode's and `out.final_obs`
    /// the terminal observation; `NextStep` in the step after, which ignores its action and
    /// reports reward 0, duration 0 and the new episode's first observation; `Disabled` only
    /// on `reset_world`, the world reporting its terminal observation and reward 0 until then.
    pub fn with_auto_reset(mut self, mode: AutoReset) -> OptionEnv {
        self.auto_reset = mode;
        self
    }

    /// Starts world w's next episode now.
    pub fn reset_world(&mut self, w: usize) {
        self.waiting[w] = false;
        self.episode[w] += 1;
        self.batch.reset_world(w, w as u64, self.episode[w]);
        self.begin(w);
    }

    /// Steps with explicit controls; fills `out` (see the type's docs).
    pub fn step_controls(&mut self, out: &mut StepOut) {
        self.batch.step(Some(&self.controls));
        let n = self.batch.len();
        let max_ticks = self.spec.max_ticks();
        for w in 0..n {
            let row = w * FEATURES..(w + 1) * FEATURES;
            if self.waiting[w] {
                wait_or_reset(self.auto_reset, w, out, || {
                    self.reset_world(w);
                    &self.batch.features()[row.clone()]
                });
                continue;
            }
            let mut r = self.batch.rewards()[w];
            let mut terminated = self.batch.terminated()[w];
            let mut truncated = self.batch.truncated()[w];
            let mut outcome = None;
            if terminated || truncated {
                outcome = Some(outcome_of(self.batch.reasons()[w]));
            } else {
                let obs = EgoObs::of(&self.batch, w);
                if self.spec.goal(&obs) {
                    r += self.spec.goal_reward();
                    terminated = true;
                    outcome = Some(Outcome::Success);
                } else if self.spec.failed(&obs, self.start_x[w]) {
                    r += self.spec.fail_penalty();
                    terminated = true;
                    outcome = Some(Outcome::Other);
                } else if obs.option_ticks >= max_ticks {
                    truncated = true;
                    outcome = Some(if self.spec.survive_is_success() {
                        Outcome::Success
                    } else {
                        Outcome::Other
                    });
                }
            }
            out.final_obs[row.clone()].copy_from_slice(&self.batch.features()[row.clone()]);
            if outcome.is_some() {
                self.last_outcome[w] = outcome;
                self.finished[w] += 1;
                match self.auto_reset {
                    AutoReset::SameStep => self.reset_world(w),
                    _ => self.waiting[w] = true,
                }
            }
            out.obs[row.clone()].copy_from_slice(&self.batch.features()[row]);
            out.reward[w] = r;
            out.terminated[w] = terminated;
            out.truncated[w] = truncated && !terminated;
            out.duration[w] = 1.0;
        }
    }
}

impl VecEnv for OptionEnv {
    fn num_envs(&self) -> usize {
        self.batch.len()
    }
    fn obs_dim(&self) -> usize {
        FEATURES
    }
    fn action_space(&self) -> ActionSpace {
        action_space(&self.cfg)
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        if seed != self.seed {
            let (batch, formula) = Self::make_batch(&self.cfg, self.spec.as_ref(), self.batch.len(), seed)
                .expect("the config was valid when the env was built");
            self.batch = batch;
            self.formula = formula;
            self.seed = seed;
        } else {
            self.batch.reset_all();
        }
        self.episode.fill(0);
        self.waiting.fill(false);
        self.last_outcome.fill(None);
        self.finished.fill(0);
        self.begin_all();
        obs.copy_from_slice(self.batch.features());
    }
    fn save_state(&self) -> Option<Value> {
        Some(json!({
            "seed": self.seed,
            "worlds": save_worlds(&self.batch),
            "episode": self.episode,
            "start_x": f32_bits(&self.start_x),
            "controls": self.controls.iter().map(|c| [c[0].to_bits(), c[1].to_bits()]).collect::<Vec<_>>(),
            "last_outcome": self.last_outcome.iter().map(|o| outcome_code(*o)).collect::<Vec<_>>(),
            "finished": self.finished,
            "waiting": self.waiting,
        }))
    }
    fn load_state(&mut self, v: &Value) -> Result<(), String> {
        let n = self.batch.len();
        check_seed(v, self.seed)?;
        let episode = list(v, "episode", n, u32_of)?;
        let start_x = list(v, "start_x", n, f32_of_bits)?;
        let controls = list(v, "controls", n, |c| {
            Some([f32_of_bits(c.get(0)?)?, f32_of_bits(c.get(1)?)?])
        })?;
        let last_outcome = list(v, "last_outcome", n, |c| outcome_of_code(c.as_u64()?).ok())?;
        let finished = list(v, "finished", n, u32_of)?;
        let waiting = waiting_of(v, n)?;
        load_worlds(&mut self.batch, &v["worlds"])?;
        self.waiting = waiting;
        self.episode = episode;
        self.start_x = start_x;
        self.controls = controls;
        self.last_outcome = last_outcome;
        self.finished = finished;
        Ok(())
    }
    fn step(&mut self, actions: Actions<'_>, out: &mut StepOut) {
        if let Actions::Continuous(a) = actions {
            for w in 0..self.controls.len() {
                let obs = EgoObs::of(&self.batch, w);
                self.controls[w] = compose(self.spec.as_ref(), &obs, [a[2 * w], a[2 * w + 1]]);
            }
        }
        self.step_controls(out);
    }
}

/// The ego's control bounds `[a, psi_dot]`.
pub fn action_space(cfg: &EngineConfig) -> ActionSpace {
    let v = &cfg.vehicle;
    ActionSpace::Continuous {
        low: vec![v.accel_min, -v.psi_dot_max],
        high: vec![v.accel_max, v.psi_dot_max],
    }
}

/// The high-level semi-MDP on the full-task worlds: one step runs the chosen option of `set`
/// until its goal, `option_ticks` ticks, or the end of the episode; reward the sum over those
/// ticks, duration their number. An option whose initiation condition fails runs the set's
/// default option instead (the planner never offers it there either). Finished worlds start
/// their next episode as `OptionEnv::with_auto_reset` describes (by default in the same step).
pub struct HighLevelEnv {
    set: OptionSet,
    formulas: Vec<Option<u8>>,
    cfg: EngineConfig,
    generator: Arc<dyn Generator>,
    batch: WorldBatch,
    seed: u64,
    option_ticks: u32,
    episode: Vec<u32>,
    controls: Vec<[f32; 2]>,
    auto_reset: AutoReset,
    waiting: Vec<bool>,
    pub last_outcome: Vec<Option<Outcome>>,
    pub last_return: Vec<f32>,
    ret: Vec<f32>,
}

impl HighLevelEnv {
    pub fn new(
        cfg: &EngineConfig,
        set: OptionSet,
        generator: Arc<dyn Generator>,
        n: usize,
        seed: u64,
        option_ticks: u32,
    ) -> Result<HighLevelEnv, EngineError> {
        let mut batch = WorldBatch::new(cfg, generator.clone(), n, seed, AutoReset::Disabled)?;
        let formulas = set.register(&mut batch)?;
        Ok(HighLevelEnv {
            set,
            formulas,
            cfg: cfg.clone(),
            generator,
            batch,
            seed,
            option_ticks,
            episode: vec![0; n],
            controls: vec![[0.0; 2]; n],
            auto_reset: AutoReset::SameStep,
            waiting: vec![false; n],
            last_outcome: vec![None; n],
            last_return: vec![0.0; n],
            ret: vec![0.0; n],
        })
    }

    /// Options allowed in world `w` now, as a bit mask.
    pub fn allowed(&self, w: usize) -> u8 {
        allowed_options(&self.set, &self.batch, w)
    }

    pub fn batch(&self) -> &WorldBatch {
        &self.batch
    }

    /// The option set the actions index.
    pub fn options(&self) -> &OptionSet {
        &self.set
    }

    /// See `OptionEnv::with_auto_reset`.
    pub fn with_auto_reset(mut self, mode: AutoReset) -> HighLevelEnv {
        self.auto_reset = mode;
        self
    }

    /// Starts world w's next episode now.
    pub fn reset_world(&mut self, w: usize) {
        self.waiting[w] = false;
        self.ret[w] = 0.0;
        self.episode[w] += 1;
        self.batch.reset_world(w, w as u64, self.episode[w]);
    }
}

impl VecEnv for HighLevelEnv {
    fn num_envs(&self) -> usize {
        self.batch.len()
    }
    fn obs_dim(&self) -> usize {
        FEATURES
    }
    fn action_space(&self) -> ActionSpace {
        ActionSpace::Discrete(self.set.len())
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        if seed != self.seed {
            let mut batch = WorldBatch::new(
                &self.cfg,
                self.generator.clone(),
                self.batch.len(),
                seed,
                AutoReset::Disabled,
            )
            .expect("the config was valid when the env was built");
            self.formulas = self.set.register(&mut batch).expect("formulas compiled before");
            self.batch = batch;
            self.seed = seed;
        } else {
            self.batch.reset_all();
        }
        self.episode.fill(0);
        self.waiting.fill(false);
        self.last_outcome.fill(None);
        self.ret.fill(0.0);
        obs.copy_from_slice(self.batch.features());
    }
    fn save_state(&self) -> Option<Value> {
        Some(json!({
            "seed": self.seed,
            "worlds": save_worlds(&self.batch),
            "episode": self.episode,
            "controls": self.controls.iter().map(|c| [c[0].to_bits(), c[1].to_bits()]).collect::<Vec<_>>(),
            "last_outcome": self.last_outcome.iter().map(|o| outcome_code(*o)).collect::<Vec<_>>(),
            "last_return": f32_bits(&self.last_return),
            "ret": f32_bits(&self.ret),
            "waiting": self.waiting,
        }))
    }
    fn load_state(&mut self, v: &Value) -> Result<(), String> {
        let n = self.batch.len();
        check_seed(v, self.seed)?;
        let episode = list(v, "episode", n, u32_of)?;
        let controls = list(v, "controls", n, |c| {
            Some([f32_of_bits(c.get(0)?)?, f32_of_bits(c.get(1)?)?])
        })?;
        let last_outcome = list(v, "last_outcome", n, |c| outcome_of_code(c.as_u64()?).ok())?;
        let last_return = list(v, "last_return", n, f32_of_bits)?;
        let ret = list(v, "ret", n, f32_of_bits)?;
        let waiting = waiting_of(v, n)?;
        load_worlds(&mut self.batch, &v["worlds"])?;
        self.waiting = waiting;
        self.episode = episode;
        self.controls = controls;
        self.last_outcome = last_outcome;
        self.last_return = last_return;
        self.ret = ret;
        Ok(())
    }
    fn step(&mut self, actions: Actions<'_>, out: &mut StepOut) {
        let Actions::Discrete(a) = actions else { return };
        let n = self.batch.len();
        let mut chosen = vec![0usize; n];
        for w in 0..n {
            let o = (a[w] as usize).min(self.set.len() - 1);
            let o = if self.allowed(w) & (1 << o) != 0 {
                o
            } else {
                self.set.default
            };
            chosen[w] = o;
        }
        let (formulas, waiting) = (&self.formulas, &self.waiting);
        self.batch.begin_options(
            chosen
                .iter()
                .enumerate()
                .filter(|&(w, _)| !waiting[w])
                .map(|(w, &o)| (w, formulas[o])),
        );
        let mut running: Vec<bool> = self.waiting.iter().map(|w| !w).collect();
        let mut reward = vec![0.0f32; n];
        let mut ticks = vec![0u32; n];
        let mut done = vec![false; n];
        let mut held: Vec<(usize, WorldSnapshot)> = Vec::new();
        let mut ended = vec![(false, Reason::Running); n];
        for _ in 0..self.option_ticks {
            if !running.iter().any(|r| *r) {
                break;
            }
            for w in 0..n {
                self.controls[w] = if running[w] {
                    self.set.options[chosen[w]].act(&EgoObs::of(&self.batch, w))
                } else {
                    [0.0; 2]
                };
            }
            // The batch steps every world; one whose option reached its goal earlier is put
            // back to that state after the loop (`held`), so a world's step never depends on
            // the other worlds of the batch. (A finished episode is frozen by the engine.)
            self.batch.step(Some(&self.controls));
            for w in 0..n {
                if !running[w] {
                    continue;
                }
                reward[w] += self.batch.rewards()[w];
                ticks[w] += 1;
                if self.batch.terminated()[w] || self.batch.truncated()[w] {
                    running[w] = false;
                    done[w] = true;
                    // Read now: a finished world's later outputs read "not active".
                    ended[w] = (self.batch.terminated()[w], self.batch.reasons()[w]);
                } else if reached_goal(self.set.options[chosen[w]].as_ref(), &self.batch, w) {
                    running[w] = false;
                    held.push((w, self.batch.snapshot(w)));
                }
            }
        }
        self.batch.restore_many(held.iter().map(|(w, s)| (*w, s)));
        for w in 0..n {
            let row = w * FEATURES..(w + 1) * FEATURES;
            if self.waiting[w] {
                wait_or_reset(self.auto_reset, w, out, || {
                    self.reset_world(w);
                    &self.batch.features()[row.clone()]
                });
                continue;
            }
            out.final_obs[row.clone()].copy_from_slice(&self.batch.features()[row.clone()]);
            out.reward[w] = reward[w];
            out.duration[w] = ticks[w].max(1) as f32;
            self.ret[w] += reward[w];
            let (terminated, reason) = ended[w];
            out.terminated[w] = done[w] && terminated;
            out.truncated[w] = done[w] && !terminated;
            if done[w] {
                self.last_outcome[w] = Some(outcome_of(reason));
                self.last_return[w] = self.ret[w];
                match self.auto_reset {
                    AutoReset::SameStep => self.reset_world(w),
                    _ => self.waiting[w] = true,
                }
            }
            out.obs[row.clone()].copy_from_slice(&self.batch.features()[row]);
        }
    }
}
