//! Gymnasium `CartPole-v1` (classic_control/cartpole.py, Euler integrator) as a [`VecEnv`], with
//! the 500-step `TimeLimit` of `gymnasium.make("CartPole-v1")` (reported as truncation).
//!
//! `force = +10` for action 1, `-10` for action 0;
//! `temp = (force + polemass_length theta_dot^2 sin) / total_mass`,
//! `thetaacc = (g sin - cos temp) / (length (4/3 - masspole cos^2 / total_mass))`,
//! `xacc = temp - polemass_length thetaacc cos / total_mass`, then Euler:
//! `x += tau x_dot; x_dot += tau xacc; theta += tau theta_dot; theta_dot += tau thetaacc`.
//! Terminates when `|x| > 2.4` or `|theta| > 12 deg`; reward 1 on every step (the terminating one
//! included). Reset: all four state variables `~ U(-0.05, 0.05)`. State kept in `f64`.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::rng::Rng;
use crate::vec_env::{ActionSpace, Actions, StepOut, VecEnv};

/// Gravity.
pub const GRAVITY: f64 = 9.8;
/// Cart mass.
pub const MASSCART: f64 = 1.0;
/// Pole mass.
pub const MASSPOLE: f64 = 0.1;
/// Half the pole's length.
pub const LENGTH: f64 = 0.5;
/// Force magnitude.
pub const FORCE_MAG: f64 = 10.0;
/// Seconds between updates.
pub const TAU: f64 = 0.02;
/// Angle at which to fail the episode (12 degrees).
pub const THETA_THRESHOLD: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
/// Cart position at which to fail.
pub const X_THRESHOLD: f64 = 2.4;
/// `TimeLimit` of `CartPole-v1`.
pub const MAX_EPISODE_STEPS: u32 = 500;

