"""Replay a recorded episode in Python and run shipped actors on its features.

    python python/examples/replay_actors.py EPISODE.mcap [--from 15.0] [--to 16.5]
        [--policies wait,follow] [--sensitivity wait]

EPISODE.mcap is a `tamp plan ... --record` (or `tamp sim ... --record`) recording of a scenario
world. The world is rebuilt from the recording's run info (scenario, seed, world index) with
`tamp.make_vec` and driven by the recorded controls; every tick's reward is checked against the
recording's, so the features are the ones the planner's options saw. Each tick of the window
prints the control that was applied next and what each named policy outputs on those features.
`--sensitivity NAME` also sets each nonzero input to zero, one at a time, and lists those that
move NAME's psi_dot by more than 0.05 (docs/options.md, "What the pure Wait reads at that
move-off"). Needs the `mcap` package (`pip install mcap`), which tamp itself does not.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from mcap.reader import make_reader

import tamp

NAMES = tamp.FEATURE_NAMES  # the observation's columns, named by the engine (SPEC 8)


def read(path: str):
    info, ego = None, {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=["/run/info", "/ego/state"]):
            data = json.loads(message.data)
            if channel.topic == "/run/info":
                info = data
            else:
                ego[data["tick"]] = data
    if info is None or not ego:
        raise SystemExit(f"{path}: no /run/info or /ego/state messages")
    return info, [ego[t] for t in sorted(ego)]


def replay(info, ego):
    """The features before each tick's control, `[ticks, 96]`, from the recorded controls."""
    world = int(info["world"])
    envs = tamp.make_vec(info["scenario"], world + 1)
    obs, _ = envs.reset(seed=int(info["seed"]))
    features = [np.array(obs[world])]
    action = np.zeros((world + 1, 2), np.float32)
    for state in ego[1:]:
        action[world] = [state["a"], state["psi_dot"]]
        obs, reward, _, _, _ = envs.step(action)
        if not state["done"] and abs(float(reward[world]) - state["reward"]) > 1e-4:
            raise SystemExit(f"tick {state['tick']}: reward {reward[world]} against the recording's {state['reward']}")
        features.append(np.array(obs[world]))
        if state["done"]:
            break
    return np.stack(features)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recording")
    ap.add_argument("--from", dest="start", type=float, default=0.0, help="s")
    ap.add_argument("--to", dest="end", type=float, default=1e9, help="s")
    ap.add_argument("--policies", default="wait,follow", help="shipped stems or exported files")
    ap.add_argument("--sensitivity", default=None, help="a policy of --policies")
    args = ap.parse_args()
    info, ego = read(args.recording)
    features = replay(info, ego)
    policies = {name: tamp.policies.load(name) for name in args.policies.split(",")}
    print(f"{info['scenario']} seed {info['seed']} world {info['world']}: replayed {len(features) - 1} ticks")
    for t in range(len(features) - 1):
        state, applied = ego[t], ego[t + 1]
        if not args.start <= state["time_s"] <= args.end:
            continue
        outputs = "  ".join(f"{n} {np.round(p(features[t]), 2)}" for n, p in policies.items())
        print(
            f"t {state['time_s']:5.1f} s  v {state['v']:.2f}  psi {state['psi']:+.2f}  cy {state['cy']:.2f}  "
            f"applied ({applied['a']:+.2f}, {applied['psi_dot']:+.2f})  {outputs}"
        )
        if args.sensitivity:
            p = policies[args.sensitivity]
            base = p(features[t])
            for j in np.flatnonzero(features[t]):
                x = features[t].copy()
                x[j] = 0.0
                d = p(x)[1] - base[1]
                if abs(d) > 0.05:
                    print(f"      {NAMES[j]} = {features[t][j]:+.3f} set to 0: psi_dot moves by {d:+.2f}")


if __name__ == "__main__":
    main()
