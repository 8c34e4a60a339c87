"""The vector environment: spaces, dtypes, seeding (bitwise), the three autoreset modes, infos."""

import os
import subprocess
import sys
import hashlib

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import tamp

ALL_ENVS = tamp.env_names()


def controls(n, t):
    """A fixed, world-dependent control sequence inside the bounds."""
    w = np.arange(n, dtype=np.float32)
    return np.stack([np.sin(0.1 * t + w) * 2.0, np.cos(0.07 * t + 0.3 * w) * 0.2], axis=1).astype(np.float32)


def actions(env, t):
    if env.option_names:
        return (np.arange(env.num_envs) + t) % len(env.option_names)
    return controls(env.num_envs, t)


def trajectory(env, steps, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs.copy()]
    for t in range(steps):
        obs, r, term, trunc, info = env.step(actions(env, t))
        out += [obs.copy(), r.copy(), term.copy(), trunc.copy(), info["reason"].copy()]
    return out


@pytest.mark.parametrize("name", ALL_ENVS)
def test_spaces_and_dtypes(name):
    n = 5
    env = tamp.make_vec(name, n, seed=1)
    obs, info = env.reset(seed=1)
    assert obs.shape == (n, tamp.FEATURES) and obs.dtype == np.float32
    assert env.observation_space.shape == (n, 96)
    assert env.single_observation_space.contains(obs[0])
    if name == "high-level":
        assert env.single_action_space.n == 8 and env.option_names[0] == "Default"
    else:
        assert env.single_action_space.shape == (2,)
        assert env.single_action_space.dtype == np.float32
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert obs.shape == (n, 96) and obs.dtype == np.float32
    assert r.shape == (n,) and r.dtype == np.float32
    assert term.dtype == bool and trunc.dtype == bool
    assert info["reason"].dtype == np.uint8 and info["reason"].shape == (n,)
    assert info["predicates"].shape == (n, len(tamp.PREDICATES)) and info["predicates"].dtype == bool
    assert info["verdicts"].shape == (n, len(env.rule_names))
    assert set(np.unique(info["verdicts"])) <= {0, 1, 2}
    assert np.isfinite(obs).all() and np.isfinite(r).all()


@pytest.mark.parametrize("name", ["stopped-car", "option/Wait", "high-level"])
def test_same_seed_same_bits_and_batch_size_does_not_matter(name):
    a = trajectory(tamp.make_vec(name, 12, seed=0), 40, seed=7)
    b = trajectory(tamp.make_vec(name, 12, seed=99), 40, seed=7)
    for x, y in zip(a, b):
        assert x.tobytes() == y.tobytes()
    # Worlds 0..3 of a 4-world batch are worlds 0..3 of the 12-world one (controls are per
    # world, so the first 4 rows match too).
    c = trajectory(tamp.make_vec(name, 4, seed=0), 40, seed=7)
    for x, y in zip(a, c):
        assert x[:4].tobytes() == y.tobytes()
    d = trajectory(tamp.make_vec(name, 12, seed=0), 40, seed=8)
    assert any(x.tobytes() != y.tobytes() for x, y in zip(a, d)), "another seed, other worlds"


def test_single_env_is_world_zero_of_the_vector_env():
    vec = tamp.make_vec("stopped-car", 3, seed=0)
    one = tamp.make("stopped-car")
    o_vec, _ = vec.reset(seed=11)
    o_one, _ = one.reset(seed=11)
    assert o_vec[0].tobytes() == o_one.tobytes()
    for t in range(60):
        u = controls(3, t)
        o_vec, r_vec, te, tr, _ = vec.step(u)
        o_one, r_one, te1, tr1, _ = one.step(u[0])
        assert o_vec[0].tobytes() == o_one.tobytes() and np.float32(r_one) == r_vec[0]
        if te[0] or tr[0]:
            break


HASH = """
import hashlib, numpy as np, tamp
env = tamp.make_vec("full-task", 64, seed=3)
env.reset(seed=3)
h = hashlib.sha256()
for t in range(120):
    w = np.arange(64, dtype=np.float32)
    u = np.stack([np.sin(0.1 * t + w) * 2.0, np.cos(0.07 * t + 0.3 * w) * 0.2], axis=1).astype(np.float32)
    o, r, te, tr, info = env.step(u)
    for a in (o, r, te, tr, info["reason"], info["predicates"], info["verdicts"]):
        h.update(a.tobytes())
print(h.hexdigest())
"""


