//! `Worlds`: `N` worlds of one environment (a scenario, an option's training worlds, the
//! high level) stepped together, their outputs in buffers Python reads as numpy views.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use numpy::ndarray::{ArrayView1, ArrayView2};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tamp::options::OptionSet;
use tamp::options::learned::{option_set, option_set_with, spec_by_name};
use tamp::options::simple::simple_set;
use tamp::options::training::{Control, Controlled, OptionSpec};
use tamp::train::env::{HighLevelEnv, OptionEnv, outcome_code};
use tamp::train::{PAPER_TOML, TrainConfig, full_task_generator};
use tamp_engine::config::EngineConfig;
use tamp_engine::ltl::Verdict;
use tamp_engine::world::rules::MAX_MONITORS;
use tamp_engine::{AutoReset, FEATURES, Predicate, Reason, ScenarioSet, TrafficScenario, WorldBatch};
use tamp_learners::{Actions, StepOut, VecEnv};

use crate::policies::embedded_policy;
use crate::{runtime_error, value_error};

/// The environments a `Worlds` can hold.
enum Inner {
    /// A scenario's worlds (a test environment, the full task, or one from a scenario file):
    /// the engine's own outputs, its own auto-reset.
    Road(WorldBatch),
    /// One option's training worlds (its goal, its training failures, its time limit).
    Option { env: OptionEnv, out: StepOut },
    /// The high-level semi-MDP over an option set: one step runs one option.
    HighLevel { env: HighLevelEnv, out: StepOut },
}

/// Per-step information every environment reports, in buffers owned here.
struct Infos {
    /// `[N]`: how the episode that ended in the last step ended (`reason_names` codes; 0 for
    /// a world whose episode goes on).
    reason: Vec<u8>,
    /// `[N, Predicate::ALL.len()]`: the ego's predicates after the last step.
    predicates: Vec<bool>,
    /// `[N, rules]`: each monitored formula's verdict (`Verdict` codes: 0 accept, 1 reject,
    /// 2 undecided) after the last step.
    verdicts: Vec<u8>,
}

/// Reason codes of the option and high-level environments (`train::env::outcome_code`'s, named
/// as the engine names its reasons where they agree).
const OUTCOME_NAMES: [&str; 5] = ["running", "goal", "violation", "collision", "other"];

fn auto_reset_of(name: &str) -> PyResult<AutoReset> {
    match name {
        "next_step" | "NextStep" => Ok(AutoReset::NextStep),
        "same_step" | "SameStep" => Ok(AutoReset::SameStep),
        "disabled" | "Disabled" => Ok(AutoReset::Disabled),
        other => Err(value_error(format!(
            "autoreset_mode `{other}`: expected next_step, same_step or disabled"
        ))),
    }
}

/// The option set `which` ("learned", "residual", "base", "simple") with actors from
/// `policies` (a directory of exported policies) or the shipped ones.
fn build_set(which: &str, policies: Option<&Path>) -> anyhow::Result<OptionSet> {
    let control = match which {
        "simple" => return Ok(simple_set()),
        "learned" | "pure" => Control::Pure,
        "residual" => Control::Residual,
        "base" | "base-laws" => Control::BaseLaw,
        other => anyhow::bail!("option set `{other}`: expected learned, residual, base or simple"),
    };
    match policies {
        Some(dir) => option_set(dir, control),
        None => option_set_with(control, |stem| embedded_policy(stem, 2)),
    }
}

/// What the constructor needs besides the environment's name.
struct Setup {
    engine: EngineConfig,
    scenarios: ScenarioSet,
    train: TrainConfig,
    options: String,
    policies: Option<PathBuf>,
    option_ticks: Option<u32>,
}

