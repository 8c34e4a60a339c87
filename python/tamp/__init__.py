"""tamp: the batched all-way-stop road world of Paxton et al. (IROS 2017), its LTL rules and
its learned options, as Gymnasium environments stepped in Rust.

    import tamp
    envs = tamp.make_vec("stopped-car", num_envs=4096, seed=0)   # gymnasium.vector.VectorEnv
    env = tamp.make("stopped-car", render_mode="rgb_array")       # gymnasium.Env

Environments (``tamp.env_names()``):

- the scenarios of ``configs/scenarios.toml`` (``no-stopped-car`` and ``stopped-car``, the
  paper's two test environments; ``full-task``, the high level's training world; or any
  scenario of a file given as ``scenarios=``): the ego's control ``[a, psi_dot]`` each tick,
  the engine's reward;
- ``option/<Name>`` (``option/Stop``, ...): one option's training worlds, its goal, its
  training failures and its time limit, the reward it was trained with;
- ``high-level``: the paper's high-level task, ``Discrete(8)`` over the shipped options (or
  ``options=``/``policies=``), one option run per step (SMDP reward; ticks in
  ``info["duration"]``).

Observations are the 96 features of SPEC section 8 (float32), named in order by
``FEATURE_NAMES``.
"""

from __future__ import annotations

import gymnasium as _gym

from . import _native
from ._native import FEATURE_NAMES, FEATURES, OPTIONS, PREDICATES
from .env import TampEnv
from .vector import TampVectorEnv
from . import ltl, policies

__version__ = _native.VERSION

__all__ = [
    "FEATURE_NAMES",
    "FEATURES",
    "OPTIONS",
    "PREDICATES",
    "TampEnv",
    "TampVectorEnv",
    "env_names",
    "ltl",
    "make",
    "make_vec",
    "policies",
]


def env_names(scenarios: str | None = None) -> list[str]:
    """Every environment name ``make`` and ``make_vec`` take (with a scenario file's names
    when ``scenarios`` is given)."""
    names = [n for n, _ in _native.scenario_names(scenarios)]
    return names + [f"option/{o}" for o in OPTIONS] + ["high-level"]


def make_vec(env: str, num_envs: int, seed: int = 0, autoreset_mode="next_step", **kwargs) -> TampVectorEnv:
    """``num_envs`` worlds of ``env`` stepped together in Rust (see ``TampVectorEnv``)."""
    return TampVectorEnv(env, num_envs, seed=seed, autoreset_mode=autoreset_mode, **kwargs)


def make(env: str, render_mode: str | None = None, **kwargs) -> TampEnv:
    """One world of ``env`` as a ``gymnasium.Env`` (see ``TampEnv``)."""
    return TampEnv(env, render_mode=render_mode, **kwargs)


# Registered ids: gymnasium.make("tamp/StoppedCar-v0") and friends.
_IDS = {
    "tamp/NoStoppedCar-v0": "no-stopped-car",
    "tamp/StoppedCar-v0": "stopped-car",
    "tamp/FullTask-v0": "full-task",
    "tamp/HighLevel-v0": "high-level",
}
_IDS.update({f"tamp/Option{o}-v0": f"option/{o}" for o in OPTIONS})

for _id, _name in _IDS.items():
    if _id not in _gym.registry:
        _gym.register(
            id=_id,
            entry_point="tamp.env:TampEnv",
            kwargs={"env": _name},
            vector_entry_point="tamp.vector:TampVectorEnv",
        )
