//! The paper's eight learned options (SPEC section 6) as a set: Default (`default.rs`, the
//! commented template), Follow (`follow.rs`), Pass (`pass.rs`), Stop (`stop.rs`), Wait
//! (`wait.rs`), Left and Right (`lane_change.rs`), Finish (`finish.rs`). Each is an `OptionSpec`
//! (formula, initiation, goal, training worlds, training termination); `LearnedOption` pairs a
//! spec with its DDPG actor and is what the planner runs; the loaders read the actors.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use tamp_engine::FEATURES;
use tamp_learners::{FrozenMlp, Mlp};

use super::default::DefaultOption;
use super::finish::Finish;
use super::follow::Follow;
use super::lane_change::LaneChange;
use super::pass::Pass;
use super::stop::Stop;
use super::training::{Control, Controlled, OptionSpec, compose};
use super::wait::Wait;
use super::{DrivingOption, EgoObs, OptionSet};

/// The eight option specs in the paper's order; index 0 (Default) is the "Manual" prior's.
pub fn all_specs() -> Vec<Arc<dyn OptionSpec>> {
    vec![
        Arc::new(DefaultOption),
        Arc::new(Follow),
        Arc::new(Pass),
        Arc::new(Stop),
        Arc::new(Wait),
        Arc::new(LaneChange { to_lane: 1 }),
        Arc::new(LaneChange { to_lane: 0 }),
        Arc::new(Finish),
    ]
}

/// A spec by name (case-insensitive).
pub fn spec_by_name(name: &str) -> Option<Arc<dyn OptionSpec>> {
    all_specs()
        .into_iter()
        .find(|s| s.name().eq_ignore_ascii_case(name))
}

/// A learned option: its spec and its DDPG actor (features -> `[a, psi_dot]`); without an
/// actor (`Control::BaseLaw`) the actor's output is zero, so the spec's law drives alone.
pub struct LearnedOption {
    pub spec: Arc<dyn OptionSpec>,
    pub actor: Option<FrozenMlp>,
}

impl DrivingOption for LearnedOption {
    fn name(&self) -> &str {
        self.spec.name()
    }
    fn letter(&self) -> char {
        self.spec.letter()
    }
    fn formula(&self) -> Option<&str> {
        self.spec.formula()
    }
    fn can_start(&self, obs: &EgoObs) -> bool {
        self.spec.can_start(obs)
    }
    fn act(&self, obs: &EgoObs) -> [f32; 2] {
        let mut u = [0.0f32; 2];
        if let Some(actor) = &self.actor {
            actor.forward(obs.features, &mut u);
        }
        compose(self.spec.as_ref(), obs, u)
    }
    fn goal(&self, obs: &EgoObs) -> bool {
        self.spec.goal(obs)
    }
}

/// Where a policy's file lives in a directory of exported policies.
pub fn policy_path(dir: &Path, stem: &str) -> PathBuf {
    dir.join(format!("{}.safetensors", stem.to_ascii_lowercase()))
}

/// Loads an exported policy, checking its input and output widths.
pub fn load_policy(path: &Path, out_dim: usize) -> anyhow::Result<Mlp> {
    if !path.is_file() {
        anyhow::bail!(
            "policy file {} is missing (train it with `tamp train`)",
            path.display()
        );
    }
    let mlp = Mlp::from_safetensors(path).map_err(|e| anyhow::anyhow!("{e}"))?;
    check_widths(mlp, path, out_dim)
}

/// [`load_policy`] of a policy file's bytes (one compiled into a binary); `path` names it.
pub fn load_policy_bytes(bytes: &[u8], path: &Path, out_dim: usize) -> anyhow::Result<Mlp> {
    let mlp = Mlp::from_safetensors_bytes(bytes, path).map_err(|e| anyhow::anyhow!("{e}"))?;
    check_widths(mlp, path, out_dim)
}

fn check_widths(mlp: Mlp, path: &Path, out_dim: usize) -> anyhow::Result<Mlp> {
    if mlp.in_dim() != FEATURES || mlp.out_dim() != out_dim {
        anyhow::bail!(
            "policy file {}: network is {} -> {}, expected {FEATURES} -> {out_dim}",
            path.display(),
            mlp.in_dim(),
            mlp.out_dim()
        );
    }
    Ok(mlp)
}

/// The eight specs under `control`, in `all_specs` order.
pub fn specs(control: Control) -> Vec<Arc<dyn OptionSpec>> {
    all_specs()
        .into_iter()
        .map(|spec| Arc::new(Controlled::new(spec, control)) as Arc<dyn OptionSpec>)
        .collect()
}

/// The name of the option set of each control (also its learned prior's file stem suffix).
pub fn set_name(control: Control) -> &'static str {
    match control {
        Control::Pure => "learned",
        Control::Residual => "residual",
        Control::BaseLaw => "base",
    }
}

/// The eight options under `control`; actors (pure, residual) from
/// `dir/<Control::stem>.safetensors`.
pub fn option_set(dir: &Path, control: Control) -> anyhow::Result<OptionSet> {
    option_set_with(control, |stem| load_policy(&policy_path(dir, stem), 2))
}

/// The eight options under `control`, each actor (pure, residual) from `actor(stem)` with
/// the policy file stem of `Control::stem` (the Python package reads compiled-in policies).
pub fn option_set_with(
    control: Control,
    mut actor: impl FnMut(&str) -> anyhow::Result<Mlp>,
) -> anyhow::Result<OptionSet> {
    let mut options: Vec<Arc<dyn DrivingOption>> = Vec::new();
    for spec in specs(control) {
        let actor = match control {
            Control::BaseLaw => None,
            _ => Some(FrozenMlp::new(actor(&control.stem(spec.name()))?)),
        };
        options.push(Arc::new(LearnedOption { spec, actor }));
    }
    Ok(OptionSet {
        name: set_name(control).into(),
        options,
        default: 0,
    })
}

/// The learned option set of the paper (pure DDPG actors), from `dir/<name>.safetensors`.
pub fn learned_set(dir: &Path) -> anyhow::Result<OptionSet> {
    option_set(dir, Control::Pure)
}

/// The shipped policies: `$TAMP_PRETRAINED` if set and not empty, else this source tree's
/// `configs/pretrained` (an empty value is unset, not the current directory).
pub fn pretrained_dir() -> PathBuf {
    match std::env::var_os("TAMP_PRETRAINED") {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/pretrained"),
    }
}
