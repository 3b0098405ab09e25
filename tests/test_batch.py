"""The batched env (catmouse.envs.batched): its rules, observations and sensors agree with the single
env's on identical states; a batch is deterministic for its seed; worlds start and end on their
own; bad input is refused with the agent and the world named."""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest

from catmouse.core import observations as O
from catmouse.core import rules as R
from catmouse.core import rules_numpy as RN
from catmouse.envs.batched import BatchEnv, BatchState, furniture_arrays
from catmouse.core.config import make_config
from catmouse.core.layouts import Box, Circle, living_room, random_layout
from catmouse.core.params import Params
from catmouse.core.sensors import ray_distances, ray_distances_batch
from catmouse.core.state import WorldState
from catmouse.tasks import get_task

CONFIGS = [
    dict(get_task("cat_and_mouse-v0").env),
    dict(get_task("playmeow_dot-v1").env),
    dict(action_mode="continuous", toy="dot", obs_mode="kinematic", rewards="playmeow", layout="living_room",
         n_cats=2),
    dict(rewards="cat_and_mouse", toy="mouse", n_cats=3, end_on_bump=True),
]


def random_states(p: Params, n_worlds: int, rng, layouts):
    """A BatchState of random (valid-looking) worlds, each in one of `layouts`."""
    n = p.n_cats
    st = BatchState.zeros(n_worlds, n)
    st.x = rng.uniform(0.0, p.width, (n_worlds, n + 1))
    st.y = rng.uniform(0.0, p.height, (n_worlds, n + 1))
    st.vx = rng.normal(0.0, 1.5, (n_worlds, n + 1))
    st.vy = rng.normal(0.0, 1.5, (n_worlds, n + 1))
    st.vx[rng.random(n_worlds) < 0.2] = 0.0  # some still agents
    st.level_x = rng.integers(-2, 3, (n_worlds, n + 1))
    st.level_y = rng.integers(-2, 3, (n_worlds, n + 1))
    st.level_x[rng.random(n_worlds) < 0.3] = 0
    st.level_y[rng.random(n_worlds) < 0.3] = 0
    st.heading = rng.uniform(-math.pi, math.pi, (n_worlds, n))
    st.tiredness = rng.uniform(0.0, p.threshold * 1.1, (n_worlds, n))
    st.interest = rng.uniform(0.0, 1.0, (n_worlds, n))
    st.engaged = rng.random((n_worlds, n)) < 0.5
    st.since_engaged = rng.uniform(0.0, 12.0, (n_worlds, n))
    st.paw_on_toy = rng.random((n_worlds, n)) < 0.2
    st.layout = rng.integers(len(layouts), size=n_worlds)
    st.step = rng.integers(0, p.max_cycles + 2, n_worlds)
    st.engaged_steps = rng.integers(0, 120, n_worlds)
    st.session_complete = rng.random(n_worlds) < 0.3
    st.toy_contact = rng.random(n_worlds) < 0.3
    return st


def world_state(st: BatchState, k: int, layouts) -> WorldState:
    """World k of a BatchState as the single env's WorldState."""
    w = WorldState(x=st.x[k].tolist(), y=st.y[k].tolist(), vx=st.vx[k].tolist(), vy=st.vy[k].tolist(),
                   level_x=st.level_x[k].tolist(), level_y=st.level_y[k].tolist(),
                   heading=st.heading[k].tolist(), tiredness=st.tiredness[k].tolist(),
                   interest=st.interest[k].tolist(), engaged=st.engaged[k].tolist(),
                   since_engaged=st.since_engaged[k].tolist(), shapes=layouts[st.layout[k]],
                   paw_on_toy=st.paw_on_toy[k].tolist(), step=int(st.step[k]),
                   engaged_steps=int(st.engaged_steps[k]), session_complete=bool(st.session_complete[k]),
                   toy_contact=bool(st.toy_contact[k]))
    return w


def pieces(layout) -> tuple:
    """The single env's furniture arguments: box bounds and (x, y, r) circles."""
    return (tuple(s.bounds for s in layout if isinstance(s, Box)),
            tuple((s.x, s.y, s.r) for s in layout if isinstance(s, Circle)))


