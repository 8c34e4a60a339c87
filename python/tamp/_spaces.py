"""Spaces and argument checks shared by the single and the vector environment."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from . import _native

OBSERVATION = spaces.Box(-np.inf, np.inf, shape=(_native.FEATURES,), dtype=np.float32)


def action_space(worlds) -> spaces.Space:
    if worlds.action_kind == "discrete":
        return spaces.Discrete(worlds.action_dim)
    low, high = worlds.action_bounds
    return spaces.Box(np.array(low, np.float32), np.array(high, np.float32), dtype=np.float32)


_MODES = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}


def autoreset_mode(mode) -> AutoresetMode:
    """Gymnasium's ``AutoresetMode`` from itself, its value ("NextStep") or our names."""
    if isinstance(mode, AutoresetMode):
        return mode
    names = {v: k for k, v in _MODES.items()}
    if mode in names:
        return names[mode]
    try:
        return AutoresetMode(mode)
    except ValueError:
        raise ValueError(
            f"autoreset_mode {mode!r}: expected an AutoresetMode or one of {sorted(names)}"
        ) from None


def native_mode(mode: AutoresetMode) -> str:
    return _MODES[mode]


def check_seed(seed) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, (bool, float)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"seed must be in [0, 2**64), got {seed}")
    return int(seed)


def readonly(views: dict) -> dict:
    """The native buffers as read-only arrays: they are overwritten by every step."""
    for a in views.values():
        a.flags.writeable = False
    return views
