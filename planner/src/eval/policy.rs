//! Hooks for the policies the evaluation drives without search.

/// An end-to-end control policy: the ego's feature vector (`tamp_engine::FEATURES` long)
/// to the control `[a, psi_dot]` (the runner clamps it to the vehicle's bounds, as the
/// end-to-end training environment does: zero base law, residual scale 1).
pub type EndToEndPolicy = Box<dyn Fn(&[f32]) -> [f32; 2] + Send + Sync>;

/// The "32 NN" / "256 NN" baselines (SPEC section 6): one DDPG policy with a hidden layer of
/// `hidden` units for the whole task, executed without search: the shipped network of
/// `crate::train::end_to_end_policy` (`configs/pretrained/end_to_end_<hidden>.safetensors`).
/// Its error (e.g. the policy file is missing) makes the row "not available: <why>".
pub fn end_to_end_policy(hidden: usize) -> anyhow::Result<EndToEndPolicy> {
    let net = tamp_learners::FrozenMlp::new(crate::train::end_to_end_policy(hidden)?);
    Ok(Box::new(move |features: &[f32]| {
        let mut u = [0.0f32; 2];
        net.forward(features, &mut u);
        u
    }))
}
