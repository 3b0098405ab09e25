"""PettingZoo API and seed tests, spaces and determinism over a grid of configs."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from catmouse.env import env as aec_env
from catmouse.env import parallel_env

CONFIGS = [
    dict(),
    dict(action_mode="continuous", toy="dot", obs_mode="playmeow", rewards="playmeow", window=10),
    dict(action_mode="continuous", toy="mouse", layout="living_room"),
    dict(action_mode="discrete", toy="dot", layout="empty", n_cats=2),
    dict(obs_mode="playmeow", layout="living_room", n_cats=3, window=3),
    dict(action_mode="continuous", rewards="playmeow", layout="random", n_cats=2, window=2),
    dict(toy="dot", obs_mode="kinematic", rewards="playmeow", layout="empty", end_on_bump=True),
    dict(turn_taking=True, end_on_bump=True, layout=[("box", 2.0, 1.5, 0.6, 0.4), ("circle", 0.8, 0.8, 0.2)]),
    dict(action_mode="continuous", toy="dot", obs_mode="playmeow", n_cats=2, control_hz=5, physics_hz=50),
]
IDS = [",".join(f"{k}={v}" for k, v in c.items() if k != "layout" or isinstance(v, str)) or "default"
       for c in CONFIGS]


def random_actions(env, rng):
    out = {}
    for a in env.agents:
        space = env.action_space(a)
        if hasattr(space, "n"):
            out[a] = int(rng.integers(space.n))
        else:
            out[a] = rng.uniform(-1, 1, space.shape).astype(np.float32)
    return out


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_parallel_api(cfg):
    parallel_api_test(parallel_env(max_cycles=200, **cfg), num_cycles=300)


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_parallel_seed(cfg):
    parallel_seed_test(lambda: parallel_env(max_cycles=100, **cfg), num_cycles=100)


def test_aec_env_runs():
    e = aec_env(max_cycles=50)
    e.reset(seed=3)
    steps = 0
    for agent in e.agent_iter():
        obs, rew, term, trunc, info = e.last()
        e.step(None if term or trunc else e.action_space(agent).sample())
        steps += 1
    assert steps >= 2 * 50 or info["end_reason"] in ("caught", "cat_tired", "bump")


def rollout(env, seed, n_steps, action_seed):
    rng = np.random.default_rng(action_seed)
    obs, infos = env.reset(seed=seed)
    trace = [(obs, infos)]
    for _ in range(n_steps):
        if not env.agents:
            obs, infos = env.reset()
            trace.append(("reset", obs, infos))
        out = env.step(random_actions(env, rng))
        trace.append(out)
    return trace


def assert_same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            assert_same(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_same(x, y)
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape
        assert np.array_equal(a, b)
    else:
        assert type(a) is type(b) and a == b, (a, b)


@pytest.mark.parametrize("cfg", CONFIGS[:4], ids=IDS[:4])
def test_two_envs_same_seed_match_exactly(cfg):
    e1, e2 = parallel_env(**cfg), parallel_env(**cfg)
    t1 = rollout(e1, 7, 600, 11)
    t2 = rollout(e2, 7, 600, 11)
    assert_same(t1, t2)


@pytest.mark.parametrize("mode", ["discrete", "continuous"])
def test_action_types_give_the_same_episode(mode):
    """The fast path (plain ints, float arrays of shape (2,)) and the checked path (numpy ints,
    tuples, lists, float64) step the env identically."""
    rng = np.random.default_rng(3)
    if mode == "discrete":
        raw = rng.integers(9, size=(300, 2))
        kinds = [lambda a: int(a), lambda a: np.int64(a)]
    else:
        raw = rng.uniform(-1, 1, (300, 2, 2)).astype(np.float32)
        kinds = [lambda a: a, lambda a: tuple(float(v) for v in a), lambda a: list(a.astype(np.float64))]
    traces = []
    for kind in kinds:
        e = parallel_env(action_mode=mode)
        e.reset(seed=4)
        trace = []
        for acts in raw:
            if not e.agents:
                e.reset()
            trace.append(e.step({a: kind(v) for a, v in zip(e.possible_agents, acts)}))
        traces.append(trace)
    for t in traces[1:]:
        assert_same(traces[0], t)


def test_reset_with_same_seed_repeats_the_episode():
    e = parallel_env()
    t1 = rollout(e, 5, 500, 1)
    t2 = rollout(e, 5, 500, 1)
    assert_same(t1, t2)
    t3 = rollout(e, 6, 50, 1)
    assert not np.array_equal(t1[0][0]["cat_0"], t3[0][0]["cat_0"])


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_observations_in_space(cfg):
    e = parallel_env(max_cycles=400, **cfg)
    rng = np.random.default_rng(0)
    obs, _ = e.reset(seed=2)
    for _ in range(800):
        for a, o in obs.items():
            sp = e.observation_space(a)
            assert o.shape == sp.shape and o.dtype == np.float32
            assert sp.contains(o), (a, o.min(), o.max())
        s = e.state()
        assert e.state_space.contains(s)
        if not e.agents:
            obs, _ = e.reset()
            continue
        obs, *_ = e.step(random_actions(e, rng))


def test_spaces_follow_config():
    e = parallel_env(n_cats=2, window=3)
    assert e.possible_agents == ["cat_0", "cat_1", "mouse_0"]
    assert e.observation_space("cat_0").shape == (3 * (4 * 2 + 15),)
    assert e.observation_space("mouse_0").shape == (3 * (4 * 2 + 12),)
    assert e.action_space("cat_1").n == 9
    e = parallel_env(obs_mode="playmeow", action_mode="continuous", window=10)
    assert e.observation_space("mouse_0").shape == (10 * 8,)
    assert e.observation_space("cat_0").shape == (10 * 9,)
    assert e.action_space("mouse_0").shape == (2,)


def test_window_stacks_oldest_first():
    e = parallel_env(window=3, layout="empty")
    obs, _ = e.reset(seed=0)
    d = e.observation_space("cat_0").shape[0] // 3
    first = obs["cat_0"][:d]
    assert np.array_equal(obs["cat_0"][d:2 * d], first) and np.array_equal(obs["cat_0"][2 * d:], first)
    obs2, *_ = e.step({"cat_0": 8, "mouse_0": 0})
    assert np.array_equal(obs2["cat_0"][:d], first)
    assert np.array_equal(obs2["cat_0"][d:2 * d], first)
    assert not np.array_equal(obs2["cat_0"][2 * d:], first)


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_the_feature_table_names_what_the_builders_write(cfg):
    """Each agent's observation has exactly the features of its table, in that order: a feature
    read by name holds what its name says (scaled as documented)."""
    from catmouse.core.observations import features, state_features
    e = parallel_env(**cfg)
    obs, _ = e.reset(seed=4)
    for _ in range(5):
        obs, *_ = e.step(random_actions(e, np.random.default_rng(1)))
    p, st = e.params, e.world
    n = p.n_cats
    W, H = p.width, p.height
    for i, a in enumerate(e.possible_agents):
        names = features(p, i)
        assert len(obs[a]) == p.window * len(names) and len(set(names)) == len(names)
        o = dict(zip(names, obs[a][-len(names):].tolist()))  # the newest frame
        if p.kinematic:
            assert o["x"] == pytest.approx(2 * st.x[i] / W - 1, abs=1e-6)
            for j, b in enumerate(e.possible_agents):
                if j != i:
                    assert o[f"{b}.y"] == pytest.approx(2 * st.y[j] / H - 1, abs=1e-6)
            if i < n:
                assert o["tiredness"] == pytest.approx(2 * st.tiredness[i] / p.threshold - 1, abs=1e-6)
            assert o["ray_N"] == pytest.approx(2 * e.rays()[i][2] / p.diagonal - 1, abs=1e-6)
        elif i < n:
            assert o["toy_dx"] == pytest.approx((st.x[n] - st.x[i]) / W, abs=1e-6)
            assert o["engaged"] == float(st.engaged[i])
        else:
            for c in range(n):
                assert o[f"cat_{c}.dy"] == pytest.approx((st.y[c] - st.y[n]) / H, abs=1e-6)
            assert o["bound_x"] == pytest.approx(min(max(4 * min(st.x[n], W - st.x[n]) / W - 1, -1), 1),
                                                 abs=1e-6)
    names = state_features(p)
    s = dict(zip(names, e.state().tolist()))
    assert (len(names) == e.state_space.shape[0]
            and s["mouse_0.x"] == pytest.approx(2 * st.x[n] / W - 1, abs=1e-6))


def test_render_fps_follows_the_control_rate():
    assert parallel_env(control_hz=5, physics_hz=50).metadata["render_fps"] == 5
    assert parallel_env().metadata["render_fps"] == 10


def test_one_frozen_params_object_derived_from_the_config():
    import dataclasses
    from catmouse.core.params import Params
    e = parallel_env(n_cats=2, control_hz=5, physics_hz=50, toy="dot", rewards="playmeow")
    p = e.params
    assert p == Params.of(e.config) and p.config is e.config
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.dt = 1.0
    assert (p.dt, p.substeps, p.dot, p.n_cats) == (0.2, 10, True, 2)
    assert p.v_max == (3.0, 3.0, 4.0) and p.radius == (0.12, 0.12, 0.01)
    # one step's Gaussian draws: each cat's terms, then the toy's, in term order
    cat = [e.config.rewards.cat[k].mean for k in p.cat_terms]
    toy = [e.config.rewards.toy[k].mean for k in p.toy_terms]
    assert list(p.draw_mean) == cat + cat + toy and p.n_draws == 2 * 4 + 6