fn build(name: &str, n: usize, seed: u64, mode: AutoReset, s: &Setup) -> PyResult<(Inner, Vec<String>)> {
    let rule_names = s.engine.rules.global.clone();
    if let Some(option) = name.strip_prefix("option/") {
        let spec = spec_by_name(option).ok_or_else(|| {
            value_error(format!(
                "env `{name}`: no option `{option}` (Default, Follow, Pass, Stop, Wait, Left, Right, Finish)"
            ))
        })?;
        let control = Control::Pure;
        let engine = s.train.option_engine(&s.engine, &control.stem(spec.name()));
        let phi = spec.formula().map(|f| format!("phi_o: {f}"));
        let spec: Arc<dyn OptionSpec> = Arc::new(Controlled::new(spec, control));
        let env = OptionEnv::new(&engine, spec, n, seed)
            .map_err(value_error)?
            .with_auto_reset(mode);
        let mut rules = rule_names;
        rules.extend(phi);
        let out = StepOut::new(n, FEATURES);
        return Ok((Inner::Option { env, out }, rules));
    }
    if name == "high-level" {
        let set = build_set(&s.options, s.policies.as_deref()).map_err(value_error)?;
        let ticks = s.option_ticks.unwrap_or(s.train.option_ticks);
        if ticks == 0 {
            return Err(value_error("option_ticks must be at least 1"));
        }
        let env = HighLevelEnv::new(&s.engine, set, full_task_generator(), n, seed, ticks)
            .map_err(value_error)?
            .with_auto_reset(mode);
        let out = StepOut::new(n, FEATURES);
        return Ok((Inner::HighLevel { env, out }, rule_names));
    }
    let sc = s
        .scenarios
        .get(name)
        .map_err(|e| value_error(format!("env `{name}`: {e}")))?;
    let batch = WorldBatch::new(
        &s.engine,
        Arc::new(TrafficScenario::new(sc.clone())),
        n,
        seed,
        mode,
    )
    .map_err(value_error)?;
    Ok((Inner::Road(batch), rule_names))
}

/// `N` worlds of one environment. Python reads its outputs through `views()`, numpy arrays
/// over buffers that stay in place for the object's life: each step overwrites them.
#[pyclass(module = "tamp._native")]
pub(crate) struct Worlds {
    inner: Inner,
    n: usize,
    infos: Infos,
    rule_names: Vec<String>,
    /// Scratch: the controls of one step, `[N]`.
    controls: Vec<[f32; 2]>,
    /// Scratch: the discrete actions of one step, `[N]`.
    choices: Vec<u32>,
}

impl Worlds {
    fn batch(&self) -> &WorldBatch {
        match &self.inner {
            Inner::Road(b) => b,
            Inner::Option { env, .. } => env.batch(),
            Inner::HighLevel { env, .. } => env.batch(),
        }
    }

    /// Fills `infos` from the worlds' state after a step or a reset.
    fn write_infos(&mut self, ended: bool) {
        let np = Predicate::ALL.len();
        let nr = self.rule_names.len();
        let Worlds { inner, infos, .. } = self;
        let (batch, option_formula) = match inner {
            Inner::Road(b) => (&*b, None),
            Inner::Option { env, .. } => (env.batch(), Some(())),
            Inner::HighLevel { env, .. } => (env.batch(), None),
        };
        let rules = batch.rules();
        for w in 0..self.n {
            let mask = batch.ego_mask(w);
            for (i, p) in Predicate::ALL.iter().enumerate() {
                infos.predicates[w * np + i] = p.holds(mask);
            }
            let states = batch.monitor_states(w);
            for (i, table) in rules.global.iter().enumerate() {
                infos.verdicts[w * nr + i] = table.verdict(states[i]) as u8;
            }
            if option_formula.is_some() && nr > rules.global.len() {
                // The option's phi_o, the one formula an option environment registers.
                let v = match rules.options.first() {
                    Some(t) => t.verdict(states[MAX_MONITORS - 1]),
                    None => Verdict::Undecided,
                };
                infos.verdicts[w * nr + nr - 1] = v as u8;
            }
        }
        match inner {
            Inner::Road(b) => {
                for (r, reason) in infos.reason.iter_mut().zip(b.reasons()) {
                    *r = *reason as u8;
                }
            }
            Inner::Option { env, out } => {
                for w in 0..self.n {
                    let done = ended && (out.terminated[w] || out.truncated[w]);
                    infos.reason[w] = if done {
                        outcome_code(env.last_outcome[w])
                    } else {
                        0
                    };
                }
            }
            Inner::HighLevel { env, out } => {
                for w in 0..self.n {
                    let done = ended && (out.terminated[w] || out.truncated[w]);
                    infos.reason[w] = if done {
                        outcome_code(env.last_outcome[w])
                    } else {
                        0
                    };
                }
            }
        }
    }

    fn check_world(&self, w: usize) -> PyResult<()> {
        if w >= self.n {
            return Err(value_error(format!(
                "world {w} out of range (num_envs = {})",
                self.n
            )));
        }
        Ok(())
    }

    /// Starts world w's next episode.
    fn reset_one(&mut self, w: usize) {
        match &mut self.inner {
            Inner::Road(b) => {
                let st = b.status(w);
                b.reset_world(w, st.world_index, st.episode + 1);
            }
            Inner::Option { env, out } => {
                env.reset_world(w);
                let row = w * FEATURES..(w + 1) * FEATURES;
                out.obs[row.clone()].copy_from_slice(&env.batch().features()[row]);
                clear_world(out, w);
            }
            Inner::HighLevel { env, out } => {
                env.reset_world(w);
                let row = w * FEATURES..(w + 1) * FEATURES;
                out.obs[row.clone()].copy_from_slice(&env.batch().features()[row]);
                clear_world(out, w);
            }
        }
    }
}

