//! Hooks for the policies the evaluation drives without search.

use crate::cli::BadInput;

/// An end-to-end control policy: the ego's feature vector (`tamp_engine::FEATURES` long)
/// to the control `[a, psi_dot]`.
pub type EndToEndPolicy = Box<dyn Fn(&[f32]) -> [f32; 2] + Send + Sync>;

/// The "32 NN" / "256 NN" baselines (SPEC section 6): one DDPG policy with a hidden layer of
/// `hidden` units for the whole task, executed without search.
///
/// HOOK for the options engineer: load the trained policy here (e.g. from a checkpoint under
/// `runs/`) and return it; `tamp eval` picks it up without other changes. Until then the
/// rows report "not available: <this message>".
pub fn end_to_end_policy(hidden: usize) -> anyhow::Result<EndToEndPolicy> {
    Err(BadInput(format!(
        "the end-to-end {hidden}-unit NN policy is not trained/shipped yet"
    ))
    .into())
}
