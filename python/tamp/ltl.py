"""LTL monitors: a formula (Spot syntax) compiled once to its minimal three-valued (LTL3)
monitor, then run over traces of atom valuations.

    m = tamp.ltl.Monitor("G(a -> F b)", atoms=["a", "b"])
    m.verdicts(trace)            # trace [T, 2] bool -> [T] uint8
    m.verdicts(traces)           # [B, T, 2] -> [B, T]

Verdict codes: ``ACCEPT`` (0: every continuation satisfies the formula), ``REJECT`` (1: every
continuation violates it), ``UNDECIDED`` (2). A formula that does not parse raises
``ValueError`` whose message points a caret at the offending column.
"""

from __future__ import annotations

import numpy as np

from . import _native

ACCEPT, REJECT, UNDECIDED = 0, 1, 2
NAMES = ("accept", "reject", "undecided")


class Monitor:
    """``formula`` over the atoms ``atoms`` (the columns of a trace, in order)."""

    def __init__(self, formula: str, atoms):
        if isinstance(atoms, str):
            raise ValueError("atoms must be a list of names, not one string")
        self._m = _native.Monitor(str(formula), [str(a) for a in atoms])

    @property
    def formula(self) -> str:
        return self._m.formula

    @property
    def atoms(self) -> list[str]:
        return list(self._m.atoms)

    @property
    def propositions(self) -> list[str]:
        """The atoms the formula uses."""
        return list(self._m.propositions)

    @property
    def num_states(self) -> int:
        return self._m.num_states

    def to_hoa(self) -> str:
        """The monitor automaton in the HOA format."""
        return self._m.to_hoa()

    def verdicts(self, trace) -> np.ndarray:
        """The verdict after each prefix: ``[T, atoms]`` -> ``[T]`` or ``[B, T, atoms]`` ->
        ``[B, T]`` (uint8)."""
        t = np.asarray(trace)
        if t.dtype != bool:
            if not (np.issubdtype(t.dtype, np.integer) and np.isin(t, (0, 1)).all()):
                raise ValueError("a trace holds booleans (or 0/1)")
            t = t.astype(bool)
        if t.ndim == 2:
            return self._m.verdicts_batch(np.ascontiguousarray(t[None]))[0]
        if t.ndim == 3:
            return self._m.verdicts_batch(np.ascontiguousarray(t))
        raise ValueError(f"a trace is [T, atoms] or a batch [B, T, atoms], got shape {t.shape}")

    def __repr__(self) -> str:
        return f"Monitor({self.formula!r}, atoms={self.atoms!r}, states={self.num_states})"
