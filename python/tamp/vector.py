"""``TampVectorEnv``: a ``gymnasium.vector.VectorEnv`` over ``num_envs`` worlds stepped
together in Rust (rayon over chunks of 8 worlds; the GIL is released while they step)."""

from __future__ import annotations

from typing import Any

import numpy as np
import gymnasium as gym
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from . import _native
from ._spaces import OBSERVATION, action_space, check_seed, native_mode, readonly
from ._spaces import autoreset_mode as as_mode


class TampVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` worlds of ``env`` (``tamp.env_names()``).

    World ``w`` of seed ``s`` is the same world as index ``w`` of the Rust ``WorldBatch`` of
    seed ``s``, bit for bit, whatever the batch size or thread count. ``reset(seed=s)``
    restarts every world at (s, w, episode 0); ``reset()`` starts each world's next episode.

    Autoreset (``metadata["autoreset_mode"]``) follows Gymnasium: ``NEXT_STEP`` (default)
    resets an ended world on the following step, which ignores its action and reports reward
    0; ``SAME_STEP`` resets it in the ending step, the terminal observation in
    ``infos["final_obs"]`` (a ``[num_envs, 96]`` array, rows valid where
    ``infos["_final_obs"]``); ``DISABLED`` leaves it for ``reset(options={"reset_mask": m})``.

    ``infos`` holds, per world: ``reason`` (uint8 codes of ``reason_names``: how the episode
    that ended in this step ended, 0 while it runs), ``predicates`` (``[num_envs, 11]`` bool,
    ``tamp.PREDICATES``), ``verdicts`` (``[num_envs, len(rule_names)]`` uint8 LTL3 verdicts of
    the rules: 0 accept, 1 reject, 2 undecided) and, for the high level, ``duration`` (ticks
    the option ran).

    ``copy=False`` returns the native buffers themselves (read-only numpy views, no copy):
    the next ``step`` or ``reset`` overwrites them, so copy what you keep. ``copy=True`` (the
    default) returns fresh arrays, as Gymnasium's own vector environments do.

    Other keywords: ``engine_config`` (a path like ``configs/engine.toml``), ``scenarios`` (a
    path like ``configs/scenarios.toml``), ``train_config`` (the option worlds' training
    rewards, default ``configs/train/paper.toml``), ``options`` ("learned", "residual",
    "base", "simple": the high level's option set), ``policies`` (a directory of exported
    option policies in place of the shipped ones), ``option_ticks`` (the high level's ticks
    per option, default 10 = 1 s).
    """

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        env: str,
        num_envs: int,
        seed: int = 0,
        autoreset_mode=AutoresetMode.NEXT_STEP,
        copy: bool = True,
        render_mode: str | None = None,
        engine_config: str | None = None,
        scenarios: str | None = None,
        train_config: str | None = None,
        options: str = "learned",
        policies: str | None = None,
        option_ticks: int | None = None,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: only 'rgb_array' is supported")
        mode = as_mode(autoreset_mode)
        seed = check_seed(seed)
        self._worlds = _native.Worlds(
            env,
            int(num_envs),
            0 if seed is None else seed,
            native_mode(mode),
            engine_config,
            scenarios,
            train_config,
            options,
            policies,
            option_ticks,
        )
        self._views = readonly(self._worlds.views())
        self._copy = bool(copy)
        self.env_name = env
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.single_observation_space = OBSERVATION
        self.single_action_space = action_space(self._worlds)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.rule_names = list(self._worlds.rule_names)
        self.reason_names = list(self._worlds.reason_names)
        self.option_names = list(self._worlds.option_names)
        self.dt = self._worlds.dt
        self._discrete = self._worlds.action_kind == "discrete"
        self._mode = mode

    def _out(self, a: np.ndarray) -> np.ndarray:
        return a.copy() if self._copy else a

    def _infos(self) -> dict[str, Any]:
        v = self._views
        infos = {
            "reason": self._out(v["reason"]),
            "predicates": self._out(v["predicates"]),
            "verdicts": self._out(v["verdicts"]),
        }
        if "duration" in v:
            infos["duration"] = self._out(v["duration"])
        return infos

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        seed = check_seed(seed)
        super().reset(seed=seed)
        mask = None
        if options is not None:
            unknown = set(options) - {"reset_mask"}
            if unknown:
                raise ValueError(f"reset options {sorted(unknown)}: only 'reset_mask' is known")
            if "reset_mask" in options:
                mask = np.ascontiguousarray(options["reset_mask"], dtype=bool)
                if mask.shape != (self.num_envs,):
                    raise ValueError(f"reset_mask has shape {mask.shape}, expected ({self.num_envs},)")
        self._worlds.reset(seed, mask)
        return self._out(self._views["obs"]), self._infos()

    def step(self, actions):
        if self._discrete:
            a = np.asarray(actions)
            if not np.issubdtype(a.dtype, np.integer):
                raise ValueError(f"actions must be option indices (integers), got dtype {a.dtype}")
            a = np.ascontiguousarray(a, dtype=np.int64)
        else:
            a = np.ascontiguousarray(actions, dtype=np.float32)
        self._worlds.step(a)
        v = self._views
        infos = self._infos()
        if self._mode == AutoresetMode.SAME_STEP:
            ended = v["terminated"] | v["truncated"]
            infos["final_obs"] = self._out(v["final_obs"])
            infos["_final_obs"] = ended
        return (
            self._out(v["obs"]),
            self._out(v["reward"]),
            self._out(v["terminated"]),
            self._out(v["truncated"]),
            infos,
        )

    def render(self, w: int = 0, scale: float = 6.0) -> np.ndarray:
        """World ``w`` top down, ``[H, W, 3]`` uint8."""
        return self._worlds.render(int(w), float(scale))

    def time_native(self, steps: int, action=(0.0, 0.0), choice: int = 0) -> float:
        """Seconds for ``steps`` steps of a fixed action looped in Rust (benchmarks)."""
        return self._worlds.time_steps(int(steps), [float(action[0]), float(action[1])], int(choice))

    def episode_ticks(self) -> tuple[np.ndarray, np.ndarray]:
        """Per world: ticks since its episode started, and its episode number."""
        ticks, episodes = self._worlds.episode_ticks()
        return np.array(ticks, np.uint32), np.array(episodes, np.uint32)

    def close_extras(self, **kwargs):
        self._views = {}
        self._worlds = None