def layouts_for(cfg, rng, count=6):
    W, H = cfg.room.width, cfg.room.height
    return [living_room(W, H), ()] + [random_layout(rng, W, H, (), (3, 6), (0.3, 1.0), 0.3, 0.14)
                                      for _ in range(count)]


@pytest.mark.parametrize("overrides", CONFIGS)
def test_observations_and_state_equal_the_single_builders(overrides):
    rng = np.random.default_rng(0)
    cfg = make_config(**overrides)
    p = Params.of(cfg)
    layouts = layouts_for(cfg, rng)
    boxes, circles = furniture_arrays(layouts)
    st = random_states(p, 300, rng, layouts)
    A = p.n_cats + 1
    rays = ray_distances_batch(st.x.ravel(), st.y.ravel(), np.repeat(boxes[st.layout], A, 0),
                               np.repeat(circles[st.layout], A, 0), p.width, p.height).reshape(-1, A, 8)
    kin, pm, gs = O.kinematic_batch(st, rays, p), O.playmeow_batch(st, p), O.global_state_batch(st, rays, p)
    for k in range(len(st.x)):
        w = world_state(st, k, layouts)
        lay = layouts[st.layout[k]]
        b, c = pieces(lay)
        r1 = [ray_distances(w.x[i], w.y[i], b, c, p.width, p.height) for i in range(A)]
        assert rays[k].tolist() == r1
        assert kin[k].tolist() == pytest.approx(O.kinematic_all(w, r1, p), abs=1e-15)
        assert pm[k].tolist() == O.playmeow_all(w, p)
        assert gs[k].tolist() == pytest.approx(O.global_state(w, r1, p), abs=1e-15)
        assert np.array_equal(O.as_array_batch(pm[k:k + 1])[0], O.as_array(O.playmeow_all(w, p)))


@pytest.mark.parametrize("overrides", CONFIGS)
def test_step_rules_equal_the_single_rules(overrides):
    """rules_numpy.advance and rules.advance on identical states: the same rewards, ends and
    updated state (floats to 1e-12: numpy's atan2/cos may differ from math's in the last bit)."""
    rng = np.random.default_rng(1)
    cfg = make_config(**overrides)
    p = Params.of(cfg)
    layouts = layouts_for(cfg, rng)
    boxes, circles = furniture_arrays(layouts)
    st = random_states(p, 400, rng, layouts)
    singles = [world_state(st, k, layouts) for k in range(len(st.x))]
    samples = np.asarray(p.draw_mean) + np.asarray(p.draw_std) * rng.standard_normal((len(st.x), p.n_draws))
    res = RN.advance(st, p, samples, boxes[st.layout], circles[st.layout])
    n = p.n_cats
    for k, w in enumerate(singles):
        lay = layouts[st.layout[k]]
        b, c = pieces(lay)
        one = R.advance(w, p, samples[k].tolist(), b, c)
        assert R.END_REASONS[res.reason[k]] == one.reason
        assert bool(res.truncated[k]) == one.truncated
        for term, v in one.toy_terms.items():
            assert res.toy_terms[term][k] == pytest.approx(v, abs=1e-12), term
        for i in range(n):
            for term, v in one.cat_terms[i].items():
                assert res.cat_terms[term][k, i] == pytest.approx(v, abs=1e-12), term
        assert st.heading[k].tolist() == pytest.approx(w.heading, abs=1e-12)
        assert st.tiredness[k].tolist() == pytest.approx(w.tiredness, abs=1e-12)
        assert st.since_engaged[k].tolist() == pytest.approx(w.since_engaged, abs=1e-12)
        assert st.engaged[k].tolist() == w.engaged
        assert st.paw_on_toy[k].tolist() == w.paw_on_toy
        assert (int(st.prohibited[k]), int(st.catches[k]), int(st.engaged_steps[k]),
                bool(st.session_complete[k])) \
            == (w.prohibited, w.catches, w.engaged_steps, w.session_complete)


