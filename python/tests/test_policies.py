"""Shipped policies as numpy networks, against the Rust forward pass and on their own worlds."""

import numpy as np
import pytest

import tamp


def test_every_shipped_policy_matches_the_rust_forward():
    names = tamp.policies.names()
    assert {"default", "stop", "high_level"} <= set(names)
    env = tamp.make_vec("full-task", 64, seed=0)
    obs, _ = env.reset(seed=0)
    for name in names:
        p = tamp.policies.load(name)
        assert p.widths[0] == 96
        # float32 sums in another order: agree to 2e-5 of the largest output (pre-tanh sums of
        # a few hundred terms cancel).
        ref = p.rust(obs)
        tol = 2e-5 * max(1.0, float(np.abs(ref).max()))
        np.testing.assert_allclose(p(obs), ref, rtol=1e-5, atol=tol)
        np.testing.assert_allclose(p(obs[3]), ref[3], rtol=1e-5, atol=tol)


def test_the_stop_option_stops_in_its_own_worlds():
    # The shipped Stop reaches its goal in 100% of its held-out worlds (docs/options.md); from
    # Python, through the vector env, it must still succeed almost everywhere.
    n = 64
    env = tamp.make_vec("option/Stop", n, seed=0, autoreset_mode="disabled", copy=False)
    stop = tamp.policies.load("stop")
    obs, _ = env.reset(seed=12345)
    outcome = np.zeros(n, np.uint8)
    for _ in range(400):
        obs, r, term, trunc, info = env.step(stop(obs))
        new = (term | trunc) & (outcome == 0)
        outcome[new] = info["reason"][new]
        if (outcome > 0).all():
            break
    names = env.reason_names
    assert (outcome > 0).all()
    assert (outcome == names.index("goal")).mean() >= 0.9


def test_unknown_policy_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match="no policy"):
        tamp.policies.load("nobody")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match="bad.safetensors"):
        tamp.policies.load(str(bad))
    with pytest.raises(ValueError, match="features"):
        tamp.policies.load("stop")(np.zeros(5, np.float32))
