import numpy as np
import pytest

from catmouse.core.config import make_config
from catmouse.env import parallel_env
from catmouse.learning.discretize import Discretize


@pytest.mark.parametrize("kw", [dict(), dict(n_cats=2, window=3), dict(obs_mode="playmeow", toy="dot"),
                                dict(obs_mode="playmeow", n_cats=2, action_mode="continuous")])
def test_indices_cover_the_declared_range_and_are_deterministic(kw):
    env = parallel_env(max_cycles=300, **kw)
    disc = {a: Discretize(env.config, a) for a in env.possible_agents}
    rng = np.random.default_rng(0)
    seen = {a: set() for a in env.possible_agents}
    obs, _ = env.reset(seed=0)
    for _ in range(3000):
        for a, o in obs.items():
            i = disc[a].index(o)
            assert isinstance(i, int) and 0 <= i < disc[a].n
            assert disc[a].index(o.copy()) == i
            seen[a].add(i)
        if not env.agents:
            obs, _ = env.reset()
            continue
        obs, *_ = env.step({a: (int(rng.integers(9)) if env.config.action_mode == "discrete"
                                else rng.uniform(-1, 1, 2).astype(np.float32)) for a in env.agents})
    for a in seen:
        assert len(seen[a]) > 30


def test_table_size_from_bins():
    cfg = make_config()
    assert Discretize(cfg, "cat_0").n == 8 * 4 * 25 * 9
    assert Discretize(cfg, "mouse_0", sectors=4, distance_edges=(1.0,)).n == 4 * 2 * 25 * 9
    assert Discretize(make_config(obs_mode="playmeow"), "mouse_0").n == 8 * 4 * 2 * 3 * 4


def test_parts_of_the_index():
    env = parallel_env(layout="empty")
    obs, _ = env.reset(seed=0, options={"positions": {"cat_0": (1.0, 1.5), "mouse_0": (1.3, 1.5)}})
    d = Discretize(env.config, "cat_0")
    i = d.index(obs["cat_0"])
    obstacle = i % 9
    velocity = (i // 9) % 25
    other = i // (9 * 25)
    assert obstacle == 8            # nothing within 0.3 m
    assert velocity == 2 * 5 + 2    # level (0, 0)
    assert other == 0 * 4 + 0       # the toy due east, 0.3 m away: first distance bin
    t = Discretize(env.config, "mouse_0").index(obs["mouse_0"])
    assert (t // (9 * 25)) == 4 * 4 + 0  # the cat due west of the toy: sector 4


def test_wrong_shape_and_bad_arguments():
    cfg = make_config()
    d = Discretize(cfg, "cat_0")
    with pytest.raises(ValueError, match="shape"):
        d.index(np.zeros(5, np.float32))
    with pytest.raises(ValueError, match="agent"):
        Discretize(cfg, "dog_0")
    with pytest.raises(ValueError, match="distance_edges"):
        Discretize(cfg, "cat_0", distance_edges=(1.0, 0.5))