def test_thread_count_does_not_change_the_bits():
    def run(threads):
        env = {**os.environ, "RAYON_NUM_THREADS": str(threads)}
        out = subprocess.run([sys.executable, "-c", HASH], env=env, capture_output=True, text=True, check=True)
        return out.stdout.strip()

    assert run(1) == run(2)


def run_until_an_end(env, max_steps=700):
    for t in range(max_steps):
        obs, r, term, trunc, info = env.step(controls(env.num_envs, t))
        done = term | trunc
        if done.any():
            return t, obs, r, term, trunc, info
    raise AssertionError("no episode ended")


@pytest.mark.parametrize("name", ["no-stopped-car", "option/Stop", "high-level"])
def test_next_step_and_same_step_autoreset(name):
    n = 8
    nxt = tamp.make_vec(name, n, seed=0, autoreset_mode=AutoresetMode.NEXT_STEP)
    same = tamp.make_vec(name, n, seed=0, autoreset_mode="same_step")
    assert nxt.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert same.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    nxt.reset(seed=5)
    same.reset(seed=5)
    for t in range(700):
        a = actions(nxt, t)
        o1, r1, te1, tr1, i1 = nxt.step(a)
        o2, r2, te2, tr2, i2 = same.step(a)
        assert (te1 == te2).all() and (tr1 == tr2).all() and (r1 == r2).all()
        assert (i1["reason"] == i2["reason"]).all()
        done = te1 | tr1
        if done.any():
            break
    else:
        raise AssertionError("no episode ended")
    assert (i1["reason"][done] > 0).all() and (i1["reason"][~done] == 0).all()
    # NextStep reports the terminal observation; SameStep the next episode's first one, the
    # terminal one in infos["final_obs"].
    assert (i2["_final_obs"] == done).all()
    assert o1[done].tobytes() == i2["final_obs"][done].tobytes()
    assert o1[~done].tobytes() == o2[~done].tobytes()
    first = o2[done].copy()
    # The next step: NextStep resets the ended worlds, ignores their actions, reward 0.
    a = actions(nxt, t + 1)
    o1, r1, te1, tr1, _ = nxt.step(a)
    assert (r1[done] == 0).all() and not te1[done].any() and not tr1[done].any()
    assert o1[done].tobytes() == first.tobytes()


def test_disabled_autoreset_waits_for_the_reset_mask():
    env = tamp.make_vec("no-stopped-car", 8, seed=0, autoreset_mode=AutoresetMode.DISABLED)
    env.reset(seed=2)
    t, obs, r, term, trunc, info = run_until_an_end(env)
    done = term | trunc
    frozen = obs[done].copy()
    for k in range(3):
        obs, r, term, trunc, info = env.step(controls(8, t + 1 + k))
        assert obs[done].tobytes() == frozen.tobytes()
        assert (r[done] == 0).all() and not (term | trunc)[done].any()
    ticks_before, episodes_before = env.episode_ticks()
    obs, info = env.reset(options={"reset_mask": done})
    ticks, episodes = env.episode_ticks()
    assert (episodes[done] == episodes_before[done] + 1).all() and (ticks[done] == 0).all()
    assert (episodes[~done] == episodes_before[~done]).all() and (ticks[~done] == ticks_before[~done]).all()
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.ones(3, bool)})


def test_copy_false_returns_read_only_views_that_the_next_step_overwrites():
    env = tamp.make_vec("stopped-car", 4, seed=0, copy=False)
    obs, _ = env.reset(seed=0)
    before = obs.copy()
    with pytest.raises(ValueError):
        obs[0, 0] = 1.0
    obs2, *_ = env.step(controls(4, 0))
    assert obs2 is obs or np.shares_memory(obs, obs2)
    assert obs.tobytes() != before.tobytes()
    fresh = tamp.make_vec("stopped-car", 4, seed=0)
    o, _ = fresh.reset(seed=0)
    o2, *_ = fresh.step(controls(4, 0))
    assert not np.shares_memory(o, o2) and o.tobytes() == before.tobytes()


