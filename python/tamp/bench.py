"""``python -m tamp.bench``: vector steps per second from Python against the same loop in
Rust, in one process (the Python path's overhead: argument checks, the GIL, numpy views).

    python -m tamp.bench [--env stopped-car] [--worlds 4096] [--steps 200] [--rounds 5]

Both paths step the same ``TampVectorEnv`` with a fixed control and write the same outputs
and infos; each figure is the best of ``--rounds`` alternating rounds (the machine is noisy).
Threads: rayon's pool, ``RAYON_NUM_THREADS`` (default: every core). With highway-env installed
it also times ``intersection-v0`` (simulation ticks per second on this one Python thread) and
prints the per-core ratio. The last line is ``python_rust_ratio: R`` (Python / Rust).
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np

import tamp


def python_rate(env, steps: int, action: np.ndarray) -> float:
    t = time.perf_counter()
    for _ in range(steps):
        env.step(action)
    return steps * env.num_envs / (time.perf_counter() - t)


def rust_rate(env, steps: int, action) -> float:
    return steps * env.num_envs / env.time_native(steps, action)


def highway_ticks_per_s(seconds: float) -> float | None:
    """Simulation ticks per second of highway-env's intersection-v0, or None without it."""
    try:
        import gymnasium as gym
        import highway_env  # noqa: F401
    except ImportError:
        return None
    with warnings.catch_warnings():
        # The environment the figures name; highway-env suggests its v1.
        warnings.simplefilter("ignore", DeprecationWarning)
        env = gym.make("intersection-v0")
    env.reset(seed=0)
    cfg = env.unwrapped.config
    ticks_per_step = max(1, int(cfg["simulation_frequency"] // cfg["policy_frequency"]))
    action = env.action_space.sample()
    steps, t = 0, time.perf_counter()
    while time.perf_counter() - t < seconds:
        _, _, term, trunc, _ = env.step(action)
        steps += 1
        if term or trunc:
            env.reset()
    return steps * ticks_per_step / (time.perf_counter() - t)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m tamp.bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="stopped-car")
    ap.add_argument("--worlds", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--highway-seconds", type=float, default=5.0)
    a = ap.parse_args(argv)
    if a.worlds < 1 or a.steps < 1 or a.rounds < 1:
        ap.error("--worlds, --steps and --rounds must be positive")
    threads = int(os.environ.get("RAYON_NUM_THREADS") or os.cpu_count() or 1)
    # Full throttle, straight: worlds end (collisions, violations, the goal) and autoreset, as
    # in training.
    control = (1.0, 0.0)
    fast = tamp.make_vec(a.env, a.worlds, seed=0, copy=False)
    copying = tamp.make_vec(a.env, a.worlds, seed=0, copy=True)
    if fast.option_names:
        action = np.zeros(a.worlds, np.int64)
    else:
        action = np.tile(np.array([control], np.float32), (a.worlds, 1))
    for env in (fast, copying):
        env.reset(seed=0)
        python_rate(env, 10, action)
    py, py_copy, rs = 0.0, 0.0, 0.0
    for _ in range(a.rounds):
        rs = max(rs, rust_rate(fast, a.steps, control))
        py = max(py, python_rate(fast, a.steps, action))
        py_copy = max(py_copy, python_rate(copying, a.steps, action))
    print(f"env {a.env}, {a.worlds} worlds, {threads} threads, best of {a.rounds} x {a.steps} steps")
    print(f"rust loop:             {rs / 1e6:8.3f} M world-steps/s ({rs / threads / 1e6:.3f} M per core)")
    print(f"python, copy=False:    {py / 1e6:8.3f} M world-steps/s ({py / rs:.3f} of rust)")
    print(f"python, copy=True:     {py_copy / 1e6:8.3f} M world-steps/s ({py_copy / rs:.3f} of rust)")
    hw = highway_ticks_per_s(a.highway_seconds)
    if hw is None:
        print("highway-env: not installed (pip install highway-env to time intersection-v0 here)")
    else:
        print(f"highway-env intersection-v0: {hw:,.0f} simulation ticks/s on one core")
        print(f"tamp per core / highway-env: {rs / threads / hw:,.0f}x")
    print(f"python_rust_ratio: {py / rs:.3f}")


if __name__ == "__main__":
    main()
