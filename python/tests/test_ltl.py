"""LTL monitors against hand-computed LTL3 verdicts and a direct evaluator."""

import itertools

import numpy as np
import pytest

from tamp.ltl import ACCEPT, REJECT, UNDECIDED, Monitor

A, R, U = ACCEPT, REJECT, UNDECIDED


@pytest.mark.parametrize(
    "formula, trace, expected",
    [
        ("F a", [[0], [0], [1], [0]], [U, U, A, A]),
        ("G a", [[1], [1], [0], [1]], [U, U, R, R]),
        ("a", [[1], [0]], [A, A]),
        ("!a", [[1], [0]], [R, R]),
        ("X a", [[0], [1]], [U, A]),
        ("a U b", [[1, 0], [1, 0], [0, 1]], [U, U, A]),
        ("a U b", [[1, 0], [0, 0]], [U, R]),
        ("G(a -> F b)", [[1, 0], [0, 1], [1, 0]], [U, U, U]),
        ("G F a", [[1], [0], [1]], [U, U, U]),
        ("true", [[0]], [A]),
        ("false", [[0]], [R]),
    ],
)
def test_hand_computed_verdicts(formula, trace, expected):
    atoms = ["a", "b"][: len(trace[0])]
    m = Monitor(formula, atoms)
    assert m.verdicts(np.array(trace, bool)).tolist() == expected


def test_atoms_are_matched_by_name_not_position():
    m1 = Monitor("a U b", ["a", "b"])
    m2 = Monitor("a U b", ["b", "a", "c"])
    rng = np.random.default_rng(1)
    t = rng.random((5, 30, 2)) < 0.5
    t2 = np.stack([t[..., 1], t[..., 0], rng.random((5, 30)) < 0.5], axis=-1)
    assert (m1.verdicts(t) == m2.verdicts(t2)).all()


def bounded_safety_reject(trace_a):
    """G a: rejected exactly from the first tick where a is false."""
    out, bad = [], False
    for a in trace_a:
        bad = bad or not a
        out.append(R if bad else U)
    return out


def test_batch_equals_one_by_one_and_a_direct_evaluator():
    m = Monitor("G a", ["a"])
    for bits in itertools.product([False, True], repeat=6):
        t = np.array(bits, bool)[:, None]
        assert m.verdicts(t).tolist() == bounded_safety_reject(bits)
    rng = np.random.default_rng(0)
    traces = rng.random((16, 25, 2)) < 0.7
    m = Monitor("G(a -> X b)", ["a", "b"])
    batch = m.verdicts(traces)
    assert batch.shape == (16, 25) and batch.dtype == np.uint8
    for i in range(16):
        assert (batch[i] == m.verdicts(traces[i])).all()


def test_the_papers_rules_compile_over_the_world_predicates():
    import tamp

    rule = "G (in_stop_region -> (in_stop_region U has_stopped_in_stop_region))"
    m = Monitor(rule, tamp.PREDICATES)
    assert set(m.propositions) == {"in_stop_region", "has_stopped_in_stop_region"}
    i, s = tamp.PREDICATES.index("in_stop_region"), tamp.PREDICATES.index("has_stopped_in_stop_region")
    t = np.zeros((4, len(tamp.PREDICATES)), bool)
    t[1:, i] = True  # enters the stop region, never stops, then leaves it
    t[3, i] = False
    assert m.verdicts(t).tolist()[-1] == R
    t[2, s] = t[3, s] = True  # stops on tick 2 (sticky afterwards)
    assert R not in m.verdicts(t).tolist()


def test_errors_are_value_errors_with_a_caret():
    with pytest.raises(ValueError) as e:
        Monitor("G (a -> ", ["a"])
    assert "^" in str(e.value) and "column" in str(e.value)
    with pytest.raises(ValueError, match="not in atoms"):
        Monitor("a U c", ["a", "b"])
    with pytest.raises(ValueError, match="twice"):
        Monitor("a", ["a", "a"])
    m = Monitor("a", ["a", "b"])
    with pytest.raises(ValueError, match="atom columns"):
        m.verdicts(np.zeros((3, 1), bool))
    with pytest.raises(ValueError, match="shape"):
        m.verdicts(np.zeros(3, bool))
    with pytest.raises(ValueError, match="booleans"):
        m.verdicts(np.full((3, 2), 0.5))