def rollout(env: BatchEnv, steps: int, seed: int):
    """Random actions from a seeded generator; every ended world restarted. Returns the trace."""
    rng = np.random.default_rng(seed)
    obs = env.reset()
    trace = [obs]
    for _ in range(steps):
        if env.params.discrete:
            acts = {a: rng.integers(9, size=env.num_envs) for a in env.free_agents}
        else:
            acts = {a: rng.uniform(-1, 1, (env.num_envs, 2)) for a in env.free_agents}
        obs, rew, term, trunc, info = env.step(acts)
        trace += [obs, rew, term, trunc, info["end_reason"].copy()]
        done = term | trunc
        if done.any():
            trace.append(env.reset_worlds(done))
    return trace, env.pop_episodes()


def same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return np.array_equal(a, b)


@pytest.mark.parametrize("overrides", CONFIGS[:2] + CONFIGS[3:])
def test_a_batch_is_deterministic_for_its_seed(overrides):
    t1, e1 = rollout(BatchEnv(16, seed=3, **overrides), 120, seed=0)
    t2, e2 = rollout(BatchEnv(16, seed=3, **overrides), 120, seed=0)
    assert same(t1, t2) and e1 == e2
    env = BatchEnv(16, seed=3, **overrides)
    t3, _ = rollout(env, 120, seed=0)
    t4, _ = rollout(env, 120, seed=0)  # reset() with no seed: a new batch, not the same one
    assert not same(t3, t4)
    assert same(env.reset(seed=3), t1[0])
    t6, _ = rollout(BatchEnv(16, seed=4, **overrides), 120, seed=0)
    assert not same(t1, t6)


def test_episodes_end_and_restart_per_world():
    env = BatchEnv(32, seed=0, **get_task("cat_and_mouse-v0").env)
    env.reset()
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(60):
        before = env.st.x.copy()
        obs, rew, term, trunc, info = env.step({a: rng.integers(9, size=32) for a in env.free_agents})
        done = term | trunc
        assert (info["end_reason"] > 0).tolist() == done.tolist()
        if done.any():
            with pytest.raises(ValueError, match="world .* has ended"):
                env.step({a: np.zeros(32, dtype=np.int64) for a in env.free_agents})
            steps = env.st.step.copy()
            env.reset_worlds(done)
            assert (env.st.step[done] == 0).all() and (env.st.step[~done] == steps[~done]).all()
            assert (env.st.vx[done] == 0).all() and not np.array_equal(env.st.x[done], before[done])
            ended += int(done.sum())
    rows = env.pop_episodes()
    assert len(rows) == ended > 0
    assert env.pop_episodes() == []
    assert {r["end_reason"] for r in rows} <= {"caught", "bump", "cat_tired", "time_limit"}
    for r in rows:
        assert r["duration_s"] == pytest.approx(r["length"] * env.params.dt)
        assert 0.0 <= r["engaged_fraction"] <= 1.0


def test_worlds_stay_in_their_rooms_and_start_on_free_floor():
    env = BatchEnv(64, seed=1, **get_task("toy_vs_stalker-v0").env)
    env.reset()
    p, st = env.params, env.st
    boxes, circles = env._boxes_of[st.layout], env._circles_of[st.layout]
    from catmouse.envs.batched import _distance_to_furniture
    for i, r in enumerate(p.radius):
        d = _distance_to_furniture(st.x[:, i:i + 1], st.y[:, i:i + 1], boxes, circles)[:, 0]
        assert (d >= r + env.config.cat_body.radius + 0.02).all()  # random_layout's clearance
    assert (np.hypot(st.x[:, 0] - st.x[:, 1], st.y[:, 0] - st.y[:, 1]) >= env.config.spawn_separation).all()
    rng = np.random.default_rng(0)
    for _ in range(100):
        _, _, term, trunc, _ = env.step({"cat_0": rng.integers(9, size=64),
                                         "mouse_0": rng.integers(9, size=64)})
        for i, r in enumerate(p.radius):
            assert (st.x[:, i] >= r - 0.011).all() and (st.x[:, i] <= p.width - r + 0.011).all()
            assert (st.y[:, i] >= r - 0.011).all() and (st.y[:, i] <= p.height - r + 0.011).all()
        if (term | trunc).any():
            env.reset_worlds(term | trunc)


