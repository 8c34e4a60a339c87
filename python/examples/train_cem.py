"""Train a small policy from Python on tamp's vector env: the cross-entropy method over a
linear-tanh controller for an option's training worlds (by default Left: change to the left
lane within 21 m, without leaving the road or hitting anyone), in pure numpy. Every candidate of a generation drives its own slice of one
vector env, so a generation is one batched rollout.

    python python/examples/train_cem.py [--env option/Left] [--generations 100] [--population 48]

Prints each generation's mean return and goal rate of its best candidates and, at the end,
the learned policy's goal rate on held-out worlds next to the shipped DDPG Stop's.
"""

from __future__ import annotations

import argparse

import numpy as np

import tamp

def rollout(envs, seed: int, act) -> tuple[np.ndarray, np.ndarray]:
    """One episode of every world (no autoreset): its return, and whether it reached the goal."""
    obs, _ = envs.reset(seed=seed)
    n = envs.num_envs
    ret = np.zeros(n, np.float64)
    outcome = np.zeros(n, np.uint8)
    for _ in range(400):
        obs, r, term, trunc, info = envs.step(act(obs))
        live = outcome == 0
        ret[live] += r[live]
        ended = (term | trunc) & live
        outcome[ended] = np.maximum(info["reason"][ended], 1)
        if (outcome > 0).all():
            break
    return ret, outcome == envs.reason_names.index("goal")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="option/Left", help="an option's worlds, option/<Name>")
    ap.add_argument("--generations", type=int, default=100)
    ap.add_argument("--population", type=int, default=48)
    ap.add_argument("--worlds", type=int, default=16, help="training worlds per candidate")
    ap.add_argument("--elite", type=float, default=0.2)
    ap.add_argument("--init-std", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    P, E, F = a.population, a.worlds, tamp.FEATURES
    envs = tamp.make_vec(a.env, P * E, seed=0, autoreset_mode="disabled", copy=False)
    low, high = envs.single_action_space.low, envs.single_action_space.high
    mid, half = (high + low) / 2, (high - low) / 2
    dim = F * 2 + 2  # W [F, 2] and b [2]
    mean, std = np.zeros(dim, np.float32), np.full(dim, a.init_std, np.float32)

    def controls(theta: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """theta [P, dim], obs [P * E, F] -> controls [P * E, 2] within the bounds."""
        w, b = theta[:, : F * 2].reshape(-1, F, 2), theta[:, F * 2 :]
        z = np.einsum("pef,pfa->pea", obs.reshape(len(theta), -1, F), w) + b[:, None, :]
        return (mid + half * np.tanh(z)).reshape(-1, 2).astype(np.float32)

    n_elite = max(2, int(a.elite * P))
    for g in range(a.generations):
        theta = (mean + std * rng.standard_normal((P, dim))).astype(np.float32)
        # Fresh training worlds each generation (seeds 1000+): no candidate sees the test seed.
        ret, goal = rollout(envs, 1000 + g, lambda o: controls(theta, o))
        score = ret.reshape(P, E).mean(axis=1)
        elite = np.argsort(score)[-n_elite:]
        mean = theta[elite].mean(axis=0)
        std = theta[elite].std(axis=0) + 0.02
        print(
            f"generation {g:2d}: mean return {score.mean():8.1f}, elite {score[elite].mean():8.1f}, "
            f"elite goal rate {goal.reshape(P, E)[elite].mean():.2f}"
        )

    test = tamp.make_vec(a.env, 256, seed=0, autoreset_mode="disabled", copy=False)
    ret, goal = rollout(test, 7, lambda o: controls(mean[None], o))
    shipped = tamp.policies.load(a.env.removeprefix("option/").lower())
    ret_s, goal_s = rollout(test, 7, shipped)
    print(f"held-out worlds: CEM linear policy goal rate {goal.mean():.2f} (return {ret.mean():.1f}); "
          f"shipped DDPG policy {goal_s.mean():.2f} (return {ret_s.mean():.1f})")


if __name__ == "__main__":
    main()
