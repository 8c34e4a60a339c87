//! Gymnasium `Pendulum-v1` (classic_control/pendulum.py) as a [`VecEnv`], with the 200-step
//! `TimeLimit` that `gymnasium.make("Pendulum-v1")` adds (reported as truncation).
//!
//! State `(th, thdot)`, observation `[cos th, sin th, thdot]`, action torque `u` in `[-2, 2]`.
//! `cost = angle_normalize(th)^2 + 0.1 thdot^2 + 0.001 u^2`, reward `-cost` (computed on the state
//! *before* the update), then
//! `newthdot = clip(thdot + (3 g / (2 l) sin th + 3 / (m l^2) u) dt, -8, 8)`,
//! `newth = th + newthdot dt`, with `g = 10, m = 1, l = 1, dt = 0.05`.
//! Reset: `th ~ U(-pi, pi)`, `thdot ~ U(-1, 1)`. Dynamics are computed in `f64` like numpy.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::rng::Rng;
use crate::vec_env::{ActionSpace, Actions, StepOut, VecEnv};

/// Maximum speed.
pub const MAX_SPEED: f64 = 8.0;
/// Maximum torque.
pub const MAX_TORQUE: f64 = 2.0;
/// Time step.
pub const DT: f64 = 0.05;
/// Gravity (gymnasium's default `g=10.0`).
pub const G: f64 = 10.0;
/// Mass.
pub const M: f64 = 1.0;
/// Length.
pub const L: f64 = 1.0;
/// `TimeLimit` of `Pendulum-v1`.
pub const MAX_EPISODE_STEPS: u32 = 200;

/// `((x + pi) % (2 pi)) - pi` with Python's floored modulo.
pub fn angle_normalize(x: f64) -> f64 {
    use std::f64::consts::PI;
    (x + PI).rem_euclid(2.0 * PI) - PI
}

/// One pendulum step from `(th, thdot)` with torque `u` (clipped): `(new_th, new_thdot, reward)`.
pub fn pendulum_step(th: f64, thdot: f64, u: f64) -> (f64, f64, f64) {
    let u = u.clamp(-MAX_TORQUE, MAX_TORQUE);
    let costs = angle_normalize(th).powi(2) + 0.1 * thdot * thdot + 0.001 * u * u;
    let newthdot = thdot + (3.0 * G / (2.0 * L) * th.sin() + 3.0 / (M * L * L) * u) * DT;
    let newthdot = newthdot.clamp(-MAX_SPEED, MAX_SPEED);
    let newth = th + newthdot * DT;
    (newth, newthdot, -costs)
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct One {
    th: f64,
    thdot: f64,
    t: u32,
    rng: Rng,
}

impl One {
    fn reset(&mut self) {
        self.th = self
            .rng
            .uniform_range(-std::f64::consts::PI, std::f64::consts::PI);
        self.thdot = self.rng.uniform_range(-1.0, 1.0);
        self.t = 0;
    }
    fn write_obs(&self, o: &mut [f32]) {
        o[0] = self.th.cos() as f32;
        o[1] = self.th.sin() as f32;
        o[2] = self.thdot as f32;
    }
}

/// `n` independent `Pendulum-v1` environments.
#[derive(Clone, Debug)]
pub struct Pendulum {
    envs: Vec<One>,
}

impl Pendulum {
    /// `n` pendulums (call [`VecEnv::reset`] before stepping).
    pub fn new(n: usize) -> Self {
        let envs = (0..n)
            .map(|_| One {
                th: 0.0,
                thdot: 0.0,
                t: 0,
                rng: Rng::new(0),
            })
            .collect();
        Self { envs }
    }
}

impl VecEnv for Pendulum {
    fn num_envs(&self) -> usize {
        self.envs.len()
    }
    fn obs_dim(&self) -> usize {
        3
    }
    fn action_space(&self) -> ActionSpace {
        ActionSpace::Continuous {
            low: vec![-MAX_TORQUE as f32],
            high: vec![MAX_TORQUE as f32],
        }
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        for (i, e) in self.envs.iter_mut().enumerate() {
            e.rng = Rng::derive(seed, i as u64);
            e.reset();
            e.write_obs(&mut obs[3 * i..3 * i + 3]);
        }
    }
    fn step(&mut self, actions: Actions<'_>, out: &mut StepOut) {
        let Actions::Continuous(a) = actions else {
            panic!("Pendulum takes continuous actions");
        };
        for (i, e) in self.envs.iter_mut().enumerate() {
            let (th, thdot, r) = pendulum_step(e.th, e.thdot, a[i] as f64);
            e.th = th;
            e.thdot = thdot;
            e.t += 1;
            out.reward[i] = r as f32;
            out.terminated[i] = false;
            out.truncated[i] = e.t >= MAX_EPISODE_STEPS;
            out.duration[i] = 1.0;
            e.write_obs(&mut out.final_obs[3 * i..3 * i + 3]);
            if out.truncated[i] {
                e.reset();
            }
            e.write_obs(&mut out.obs[3 * i..3 * i + 3]);
        }
    }
    fn save_state(&self) -> Option<Value> {
        serde_json::to_value(&self.envs).ok()
    }
    fn load_state(&mut self, state: &Value) -> Result<(), String> {
        self.envs = super::load_envs(state, self.envs.len(), "pendulums")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_matches_the_published_equations_by_hand() {
        // th = 1, thdot = 0.5, u = 1.5:
        // cost = 1 + 0.1 * 0.25 + 0.001 * 2.25 = 1.02725
        // newthdot = 0.5 + (15 sin 1 + 3 * 1.5) * 0.05 = 0.5 + (12.62206... + 4.5) * 0.05
        let (th, thdot, r) = pendulum_step(1.0, 0.5, 1.5);
        let sin1 = 0.841_470_984_807_896_5_f64;
        let want_thdot = 0.5 + (15.0 * sin1 + 4.5) * 0.05;
        assert!((r - (-1.02725)).abs() < 1e-12, "{r}");
        assert!((thdot - want_thdot).abs() < 1e-12);
        assert!((thdot - 1.356_103_238_6).abs() < 1e-9);
        assert!((th - (1.0 + want_thdot * 0.05)).abs() < 1e-12);
        // Torque is clipped to 2 and speed to 8; angles are normalised in the cost only.
        // th = 1 + 2 pi: 7.9 + (15 sin 1 + 3 * 2) * 0.05 = 8.83 > 8; the cost sees th = 1.
        let (_, thdot, r) = pendulum_step(1.0 + 2.0 * std::f64::consts::PI, 7.9, 100.0);
        assert_eq!(thdot, 8.0);
        assert!((r + (1.0 + 0.1 * 7.9 * 7.9 + 0.001 * 4.0)).abs() < 1e-9, "{r}");
    }

    #[test]
    fn truncates_at_200_and_auto_resets() {
        let mut env = Pendulum::new(2);
        let mut obs = vec![0.0; 6];
        env.reset(3, &mut obs);
        for o in obs.chunks(3) {
            assert!(((o[0] * o[0] + o[1] * o[1]) - 1.0).abs() < 1e-6 && o[2].abs() <= 1.0);
        }
        let mut out = StepOut::new(2, 3);
        for t in 1..=200 {
            env.step(Actions::Continuous(&[0.0, 0.0]), &mut out);
            assert_eq!(out.truncated[0], t == 200);
            assert!(!out.terminated[0]);
            if t < 200 {
                assert_eq!(out.obs, out.final_obs);
            }
        }
        assert_ne!(out.obs, out.final_obs);
        assert_eq!(env.envs[0].t, 0);
    }
}