def test_a_toy_driven_into_a_wall_bumps_in_its_own_world_only():
    env = BatchEnv(4, seed=0, layout="empty", end_on_bump=True)
    env.reset()
    # world 2's toy goes east at full speed, the others stay still
    east, still = 5, 4
    hits = np.zeros(4, dtype=int)
    for _ in range(40):
        acts = np.full(4, still)
        acts[2] = east
        _, _, term, trunc, info = env.step({"cat_0": np.full(4, still), "mouse_0": acts})
        hits += info["bumps"]
        if term[2]:
            break
    assert term[2] and info["end_reason"][2] == R.END_REASONS.index("bump")
    assert hits.tolist() == [0, 0, 1, 0] and not term[[0, 1, 3]].any()


def test_bad_actions_name_the_agent_and_the_world():
    env = BatchEnv(4, seed=0, **get_task("playmeow_dot-v1").env)
    with pytest.raises(ValueError, match="before reset"):
        env.step({})
    env.reset()
    good = np.zeros((4, 2))
    bad = good.copy()
    bad[2] = [0.0, np.nan]
    x = env.st.x.copy()
    with pytest.raises(ValueError, match=r"'mouse_0' in world 2"):
        env.step({"cat_0": good, "mouse_0": bad})
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        env.step({"cat_0": good, "mouse_0": np.zeros(4)})
    with pytest.raises(ValueError, match="no action for agent 'mouse_0'"):
        env.step({"cat_0": good})
    with pytest.raises(ValueError, match="'dog_0': not an agent"):
        env.step({"cat_0": good, "mouse_0": good, "dog_0": good})
    assert np.array_equal(env.st.x, x)  # nothing moved
    disc = BatchEnv(3, seed=0, layout="empty")
    disc.reset()
    with pytest.raises(ValueError, match=r"'cat_0' in world 1: 9"):
        disc.step({"cat_0": np.array([0, 9, 0]), "mouse_0": np.zeros(3, dtype=np.int64)})
    for kwargs, field in ((dict(num_envs=0), "num_envs"), (dict(num_envs=2, layout_pool=0), "layout_pool"),
                          (dict(num_envs=2, turn_taking=True), "turn_taking"),
                          (dict(num_envs=2, scripted={"mouse_0": ("run_away", {})}),
                           "not one of the batched"),
                          (dict(num_envs=2, scripted={"dog_0": ("still", {})}), "not an agent")):
        with pytest.raises(ValueError, match=field):
            BatchEnv(**kwargs).reset()


def test_many_worlds_can_share_a_room_without_touching():
    """With one cat, worlds draw rooms from one pool and several share a tile; their bodies never
    collide (the same starts, with and without company, give the same motion)."""
    alone = BatchEnv(1, seed=0, layout="empty")
    crowd = BatchEnv(8, seed=0, layout="empty")
    alone.reset()
    crowd.reset()
    x, y = np.array([[1.0, 3.0]]), np.array([[1.5, 1.5]])
    alone.physics.place([0], [0], x, y)
    crowd.physics.place(np.arange(8), np.zeros(8, dtype=int), np.repeat(x, 8, 0), np.repeat(y, 8, 0))
    for env in (alone, crowd):
        env.st.x, env.st.y = env.physics.read()[:2]
        env.st.vx[:] = env.st.vy[:] = 0.0
    for _ in range(30):
        a = alone.step({"cat_0": np.array([5]), "mouse_0": np.array([3])})
        b = crowd.step({"cat_0": np.full(8, 5), "mouse_0": np.full(8, 3)})
        assert (crowd.st.x == alone.st.x).all() and (crowd.st.y == alone.st.y).all()
        if a[2][0] or a[3][0]:
            break
    assert b[2].tolist() == [a[2][0]] * 8



def bodies_in_tile(env, t) -> set:
    """The bodies (not the static one) of the shapes that pymunk finds in tile `t` of a batch's
    Space: the room and its walls."""
    (ox, oy), r = env.physics.origins[t], 0.25
    bb = pymunk.BB(ox - 2 * r, oy - 2 * r, ox + env.params.width + 2 * r, oy + env.params.height + 2 * r)
    space = env.physics.space
    return {s.body for s in space.bb_query(bb, pymunk.ShapeFilter())} - {space.static_body}