def test_infos_name_the_ending_and_the_rejected_rule():
    # Full throttle straight ahead in the first test environment: most worlds run the stop
    # sign (rule 1, a violation) or hit traffic.
    n = 64
    env = tamp.make_vec("no-stopped-car", n, seed=0)
    env.reset(seed=4)
    ended = np.zeros(n, bool)
    seen_stop_region = np.zeros(n, bool)
    for t in range(200):
        u = np.tile(np.array([[2.0, 0.0]], np.float32), (n, 1))
        obs, r, term, trunc, info = env.step(u)
        seen_stop_region |= info["predicates"][:, tamp.PREDICATES.index("in_stop_region")]
        new = (term | trunc) & ~ended
        for w in np.nonzero(new)[0]:
            reason = env.reason_names[info["reason"][w]]
            if reason == "violation":
                assert (info["verdicts"][w] == 1).any(), "a violation is a rejected rule"
            else:
                assert reason in ("collision", "off_road", "goal", "timeout")
        ended |= new
        if ended.all():
            break
    assert seen_stop_region.any()
    assert ended.sum() > n // 2


def test_bad_input_raises_value_error():
    with pytest.raises(ValueError, match="unknown scenario"):
        tamp.make_vec("nowhere", 2)
    with pytest.raises(ValueError, match="no option"):
        tamp.make_vec("option/Fly", 2)
    with pytest.raises(ValueError, match="num_envs"):
        tamp.make_vec("stopped-car", 0)
    with pytest.raises(ValueError, match="seed"):
        tamp.make_vec("stopped-car", 2, seed=-1)
    with pytest.raises(ValueError, match="seed"):
        tamp.make_vec("stopped-car", 2, seed=1.5)
    assert tamp.make_vec("stopped-car", 2, seed=None).reset()[0].shape == (2, 96)
    with pytest.raises(ValueError, match="autoreset_mode"):
        tamp.make_vec("stopped-car", 2, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="missing.toml"):
        tamp.make_vec("stopped-car", 2, engine_config="missing.toml")
    env = tamp.make_vec("stopped-car", 2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 2), np.float32))
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.array([[0.0, np.nan], [0.0, 0.0]], np.float32))
    hl = tamp.make_vec("high-level", 2)
    hl.reset(seed=0)
    with pytest.raises(ValueError, match="option index"):
        hl.step(np.array([0, 8]))
    with pytest.raises(ValueError, match="integers"):
        hl.step(np.array([0.5, 1.0]))
    with pytest.raises(ValueError, match="option set"):
        tamp.make_vec("high-level", 2, options="clever")
    with pytest.raises(ValueError, match="scale"):
        env.render(0, scale=0.0)
    with pytest.raises(ValueError, match="out of range"):
        env.render(5)


def test_malformed_config_files_name_the_file(tmp_path):
    bad = tmp_path / "engine.toml"
    bad.write_text("[time]\ndt = 'fast'\n")
    with pytest.raises(ValueError, match="engine.toml"):
        tamp.make_vec("stopped-car", 2, engine_config=str(bad))
    sc = tmp_path / "scenarios.toml"
    sc.write_text('[busy]\ndescription = "many cars"\ncars = [3, 6]\nstopped_car_probability = 0.0\n')
    env = tamp.make_vec("busy", 4, scenarios=str(sc))
    obs, _ = env.reset(seed=1)
    assert obs.shape == (4, 96)
    assert "busy" in tamp.env_names(str(sc))
    sc.write_text("[busy]\ncars = [3]\n")
    with pytest.raises(ValueError, match="scenarios.toml"):
        tamp.make_vec("busy", 4, scenarios=str(sc))


def test_the_gil_is_released_while_worlds_step():
    import threading
    import time

    env = tamp.make_vec("full-task", 2048, seed=0, copy=False)
    env.reset(seed=0)
    finished = threading.Event()
    took = []

    def work():
        took.append(env.time_native(600, (1.0, 0.0)))  # one native call of ~0.2-1 s
        finished.set()

    t = threading.Thread(target=work)
    last, gap = time.perf_counter(), 0.0
    t.start()
    while not finished.is_set():
        now = time.perf_counter()
        gap, last = max(gap, now - last), now
    t.join()
    # Holding the GIL, the native call would stop this loop for all of its duration.
    assert gap < 0.5 * took[0], (gap, took[0])


def test_feature_names_label_every_column_once():
    names = tamp.FEATURE_NAMES
    assert len(names) == tamp.FEATURES and len(set(names)) == len(names)
    # The ego's block comes first, its predicates after its kinematics (SPEC 8), and every
    # neighbour block carries the same predicates under its role's prefix.
    ego_predicates = names[10:18]
    assert names[0] == "v" and set(ego_predicates) <= set(tamp.PREDICATES)
    roles = sorted({n.split(".")[0] for n in names if "." in n})
    assert len(roles) == 6
    for role in roles:
        assert [n.split(".", 1)[1] for n in names if n.startswith(role + ".")][5:] == ego_predicates