/// One Euler step of the cart-pole state `[x, x_dot, theta, theta_dot]`; returns the new state
/// and whether it is terminal.
pub fn cartpole_step(s: [f64; 4], action: u32) -> ([f64; 4], bool) {
    let [x, x_dot, theta, theta_dot] = s;
    let total_mass = MASSPOLE + MASSCART;
    let polemass_length = MASSPOLE * LENGTH;
    let force = if action == 1 { FORCE_MAG } else { -FORCE_MAG };
    let (sin, cos) = theta.sin_cos();
    let temp = (force + polemass_length * theta_dot * theta_dot * sin) / total_mass;
    let thetaacc = (GRAVITY * sin - cos * temp) / (LENGTH * (4.0 / 3.0 - MASSPOLE * cos * cos / total_mass));
    let xacc = temp - polemass_length * thetaacc * cos / total_mass;
    let x = x + TAU * x_dot;
    let x_dot = x_dot + TAU * xacc;
    let theta = theta + TAU * theta_dot;
    let theta_dot = theta_dot + TAU * thetaacc;
    let terminated =
        !(-X_THRESHOLD..=X_THRESHOLD).contains(&x) || !(-THETA_THRESHOLD..=THETA_THRESHOLD).contains(&theta);
    ([x, x_dot, theta, theta_dot], terminated)
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct One {
    s: [f64; 4],
    t: u32,
    rng: Rng,
}

impl One {
    fn reset(&mut self) {
        for v in &mut self.s {
            *v = self.rng.uniform_range(-0.05, 0.05);
        }
        self.t = 0;
    }
    fn write_obs(&self, o: &mut [f32]) {
        for (o, s) in o.iter_mut().zip(self.s) {
            *o = s as f32;
        }
    }
}

/// `n` independent `CartPole-v1` environments.
#[derive(Clone, Debug)]
pub struct CartPole {
    envs: Vec<One>,
}

impl CartPole {
    /// `n` cart-poles (call [`VecEnv::reset`] before stepping).
    pub fn new(n: usize) -> Self {
        Self {
            envs: (0..n)
                .map(|_| One {
                    s: [0.0; 4],
                    t: 0,
                    rng: Rng::new(0),
                })
                .collect(),
        }
    }
}

impl VecEnv for CartPole {
    fn num_envs(&self) -> usize {
        self.envs.len()
    }
    fn obs_dim(&self) -> usize {
        4
    }
    fn action_space(&self) -> ActionSpace {
        ActionSpace::Discrete(2)
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        for (i, e) in self.envs.iter_mut().enumerate() {
            e.rng = Rng::derive(seed, i as u64);
            e.reset();
            e.write_obs(&mut obs[4 * i..4 * i + 4]);
        }
    }
    fn step(&mut self, actions: Actions<'_>, out: &mut StepOut) {
        let Actions::Discrete(a) = actions else {
            panic!("CartPole takes discrete actions");
        };
        for (i, e) in self.envs.iter_mut().enumerate() {
            let (s, terminated) = cartpole_step(e.s, a[i]);
            e.s = s;
            e.t += 1;
            out.reward[i] = 1.0;
            out.terminated[i] = terminated;
            out.truncated[i] = !terminated && e.t >= MAX_EPISODE_STEPS;
            out.duration[i] = 1.0;
            e.write_obs(&mut out.final_obs[4 * i..4 * i + 4]);
            if terminated || out.truncated[i] {
                e.reset();
            }
            e.write_obs(&mut out.obs[4 * i..4 * i + 4]);
        }
    }
    fn save_state(&self) -> Option<Value> {
        serde_json::to_value(&self.envs).ok()
    }
    fn load_state(&mut self, state: &Value) -> Result<(), String> {
        self.envs = super::load_envs(state, self.envs.len(), "cart-poles")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_from_rest_matches_hand_computation() {
        // From the upright rest state with action 1 (force +10):
        // temp = 10 / 1.1 = 9.090909..., thetaacc = (0 - 9.0909) / (0.5 * (4/3 - 0.1/1.1))
        //      = -9.090909 / 0.621212 = -14.634146..., xacc = 9.090909 + 0.05 * 14.634146 / 1.1
        //      = 9.756097...
        let (s, done) = cartpole_step([0.0; 4], 1);
        assert!(!done);
        assert_eq!(s[0], 0.0);
        assert_eq!(s[2], 0.0);
        assert!((s[1] - 0.02 * 9.756_097_560_975_61).abs() < 1e-12, "{}", s[1]);
        assert!((s[3] - 0.02 * -14.634_146_341_463_41).abs() < 1e-12, "{}", s[3]);
        // A tilted, moving state: theta = 0.1, theta_dot = 0.5, x_dot = 1, action 0.
        let (s, _) = cartpole_step([0.1, 1.0, 0.1, 0.5], 0);
        let (sin, cos) = (0.099_833_416_646_828_15_f64, 0.995_004_165_278_025_8_f64);
        let temp = (-10.0 + 0.05 * 0.25 * sin) / 1.1;
        let thetaacc = (9.8 * sin - cos * temp) / (0.5 * (4.0 / 3.0 - 0.1 * cos * cos / 1.1));
        let xacc = temp - 0.05 * thetaacc * cos / 1.1;
        assert!((s[0] - 0.12).abs() < 1e-12);
        assert!((s[1] - (1.0 + 0.02 * xacc)).abs() < 1e-12);
        assert!((s[2] - 0.11).abs() < 1e-12);
        assert!((s[3] - (0.5 + 0.02 * thetaacc)).abs() < 1e-12);
    }

    #[test]
    fn terminates_past_the_thresholds_and_auto_resets() {
        assert!(cartpole_step([2.4, 1.0, 0.0, 0.0], 1).1);
        assert!(cartpole_step([0.0, 0.0, 0.25, 0.0], 1).1);
        assert!(!cartpole_step([0.0, 0.0, 0.2, 0.0], 1).1);
        let mut env = CartPole::new(1);
        let mut obs = vec![0.0; 4];
        env.reset(0, &mut obs);
        assert!(obs.iter().all(|v| v.abs() <= 0.05));
        let mut out = StepOut::new(1, 4);
        let mut steps = 0;
        loop {
            env.step(Actions::Discrete(&[1]), &mut out);
            steps += 1;
            if out.terminated[0] {
                break;
            }
        }
        assert!(steps < 100, "always pushing right must fall quickly");
        assert_eq!(out.reward[0], 1.0);
        assert!(out.final_obs[2].abs() > THETA_THRESHOLD as f32 || out.final_obs[0].abs() > 2.4);
        assert!(out.obs.iter().all(|v| v.abs() <= 0.05));
    }
}