@pytest.mark.parametrize("overrides, rooms, copies", [(dict(layout="living_room"), 1, 12),
                                                       (dict(layout="random", toy="dot"), 4, 3),
                                                       (dict(layout="random", n_cats=2), 48, 1)])
def test_every_world_has_a_tile_of_its_own(overrides, rooms, copies):
    """tile_per_world: a fixed room is built once per world and a pool of rooms often enough that
    worlds of the same room play in different copies of it (several cats: rooms of their own);
    pymunk finds in a tile's bounding box the shapes of one world only, and the state says
    room-local positions."""
    env = BatchEnv(12, seed=0, layout_pool=4, **overrides)
    env.reset()
    phys = env.physics
    assert (len(env.layouts), phys.copies, len(phys.origins)) == (rooms, copies, rooms * copies)
    rng = np.random.default_rng(0)
    for _ in range(40):
        acts = {a: rng.integers(9, size=12) if env.params.discrete else rng.uniform(-1, 1, (12, 2))
                for a in env.free_agents}
        _, _, term, trunc, _ = env.step(acts)
        assert (phys.tile_room[phys.tile] == env.st.layout).all()  # each world plays in a copy of its room
        assert (phys.tile % copies == np.arange(12) % copies).all()
        assert ((env.st.x >= 0) & (env.st.x <= env.params.width)).all()
        A = phys.n_agents
        for t in np.unique(phys.tile):
            worlds = np.flatnonzero(phys.tile == t)
            assert bodies_in_tile(env, t) == {b for k in worlds for b in phys.bodies[k * A:k * A + A]}
        if copies == 12:
            assert len(np.unique(phys.tile)) == 12
        env.reset_worlds(term | trunc)


def test_worlds_in_tiles_of_their_own_move_as_one_alone_to_the_last_bits():
    """The same starts and actions in 8 tiles of one room give the motion of a world alone up to
    the coarser last bits of coordinates far from the origin; without tile_per_world every world
    is in tile 0, as before."""
    shared = BatchEnv(8, seed=0, layout="empty", tile_per_world=False)
    shared.reset()
    assert shared.physics.copies == 1 and (shared.physics.tile == 0).all()
    alone, tiled = BatchEnv(1, seed=0, layout="empty"), BatchEnv(8, seed=0, layout="empty")
    alone.reset()
    tiled.reset()
    assert sorted(tiled.physics.tile.tolist()) == list(range(8))
    x, y = np.array([[1.0, 3.0]]), np.array([[1.5, 1.5]])
    alone.physics.place([0], [0], x, y)
    tiled.physics.place(np.arange(8), np.arange(8), np.repeat(x, 8, 0), np.repeat(y, 8, 0))
    for env in (alone, tiled):
        env.st.x, env.st.y = env.physics.read()[:2]
        env.st.vx[:] = env.st.vy[:] = 0.0
    for _ in range(30):
        a = alone.step({"cat_0": np.array([5]), "mouse_0": np.array([3])})
        tiled.step({"cat_0": np.full(8, 5), "mouse_0": np.full(8, 3)})
        assert np.abs(tiled.st.x - alone.st.x).max() < 1e-12 and np.abs(tiled.st.y - alone.st.y).max() < 1e-12
        assert (tiled.st.x[0] == alone.st.x[0]).all()  # tile 0 is at the origin: the same bits
        if a[2][0] or a[3][0]:
            break
    with pytest.raises(ValueError, match="tile_per_world=1"):
        BatchEnv(2, tile_per_world=1)

def mean_ci(values):
    x = np.asarray(values, dtype=float)
    return x.mean(), 1.96 * x.std(ddof=1) / math.sqrt(len(x))


def first_episodes(env: BatchEnv, per_world: int, act) -> list:
    """The first `per_world` episodes of every world (not the first to finish, which would favour
    short episodes)."""
    env.reset()
    per = {k: [] for k in range(env.num_envs)}
    while min(len(v) for v in per.values()) < per_world:
        _, _, term, trunc, _ = env.step(act())
        if (term | trunc).any():
            env.reset_worlds(term | trunc)
        for row in env.pop_episodes():
            per[row["world"]].append(row)
    return [r for rows in per.values() for r in rows[:per_world]]


