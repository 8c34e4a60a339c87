"""The single environment: Gymnasium's checker, registered ids, frames."""

import numpy as np
import pytest
import gymnasium as gym
from gymnasium.utils.env_checker import check_env

import tamp


@pytest.mark.parametrize("name", ["stopped-car", "no-stopped-car", "option/Left", "high-level"])
def test_gymnasium_env_checker_passes(name):
    env = tamp.make(name, render_mode="rgb_array")
    check_env(env, skip_render_check=False)


def test_registered_ids_make_the_env():
    env = gym.make("tamp/StoppedCar-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=3)
    assert obs.shape == (96,) and info["reason"] == "running"
    vec = gym.make_vec("tamp/NoStoppedCar-v0", num_envs=4, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (4, 96)


def test_frames_show_the_world():
    env = tamp.make("stopped-car", render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    assert f0.dtype == np.uint8 and f0.ndim == 3 and f0.shape[2] == 3
    for _ in range(20):
        env.step(np.array([2.0, 0.0], np.float32))
    f1 = env.render()
    assert f1.shape == f0.shape and (f1 != f0).any(), "the ego moved"
    # The ego is drawn in its colour somewhere in the frame (blue-ish).
    blue = (f1[..., 2] > 180) & (f1[..., 0] < 100)
    assert blue.sum() > 20


def test_episode_runs_to_an_end_and_reset_starts_the_next():
    env = tamp.make("no-stopped-car")
    obs, _ = env.reset(seed=1)
    first = obs.copy()
    for t in range(700):
        obs, r, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        if term or trunc:
            break
    assert term or trunc
    assert info["reason"] in env.reason_names and info["reason"] != "running"
    obs, _ = env.reset()
    assert obs.tobytes() != first.tobytes(), "the next episode is another world"
    obs, _ = env.reset(seed=1)
    assert obs.tobytes() == first.tobytes()
