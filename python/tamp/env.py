"""``TampEnv``: one world as a ``gymnasium.Env`` (registered as ``tamp/StoppedCar-v0`` and
friends), its frames from the top-down renderer of ``tamp render``."""

from __future__ import annotations

from typing import Any

import numpy as np
import gymnasium as gym

from . import _native
from ._spaces import OBSERVATION, action_space, check_seed, readonly


class TampEnv(gym.Env):
    """One world of ``env`` (``tamp.env_names()``); keywords as for ``TampVectorEnv``.

    ``reset(seed=s)`` starts world 0 of seed ``s`` (the vector env's world 0 of that seed);
    ``reset()`` its next episode. ``info`` holds ``reason`` (a name of ``reason_names``, or
    "running"), ``predicates`` (``[11]`` bool), ``verdicts`` (``[rules]`` uint8) and, for the
    high level, ``duration``. ``render()`` returns ``[H, W, 3]`` uint8 frames at
    ``render_scale`` pixels per metre.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, env: str, render_mode: str | None = None, render_scale: float = 6.0, **kwargs):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: only 'rgb_array' is supported")
        seed = check_seed(kwargs.pop("seed", 0))
        self._worlds = _native.Worlds(
            env,
            1,
            0 if seed is None else seed,
            "disabled",
            kwargs.pop("engine_config", None),
            kwargs.pop("scenarios", None),
            kwargs.pop("train_config", None),
            kwargs.pop("options", "learned"),
            kwargs.pop("policies", None),
            kwargs.pop("option_ticks", None),
        )
        if kwargs:
            raise ValueError(f"unknown keywords {sorted(kwargs)}")
        self._views = readonly(self._worlds.views())
        self.env_name = env
        self.render_mode = render_mode
        self.render_scale = float(render_scale)
        self.observation_space = OBSERVATION
        self.action_space = action_space(self._worlds)
        self.rule_names = list(self._worlds.rule_names)
        self.reason_names = list(self._worlds.reason_names)
        self.option_names = list(self._worlds.option_names)
        self._discrete = self._worlds.action_kind == "discrete"
        self._started = False
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self._worlds.dt)}

    def _info(self) -> dict[str, Any]:
        v = self._views
        info = {
            "reason": self.reason_names[int(v["reason"][0])],
            "predicates": v["predicates"][0].copy(),
            "verdicts": v["verdicts"][0].copy(),
        }
        if "duration" in v:
            info["duration"] = float(v["duration"][0])
        return info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        seed = check_seed(seed)
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset options {sorted(options)}: none are known")
        if seed is not None:
            self._worlds.reset(seed, None)
        elif self._started:
            self._worlds.reset(None, None)
        self._started = True
        return self._views["obs"][0].copy(), self._info()

    def step(self, action):
        if self._discrete:
            a = np.asarray(action)
            if a.shape != () or not np.issubdtype(a.dtype, np.integer):
                raise ValueError(f"action must be one option index, got {action!r}")
            a = np.array([int(a)], np.int64)
        else:
            a = np.ascontiguousarray(action, dtype=np.float32).reshape(1, -1)
        self._worlds.step(a)
        v = self._views
        return (
            v["obs"][0].copy(),
            float(v["reward"][0]),
            bool(v["terminated"][0]),
            bool(v["truncated"][0]),
            self._info(),
        )

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() without render_mode: make the env with render_mode='rgb_array'")
            return None
        return self._worlds.render(0, self.render_scale)
