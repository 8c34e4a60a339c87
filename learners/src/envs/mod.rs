//! Ports of gymnasium's textbook environments, used to validate the learners.

mod cartpole;
mod pendulum;

pub use cartpole::CartPole;
pub use pendulum::Pendulum;

/// Decode a saved `Vec` of per-env states, refusing one saved for another number of envs.
fn load_envs<T: serde::de::DeserializeOwned>(
    state: &serde_json::Value,
    num_envs: usize,
    what: &str,
) -> Result<Vec<T>, String> {
    let envs: Vec<T> = serde_json::from_value(state.clone()).map_err(|e| e.to_string())?;
    if envs.len() != num_envs {
        return Err(format!("state has {} {what}, env has {num_envs}", envs.len()));
    }
    Ok(envs)
}
