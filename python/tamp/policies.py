"""The shipped policies (``configs/pretrained``, compiled into the extension) as numpy
networks: ``tamp.policies.load("stop")(obs)`` gives the Stop option's control
``[a, psi_dot]`` for a ``[96]`` or ``[B, 96]`` float32 observation, as the Rust actor does.

``names()`` lists the shipped stems (the eight options, their residual versions, the high
levels' Q-networks, the end-to-end baselines); ``load`` also takes a path to a file written
by ``tamp export``.
"""

from __future__ import annotations

import numpy as np

from . import _native


def names() -> list[str]:
    return list(_native.pretrained())


class Policy:
    """A ReLU MLP in PyTorch's layout; the output is ``offset + scale * tanh(z)`` (actors) or
    ``z`` (Q-networks)."""

    def __init__(self, name: str):
        weights, biases, output, scale, offset = _native.policy(str(name))
        self.name = str(name)
        self.weights = [np.asarray(w, np.float32) for w in weights]
        self.biases = [np.asarray(b, np.float32) for b in biases]
        self.output = output
        self.scale = np.asarray(scale, np.float32)
        self.offset = np.asarray(offset, np.float32)

    @property
    def widths(self) -> list[int]:
        return [self.weights[0].shape[1]] + [w.shape[0] for w in self.weights]

    def __call__(self, obs) -> np.ndarray:
        x = np.asarray(obs, np.float32)
        if x.shape[-1] != self.widths[0]:
            raise ValueError(f"observation has {x.shape[-1]} features, the policy takes {self.widths[0]}")
        n = len(self.weights)
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = x @ w.T + b
            if i + 1 < n:
                x = np.maximum(x, 0.0)
        if self.output == "tanh":
            x = self.offset + self.scale * np.tanh(x)
        return x.astype(np.float32, copy=False)

    def rust(self, obs) -> np.ndarray:
        """The Rust forward pass of the same policy (the reference ``__call__`` matches)."""
        x = np.atleast_2d(np.asarray(obs, np.float32))
        out = _native.policy_forward(self.name, np.ascontiguousarray(x))
        return out if np.ndim(obs) == 2 else out[0]

    def __repr__(self) -> str:
        return f"Policy({self.name!r}, widths={self.widths}, output={self.output!r})"


def load(name: str) -> Policy:
    """A shipped policy by stem ("default", "stop", "high_level", ...) or an exported file."""
    return Policy(name)