fn clear_world(out: &mut StepOut, w: usize) {
    out.reward[w] = 0.0;
    out.terminated[w] = false;
    out.truncated[w] = false;
    out.duration[w] = 0.0;
}

/// A numpy view of `data` (`rows` x `cols`, or 1-D when `cols` is None) owned by `owner`.
///
/// # Safety
/// `data` must stay allocated, unmoved, for as long as `owner` lives.
unsafe fn view<'py, T: numpy::Element>(
    owner: &Bound<'py, Worlds>,
    data: &[T],
    rows: usize,
    cols: Option<usize>,
) -> Bound<'py, PyAny> {
    let any = owner.clone().into_any();
    match cols {
        None => {
            let a = ArrayView1::from(&data[..rows]);
            // SAFETY: the caller's contract; `owner` becomes the array's base object.
            unsafe { PyArray1::borrow_from_array(&a, any) }.into_any()
        }
        Some(c) => {
            let a = ArrayView2::from_shape((rows, c), &data[..rows * c]).expect("buffer sized rows x cols");
            // SAFETY: as above.
            unsafe { PyArray2::borrow_from_array(&a, any) }.into_any()
        }
    }
}

#[pymethods]
impl Worlds {
    /// `Worlds(env, num_envs, seed, autoreset_mode, engine_config=None, scenarios=None,
    /// train_config=None, options="learned", policies=None, option_ticks=None)`.
    #[new]
    #[pyo3(signature = (env, num_envs, seed, autoreset_mode="next_step", engine_config=None, scenarios=None, train_config=None, options="learned", policies=None, option_ticks=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        env: &str,
        num_envs: usize,
        seed: u64,
        autoreset_mode: &str,
        engine_config: Option<PathBuf>,
        scenarios: Option<PathBuf>,
        train_config: Option<PathBuf>,
        options: &str,
        policies: Option<PathBuf>,
        option_ticks: Option<u32>,
    ) -> PyResult<Worlds> {
        if num_envs == 0 {
            return Err(value_error("num_envs must be at least 1"));
        }
        let mode = auto_reset_of(autoreset_mode)?;
        let engine = match &engine_config {
            Some(p) => EngineConfig::from_file(p).map_err(value_error)?,
            None => EngineConfig::default(),
        };
        let scenarios = match &scenarios {
            Some(p) => ScenarioSet::from_file(p).map_err(value_error)?,
            None => ScenarioSet::default(),
        };
        let train = match &train_config {
            Some(p) => {
                let text =
                    std::fs::read_to_string(p).map_err(|e| value_error(format!("{}: {e}", p.display())))?;
                TrainConfig::from_toml(&text, &p.display().to_string())
                    .map_err(|e| value_error(format!("{e:#}")))?
            }
            None => TrainConfig::from_toml(PAPER_TOML, "configs/train/paper.toml").map_err(runtime_error)?,
        };
        let setup = Setup {
            engine,
            scenarios,
            train,
            options: options.to_string(),
            policies,
            option_ticks,
        };
        let (mut inner, rule_names) = build(env, num_envs, seed, mode, &setup)?;
        let n = num_envs;
        match &mut inner {
            Inner::Road(_) => {}
            Inner::Option { env, out } => env.reset(seed, &mut out.obs),
            Inner::HighLevel { env, out } => env.reset(seed, &mut out.obs),
        }
        let mut worlds = Worlds {
            inner,
            n,
            infos: Infos {
                reason: vec![0; n],
                predicates: vec![false; n * Predicate::ALL.len()],
                verdicts: vec![0; n * rule_names.len().max(1)],
            },
            rule_names,
            controls: vec![[0.0; 2]; n],
            choices: vec![0; n],
        };
        worlds.write_infos(false);
        Ok(worlds)
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.n
    }

    /// "continuous" (`[N, 2]` controls `[a, psi_dot]`) or "discrete" (`[N]` option indices).
    #[getter]
    fn action_kind(&self) -> &'static str {
        match self.inner {
            Inner::HighLevel { .. } => "discrete",
            _ => "continuous",
        }
    }

    /// Discrete: the number of options; continuous: 2.
    #[getter]
    fn action_dim(&self) -> usize {
        match &self.inner {
            Inner::HighLevel { env, .. } => env.options().len(),
            _ => 2,
        }
    }

    /// The option names of a high-level environment, in action order (else empty).
    #[getter]
    fn option_names(&self) -> Vec<String> {
        match &self.inner {
            Inner::HighLevel { env, .. } => env
                .options()
                .options
                .iter()
                .map(|o| o.name().to_string())
                .collect(),
            _ => Vec::new(),
        }
    }

    /// Control bounds `([a_min, -psi_dot_max], [a_max, psi_dot_max])`.
    #[getter]
    fn action_bounds(&self) -> ([f32; 2], [f32; 2]) {
        let v = &self.batch().config().vehicle;
        ([v.accel_min, -v.psi_dot_max], [v.accel_max, v.psi_dot_max])
    }

    #[getter]
    fn rule_names(&self) -> Vec<String> {
        self.rule_names.clone()
    }

    #[getter]
    fn reason_names(&self) -> Vec<&'static str> {
        match self.inner {
            Inner::Road(_) => Reason::ALL.iter().map(|r| r.name()).collect(),
            _ => OUTCOME_NAMES.to_vec(),
        }
    }

    /// Seconds per tick.
    #[getter]
    fn dt(&self) -> f32 {
        self.batch().params().dt
    }

    /// The batch's seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.batch().seed()
    }

    /// Per world: ticks since its episode started, and its episode number.
    fn episode_ticks(&self) -> (Vec<u32>, Vec<u32>) {
        let b = self.batch();
        (0..self.n)
            .map(|w| (b.status(w).tick, b.status(w).episode))
            .unzip()
    }

    /// The output buffers as numpy arrays (views, overwritten by every step and reset):
    /// `obs [N, 96] f32`, `final_obs [N, 96] f32` (the terminal observations of worlds that
    /// ended in a same-step reset), `reward [N] f32`, `terminated`, `truncated [N] bool`,
    /// `duration [N] f32` (ticks an option ran; 1 for the low level), `reason [N] u8`,
    /// `predicates [N, P] bool`, `verdicts [N, R] u8`.
    fn views<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyDict>> {
        let py = slf.py();
        let d = PyDict::new(py);
        let this = slf.borrow();
        let n = this.n;
        let f = Some(FEATURES);
        // SAFETY: every buffer below is a Vec that this object owns and never resizes (the
        // batch's outputs, `StepOut`, `Infos` are sized once at construction; `reset` with a
        // new seed reseeds the batch in place), so the data outlives each view's base `slf`.
        unsafe {
            match &this.inner {
                Inner::Road(b) => {
                    d.set_item("obs", view(slf, b.features(), n, f))?;
                    d.set_item("final_obs", view(slf, b.final_features(), n, f))?;
                    d.set_item("reward", view(slf, b.rewards(), n, None))?;
                    d.set_item("terminated", view(slf, b.terminated(), n, None))?;
                    d.set_item("truncated", view(slf, b.truncated(), n, None))?;
                }
                Inner::Option { out, .. } | Inner::HighLevel { out, .. } => {
                    d.set_item("obs", view(slf, &out.obs, n, f))?;
                    d.set_item("final_obs", view(slf, &out.final_obs, n, f))?;
                    d.set_item("reward", view(slf, &out.reward, n, None))?;
                    d.set_item("terminated", view(slf, &out.terminated, n, None))?;
                    d.set_item("truncated", view(slf, &out.truncated, n, None))?;
                    d.set_item("duration", view(slf, &out.duration, n, None))?;
                }
            }
            let i = &this.infos;
            d.set_item("reason", view(slf, &i.reason, n, None))?;
            d.set_item(
                "predicates",
                view(slf, &i.predicates, n, Some(Predicate::ALL.len())),
            )?;
            d.set_item("verdicts", view(slf, &i.verdicts, n, Some(this.rule_names.len())))?;
        }
        Ok(d)
    }

    /// Resets: with a seed, every world w to (seed, world w, episode 0); with a mask, the
    /// masked worlds to their next episode; with neither, every world to its next episode.
    #[pyo3(signature = (seed=None, mask=None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        seed: Option<u64>,
        mask: Option<PyReadonlyArray1<'_, bool>>,
    ) -> PyResult<()> {
        if let Some(m) = &mask
            && m.len()? != self.n
        {
            return Err(value_error(format!(
                "reset_mask has {} entries, num_envs is {}",
                m.len()?,
                self.n
            )));
        }
        let mask: Option<Vec<bool>> = mask.map(|m| m.as_array().to_vec());
        py.detach(|| {
            match (seed, &mask) {
                (Some(s), None) => match &mut self.inner {
                    Inner::Road(b) => b.reseed(s),
                    Inner::Option { env, out } => env.reset(s, &mut out.obs),
                    Inner::HighLevel { env, out } => env.reset(s, &mut out.obs),
                },
                (Some(s), Some(_)) if s != self.batch().seed() => {
                    return Err("reset with both a seed and a mask: the seed must be the current one");
                }
                _ => {
                    for w in 0..self.n {
                        if mask.as_ref().is_none_or(|m| m[w]) {
                            self.reset_one(w);
                        }
                    }
                }
            }
            if let Inner::Option { out, .. } | Inner::HighLevel { out, .. } = &mut self.inner {
                for w in 0..self.n {
                    if mask.as_ref().is_none_or(|m| m[w]) {
                        clear_world(out, w);
                    }
                }
            }
            self.write_infos(false);
            Ok(())
        })
        .map_err(value_error)
    }

    /// One step of every world: `actions` is `[N, 2]` float32 controls (continuous) or `[N]`
    /// int64 option indices (discrete). The outputs land in the `views` arrays.
    fn step(&mut self, py: Python<'_>, actions: &Bound<'_, PyAny>) -> PyResult<()> {
        match self.inner {
            Inner::HighLevel { .. } => {
                let a: PyReadonlyArray1<'_, i64> = actions
                    .extract()
                    .map_err(|_| value_error("actions must be a 1-D int64 array of option indices"))?;
                let a = a.as_array();
                if a.len() != self.n {
                    return Err(value_error(format!("{} actions for {} worlds", a.len(), self.n)));
                }
                let k = self.action_dim() as i64;
                for (w, (c, &x)) in self.choices.iter_mut().zip(a.iter()).enumerate() {
                    if !(0..k).contains(&x) {
                        return Err(value_error(format!(
                            "action {x} of world {w} is not an option index in 0..{k}"
                        )));
                    }
                    *c = x as u32;
                }
            }
            _ => {
                let a: PyReadonlyArray2<'_, f32> = actions
                    .extract()
                    .map_err(|_| value_error("actions must be a float32 array of shape [num_envs, 2]"))?;
                let a = a.as_array();
                if a.shape() != [self.n, 2] {
                    return Err(value_error(format!(
                        "actions have shape {:?}, expected [{}, 2]",
                        a.shape(),
                        self.n
                    )));
                }
                for (w, (c, row)) in self.controls.iter_mut().zip(a.rows()).enumerate() {
                    if !(row[0].is_finite() && row[1].is_finite()) {
                        return Err(value_error(format!("action of world {w} is not finite: {row}")));
                    }
                    *c = [row[0], row[1]];
                }
            }
        }
        py.detach(|| self.step_now());
        Ok(())
    }

    /// One frame of world `w`: `[H, W, 3]` uint8, top down at `scale` pixels per metre.
    #[pyo3(signature = (w=0, scale=6.0))]
    fn render<'py>(&self, py: Python<'py>, w: usize, scale: f32) -> PyResult<Bound<'py, PyAny>> {
        self.check_world(w)?;
        let (h, wd, rgb) = tamp::record::picture::world_rgb(self.batch(), w, scale).map_err(value_error)?;
        let a = PyArray1::from_vec(py, rgb);
        Ok(a.reshape([h as usize, wd as usize, 3])?.into_any())
    }

    /// Steps the same fixed control `steps` times from Rust, outputs and infos as `step`
    /// writes them: the figure the Python path is compared with. Returns seconds.
    fn time_steps(&mut self, py: Python<'_>, steps: usize, action: [f32; 2], choice: u32) -> PyResult<f64> {
        if !(action[0].is_finite() && action[1].is_finite()) || choice as usize >= self.action_dim().max(1) {
            return Err(value_error(
                "time_steps: a finite control and an option index in range",
            ));
        }
        self.controls.fill(action);
        self.choices.fill(choice);
        Ok(py.detach(|| {
            let t = std::time::Instant::now();
            for _ in 0..steps {
                self.step_now();
            }
            t.elapsed().as_secs_f64()
        }))
    }
}

impl Worlds {
    /// A step with the actions already in `controls` / `choices`.
    fn step_now(&mut self) {
        match &mut self.inner {
            Inner::Road(b) => b.step(Some(&self.controls)),
            Inner::Option { env, out } => {
                let flat = self.controls.as_flattened();
                env.step(Actions::Continuous(flat), out);
            }
            Inner::HighLevel { env, out } => env.step(Actions::Discrete(&self.choices), out),
        }
        self.write_infos(true);
    }
}