def test_random_play_lasts_as_long_on_the_batch_as_on_the_single_env():
    """Statistical parity on cat_and_mouse-v0 with uniformly random actions for both agents: the
    episode duration and the catch rate agree within their 95 % intervals over 640 episodes."""
    from catmouse.core.metrics import RecordEpisodeStatistics
    task = get_task("cat_and_mouse-v0")
    rng = np.random.default_rng(0)
    env = task.make_env()
    rec = RecordEpisodeStatistics(env)
    single = []
    for k in range(640):
        rec.reset(seed=10_000 + k)
        while env.agents:
            rec.step({a: int(rng.integers(9)) for a in env.agents})
        single.append(rec.episode)
    batch = first_episodes(BatchEnv(64, seed=0, **task.env), 10,
                           lambda: {a: rng.integers(9, size=64) for a in ("cat_0", "mouse_0")})
    assert len(batch) == len(single) == 640
    for key in ("duration_s", "caught", "bumps"):
        (m1, c1), (m2, c2) = mean_ci([r[key] for r in single]), mean_ci([r[key] for r in batch])
        assert abs(m1 - m2) <= c1 + c2, (key, m1, c1, m2, c2)


@pytest.mark.parametrize("task", ["toy_vs_stalker-v0", "playmeow_dot-v1"])
def test_a_restored_snapshot_goes_on_as_the_refreshed_batch(task):
    """A run that snapshots, refreshes its Space and goes on equals one restored from the
    snapshot in a new BatchEnv: the resume of the deep-RL runs."""
    t = get_task(task)

    def play(env, steps, rng):
        out = []
        for _ in range(steps):
            if env.params.discrete:
                acts = {a: rng.integers(9, size=env.num_envs) for a in env.free_agents}
            else:
                acts = {a: rng.uniform(-1, 1, (env.num_envs, 2)) for a in env.free_agents}
            obs, rew, term, trunc, info = env.step(acts)
            out.append((obs, rew, term, trunc, info["bumps"]))
            if (term | trunc).any():
                env.reset_worlds(term | trunc)
        return out + [env.pop_episodes()]

    a = BatchEnv(8, seed=5, scripted=dict(t.scripted), **t.env)
    a.reset()
    play(a, 60, np.random.default_rng(0))
    blob = a.snapshot()
    a.refresh()
    b = BatchEnv(8, seed=99, scripted=dict(t.scripted), **t.env)
    b.restore(blob)
    assert same(b.observations(), a.observations())
    assert same(play(a, 80, np.random.default_rng(1)), play(b, 80, np.random.default_rng(1)))
    with pytest.raises(ValueError, match="not a snapshot of this batch"):
        BatchEnv(4, seed=0, scripted=dict(t.scripted), **t.env).restore(blob)


def test_a_batch_episode_has_the_single_env_columns():
    """Both envs' episode rows come from one ledger (catmouse.core.metrics.EpisodeLedger): the
    batch's columns are the single env recorder's, in its order, after ``world``."""
    from catmouse.core.metrics import RecordEpisodeStatistics
    t = get_task("toy_vs_stalker-v0")
    env = t.make_env()
    rec = RecordEpisodeStatistics(t.make_stepper(env, dict(t.scripted)))
    rec.reset(seed=0)
    rng = np.random.default_rng(0)
    while env.agents:
        rec.step({a: int(rng.integers(9)) for a in env.agents if a not in t.scripted})
    batch = BatchEnv(4, seed=0, scripted=dict(t.scripted), **t.env)
    batch.reset()
    rows = []
    while not rows:
        _, _, term, trunc, _ = batch.step({a: rng.integers(9, size=4) for a in batch.free_agents})
        batch.reset_worlds(term | trunc)
        rows = batch.pop_episodes()
    assert list(rows[0]) == ["world"] + list(rec.episode)
    assert [type(rows[0][k]) for k in rec.episode] == [type(v) for v in rec.episode.values()]
