"""The batched scripted cats (catmouse.behaviours.batched) against the single-world ones: exact
agreement where no randomness and no path planning enters, paths around furniture, the protocol
(shapes, determinism, reset masks, errors). Never timing."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from catmouse.core import rules as R
from catmouse.behaviours import ChaserCat, Habituation, StalkingCat, StalkingParams
from catmouse.behaviours.base import velocity_to_action as scalar_velocity_to_action
from catmouse.behaviours.batched import (BATCHED_CATS, PHASES, BatchChaserCat, BatchPlayMeowCat,
                                         BatchStalkingCat, velocity_to_action)
from catmouse.behaviours.control import Planner, visible
from catmouse.behaviours.planner import BatchPlanner, Sight
from catmouse.core.config import make_config
from catmouse.core.layouts import Box, Circle, living_room, random_layout
from catmouse.core.state import WorldState

MODES = ["discrete", "continuous"]
W, H = 4.0, 3.0


def random_layouts(n, seed=0):
    cfg = make_config()
    rng = np.random.default_rng(seed)
    return [random_layout(rng, W, H, [], cfg.room.random_count, cfg.room.random_size, cfg.room.max_coverage,
                          clearance=cfg.cat_body.radius + 0.02) for _ in range(n)]


def state(cat_xy, toy_xy, toy_v, layout, level=None):
    """A stand-in BatchState for one cat and the toy: (N, 2) positions, velocities and levels."""
    N = len(cat_xy)
    lx = np.zeros((N, 2), dtype=np.int64) if level is None else level[0]
    ly = np.zeros((N, 2), dtype=np.int64) if level is None else level[1]
    return SimpleNamespace(x=np.column_stack([cat_xy[:, 0], toy_xy[:, 0]]),
                           y=np.column_stack([cat_xy[:, 1], toy_xy[:, 1]]),
                           vx=np.column_stack([np.zeros(N), toy_v[:, 0]]),
                           vy=np.column_stack([np.zeros(N), toy_v[:, 1]]), level_x=lx, level_y=ly,
                           heading=np.zeros((N, 1)), tiredness=np.zeros((N, 1)),
                           since_engaged=np.zeros((N, 1)), interest=np.ones((N, 1)),
                           engaged=np.zeros((N, 1), bool), layout=np.zeros(N, dtype=np.int64),
                           step=np.zeros(N, dtype=np.int64))


def world(st, w, shapes):
    """World `w` of the stand-in state as the single cats' WorldState."""
    return WorldState(x=st.x[w].tolist(), y=st.y[w].tolist(), vx=st.vx[w].tolist(), vy=st.vy[w].tolist(),
                      level_x=[int(v) for v in st.level_x[w]], level_y=[int(v) for v in st.level_y[w]],
                      heading=[0.0], tiredness=[0.0], interest=[1.0], engaged=[False], since_engaged=[0.0],
                      shapes=tuple(shapes))


# --------------------------------------------------------------------------- actions
@pytest.mark.parametrize("discrete", [True, False])
def test_velocity_to_action_matches_the_scalar_one(discrete):
    rng = np.random.default_rng(0)
    N, v_max = 4000, 3.0
    h = v_max / 2
    vx = rng.normal(0, 2.0, N)
    vy = rng.normal(0, 2.0, N)
    # exact ties between levels, zero velocities, multiples of half a level
    vx[:800] = rng.integers(-8, 9, 800) * h / 4
    vy[:800] = rng.integers(-8, 9, 800) * h / 4
    vx[800:900] = vy[800:900] = 0.0
    lx, ly = rng.integers(-2, 3, N), rng.integers(-2, 3, N)
    rx, ry = rng.uniform(-h, h, N), rng.uniform(-h, h, N)
    rx[:400] = ry[:400] = 0.0
    a, (nx, ny), (qx, qy) = velocity_to_action(discrete, v_max, lx, ly, vx, vy, (rx, ry))
    for k in range(N):
        sa, slev, sres = scalar_velocity_to_action(discrete, v_max, (int(lx[k]), int(ly[k])), float(vx[k]),
                                                   float(vy[k]), (float(rx[k]), float(ry[k])))
        if discrete:
            assert (a[k], nx[k], ny[k], qx[k], qy[k]) == (sa,) + slev + sres, k
        else:
            assert a.dtype == np.float32 and np.array_equal(a[k], sa), k
    with pytest.raises(ValueError, match="not finite"):
        velocity_to_action(discrete, v_max, lx[:1], ly[:1], np.array([np.nan]), vy[:1], (rx[:1], ry[:1]))


# --------------------------------------------------------------------------- sight lines
def test_sight_lines_match_the_single_visible():
    rng = np.random.default_rng(1)
    layouts = [living_room(W, H), ()] + random_layouts(4, seed=1)
    sight = Sight(tuple(layouts))
    N = 3000
    lay = rng.integers(0, len(layouts), N)
    p = rng.uniform([0, 0, 0, 0], [W, H, W, H], (N, 4))
    p[:200, 2] = p[:200, 0]  # vertical and horizontal segments: the parallel cases
    p[200:400, 3] = p[200:400, 1]
    got = sight.visible(lay, p[:, 0], p[:, 1], p[:, 2], p[:, 3])
    inside = sight.inside(lay, p[:, 0], p[:, 1])
    for k in range(N):
        shapes = layouts[lay[k]]
        assert got[k] == visible(shapes, *p[k]), k
        assert inside[k] == any(s.contains(p[k, 0], p[k, 1]) for s in shapes), k


# --------------------------------------------------------------------------- the planner
def free_points(shapes, n, rng, clearance):
    out = []
    while len(out) < n:
        x, y = rng.uniform(clearance, W - clearance), rng.uniform(clearance, H - clearance)
        if all(s.distance(x, y) > clearance for s in shapes):
            out.append((x, y))
    return np.array(out)


@pytest.mark.parametrize("which", ["living_room", "random"])
def test_planner_paths_go_around_furniture_and_reach_the_goal(which):
    r = make_config().cat_body.radius
    layouts = (living_room(W, H),) if which == "living_room" else tuple(random_layouts(4, seed=2))
    planner = BatchPlanner(layouts, W, H, r)
    rng = np.random.default_rng(3)
    starts, goals, lay = [], [], []
    for i, shapes in enumerate(layouts):
        starts.append(free_points(shapes, 60, rng, r + 0.02))
        goals.append(free_points(shapes, 60, rng, r + 0.02))
        lay += [i] * 60
    s, g, lay = np.concatenate(starts), np.concatenate(goals), np.array(lay)
    gx, gy = planner.free_goal(lay, g[:, 0], g[:, 1])
    x, y = s[:, 0].copy(), s[:, 1].copy()
    detours = 0
    step = 0.02
    for _ in range(1500):
        wx, wy = planner.waypoint(lay, x, y, gx, gy)
        detours += int(np.count_nonzero((wx != gx) | (wy != gy)))
        dx, dy = wx - x, wy - y
        d = np.hypot(dx, dy)
        f = np.minimum(step, d) / np.maximum(d, 1e-12)
        x, y = x + f * dx, y + f * dy
        for k in range(len(x)):  # the disc never overlaps furniture (nor a wall)
            assert min([sh.distance(x[k], y[k]) for sh in layouts[lay[k]]] + [math.inf]) >= r, (k, x[k], y[k])
        assert ((x >= r) & (x <= W - r) & (y >= r) & (y <= H - r)).all()
        if np.allclose(x, gx, atol=1e-9) and np.allclose(y, gy, atol=1e-9):
            break
    assert np.allclose(x, gx, atol=1e-9) and np.allclose(y, gy, atol=1e-9), \
        np.nonzero(np.hypot(x - gx, y - gy) > 1e-9)
    assert detours > 0  # some lines were blocked: the paths went round


def test_planner_cell_tables_give_the_exact_answers():
    """The per-cell tables (touch, seen_all, hidden_all) only ever skip geometry whose answer they
    know: node visibility by the tables equals the shadows evaluated at the point, and a point in
    an untouched cell is in no octagon."""
    r = make_config().cat_body.radius
    layouts = (living_room(W, H),) + tuple(random_layouts(6, seed=11))
    planner = BatchPlanner(layouts, W, H, r)
    rng = np.random.default_rng(12)
    N = 20000
    lay = rng.integers(0, len(layouts), N)
    x, y = planner._clamp(rng.uniform(0, W, N), rng.uniform(0, H, N))
    lo, hi, ok = planner.lo[lay], planner.hi[lay], planner.shape_ok[lay]
    inside = planner._inside(lo, hi, ok, x, y)
    cell = planner._cell(x, y)
    assert not inside[~planner.touch[lay, cell]].any()
    ok = ok & ~inside  # as waypoint: a piece containing the end does not count
    exact = (ok != planner.shape_ok[lay]).any(axis=-1)
    assert exact.any() and (~exact).any()
    want = planner.hidden(lay, x, y, ok)
    got = planner._hidden(lay, cell, x, y, ok, exact)
    assert np.array_equal(got, want)
    known = np.unpackbits(planner.seen_all[lay, cell] | planner.hidden_all[lay, cell], axis=-1,
                          count=planner.node_ok.shape[1]).astype(bool)
    assert known[~exact].mean() > 0.5  # the tables answer most of it


def test_planner_heads_straight_where_the_line_is_clear_and_matches_the_single_cat():
    cfg = make_config(layout="living_room", action_mode="continuous")
    shapes = living_room(W, H)
    r = cfg.cat_body.radius
    batch = BatchChaserCat(cfg, 400, (shapes,))
    single = ChaserCat(cfg)
    grid = Planner(shapes, W, H, r)
    rng = np.random.default_rng(4)
    cat = rng.uniform([0.2, 0.2], [W - 0.2, H - 0.2], (400, 2))
    goal = rng.uniform([0.0, 0.0], [W, H], (400, 2))  # goals in furniture and at walls too
    lay = np.zeros(400, dtype=np.int64)
    vx, vy = batch.head_for(lay, cat[:, 0], cat[:, 1], goal[:, 0], goal[:, 1], 1.0, True)
    checked = 0
    for k in range(400):
        w = WorldState(x=[cat[k, 0], 0.0], y=[cat[k, 1], 0.0], vx=[0.0, 0.0], vy=[0.0, 0.0], level_x=[0, 0],
                       level_y=[0, 0], heading=[0.0], tiredness=[0.0], interest=[1.0], engaged=[False],
                       since_engaged=[0.0], shapes=shapes)
        svx, svy = single.head_for(w, goal[k, 0], goal[k, 1], 1.0)
        assert math.hypot(vx[k], vy[k]) == pytest.approx(math.hypot(svx, svy), abs=1e-12)
        fx, fy = (grid.nearest_free(*goal[k]) if grid.occupied(*goal[k]) else goal[k])
        # a line far from every piece: both planners go straight for the goal
        far = all(_segment_distance(cat[k], (fx, fy), s) > r + 0.05 for s in shapes)
        if far and grid.clear(cat[k, 0], cat[k, 1], fx, fy, skip_start=0.05):
            assert (vx[k], vy[k]) == pytest.approx((svx, svy), abs=1e-12)
            checked += 1
    assert checked > 100


def _segment_distance(a, b, s):
    """Distance from the segment a-b to the shape s (sampled every 5 mm)."""
    n = int(math.hypot(b[0] - a[0], b[1] - a[1]) / 0.005) + 2
    return min(s.distance(a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t) for t in np.linspace(0, 1, n))


# --------------------------------------------------------------------------- the stalker
def toy_paths(n_worlds, n_steps, dt, seed=0):
    """Deterministic toy motions, one per world: steady circles (predictable) and Lissajous
    figures driven at a stop-and-go rate (pauses, speeds from still to too fast)."""
    rng = np.random.default_rng(seed)
    phi = rng.uniform(0, 2 * np.pi, n_worlds)
    t = np.arange(n_steps + 1) * dt
    rate = np.clip(1.5 * np.sin(0.5 * t[:, None] + phi) + 0.4, 0.0, 2.5)
    rate[:, ::3] = 1.0
    tau = np.cumsum(rate * dt, axis=0)
    x = 2.0 + 1.3 * np.sin(0.9 * tau + phi) + 0.2 * np.sin(3.1 * tau)
    y = 1.5 + 0.9 * np.sin(1.4 * tau + 2 * phi)
    x[:, ::3] = 2.0 + 0.8 * np.cos(0.7 * tau[:, ::3] + phi[::3])
    y[:, ::3] = 1.5 + 0.8 * np.sin(0.7 * tau[:, ::3] + phi[::3])
    vx, vy = np.diff(x, axis=0) / dt, np.diff(y, axis=0) / dt
    return x[:-1], y[:-1], vx, vy


@pytest.mark.parametrize("layout,toy", [("empty", "mouse"), ("living_room", "mouse"), ("living_room", "dot")])
def test_stalker_matches_the_single_stalker_on_the_same_states(layout, toy):
    """N worlds, each fed the states of one single StalkingCat's rollout (kinematic: the cat moves
    by its desired velocity): the same interest, phase and predictability every step; the same
    velocity on the empty layout (away from walls), the same speed everywhere."""
    cfg = make_config(layout=layout, toy=toy, action_mode="continuous")
    shapes = () if layout == "empty" else living_room(W, H)
    N, steps = 12, 300
    params = dict(pounce_error=0.0, pounce_lead=0.5)  # no randomness enters
    singles = [StalkingCat(cfg, **params) for _ in range(N)]
    batch = BatchStalkingCat(cfg, N, (shapes,), **params)
    for c in singles:
        c.reset(np.random.default_rng(0))
    batch.reset(np.ones(N, dtype=bool), np.random.default_rng(0))
    tx, ty, tvx, tvy = toy_paths(N, steps, cfg.dt)
    cat = np.random.default_rng(5).uniform([0.5, 0.5], [1.5, 2.5], (N, 2))
    r = cfg.cat_body.radius
    seen_phases = set()
    for k in range(steps):
        st = state(cat, np.column_stack([tx[k], ty[k]]), np.column_stack([tvx[k], tvy[k]]), shapes)
        bvx, bvy = batch.desired_velocity(st, np.random.default_rng(1))
        for w in range(N):
            svx, svy = singles[w].desired_velocity(world(st, w, shapes))
            c = singles[w]
            assert batch.interest[w] == pytest.approx(c.interest, abs=1e-9), (k, w)
            assert PHASES[batch.phase[w]] == c.phase, (k, w)
            assert batch.predictable[w] == c.predictable, (k, w)
            assert batch.pounces[w] == c.pounces
            assert math.hypot(bvx[w], bvy[w]) == pytest.approx(math.hypot(svx, svy), abs=1e-9), (k, w)
            x, y = cat[w]
            if layout == "empty" and min(x, y, W - x, H - y) > 0.2:
                assert (bvx[w], bvy[w]) == pytest.approx((svx, svy), abs=1e-9), (k, w, c.phase)
            seen_phases.add(c.phase)
            cat[w] = (min(max(x + svx * cfg.dt, r), W - r), min(max(y + svy * cfg.dt, r), H - r))
    assert {"stalk", "crouch", "pounce", "recover"} <= seen_phases, seen_phases


def _crude_physics(pos, v, dt, layouts, lay, r):
    """Move the cats by v over dt in 5 ticks; a tick into furniture or a wall is refused."""
    for _ in range(5):
        nxt = pos + v * dt / 5
        for w in range(len(pos)):
            x, y = nxt[w]
            if r <= x <= W - r and r <= y <= H - r and all(s.distance(x, y) >= r for s in layouts[lay[w]]):
                pos[w] = nxt[w]
    return pos


@pytest.mark.parametrize("name", ["chaser", "stalker"])
def test_cats_get_around_furniture_to_the_toy(name):
    """Cats in random layouts and the living room, moved by their own velocities (a move into
    furniture is refused, so a cat heading into it sticks), reach a toy that is behind furniture.
    The stalker's toy first shows itself (a cat hunts only a toy it saw move), then runs behind
    the furniture, where it wiggles."""
    cfg = make_config(layout="random", action_mode="continuous")
    layouts = tuple(random_layouts(5, seed=7)) + (living_room(W, H),)
    r = cfg.cat_body.radius
    N = 36
    lay = np.arange(N) % len(layouts)
    cls = BATCHED_CATS[name]
    cat = cls(cfg, N, layouts) if name == "chaser" else cls(cfg, N, layouts, walk_away_below=0.0)
    cat.reset(np.ones(N, dtype=bool), np.random.default_rng(0))
    rng = np.random.default_rng(8)
    sight = Sight(layouts)
    pos = np.zeros((N, 2))
    toy = np.zeros((N, 2))
    show = np.zeros((N, 2))
    for w in range(N):  # a toy hidden from the cat, and a place in view of both where it shows itself
        shapes = layouts[lay[w]]
        while True:
            pos[w], toy[w], show[w] = (free_points(shapes, 1, rng, r + 0.05)[0] for _ in range(3))
            hidden = not visible(shapes, *pos[w], *toy[w])
            if hidden and visible(shapes, *pos[w], *show[w]) and visible(shapes, *show[w], *toy[w]):
                break
    assert not sight.visible(lay, pos[:, 0], pos[:, 1], toy[:, 0], toy[:, 1]).any()
    best = np.full(N, np.inf)
    for k in range(400):
        f = min(max((k - 10) / 20, 0.0), 1.0)  # 1 s in view, 2 s running behind cover
        wig = 0.1 * math.sin(k * 0.5)
        at = show + f * (toy - show) + [wig, 0.0]
        v = (toy - show) / 2.0 * (0 < f < 1) + [0.5 * math.cos(k * 0.5), 0.0]  # the wiggle at prey speed
        st = state(pos, at, v, ())
        st.layout = lay
        vx, vy = cat.desired_velocity(st, rng)
        pos = _crude_physics(pos, np.column_stack([vx, vy]), cfg.dt, layouts, lay, r)
        best = np.minimum(best, np.hypot(*(at - pos).T))
    assert np.all(best < 0.8), (best, lay[best >= 0.8])  # within crouching distance at least


# --------------------------------------------------------------------------- chaser, playmeow
@pytest.mark.parametrize("mode", MODES)
def test_batched_chaser_is_n_single_chasers_on_an_empty_layout(mode):
    cfg = make_config(layout="empty", action_mode=mode)
    N = 16
    batch = BatchChaserCat(cfg, N, ((),))
    singles = [ChaserCat(cfg) for _ in range(N)]
    batch.reset(np.ones(N, dtype=bool), np.random.default_rng(0))
    for c in singles:
        c.reset(np.random.default_rng(0))
    rng = np.random.default_rng(9)
    cat = rng.uniform([0.5, 0.5], [3.5, 2.5], (N, 2))
    levels = (np.zeros((N, 2), dtype=np.int64), np.zeros((N, 2), dtype=np.int64))
    tx, ty, tvx, tvy = toy_paths(N, 40, cfg.dt, seed=1)
    for k in range(40):
        st = state(cat, np.column_stack([tx[k], ty[k]]), np.column_stack([tvx[k], tvy[k]]), (), level=levels)
        a = batch.act(st, rng)
        for w in range(N):
            sa = singles[w].act(world(st, w, ()))
            assert np.array_equal(a[w], sa), (k, w, a[w], sa)
        if mode == "discrete":
            d = np.array(R.DISCRETE_ACTIONS)[a]
            levels[0][:, 0] = np.clip(levels[0][:, 0] + d[:, 0], -2, 2)
            levels[1][:, 0] = np.clip(levels[1][:, 0] + d[:, 1], -2, 2)
            v = np.array([R.target_velocity_discrete(lx, ly, cfg.cat_body.v_max)
                          for lx, ly in zip(levels[0][:, 0], levels[1][:, 0])])
        else:
            v = a * cfg.cat_body.v_max
        cat = np.clip(cat + 0.5 * v * cfg.dt, 0.3, [W - 0.3, H - 0.3])
    assert np.array_equal(batch.interest, np.ones(N))


def test_playmeow_follows_its_rules():
    cfg = make_config(layout="empty", toy="dot", action_mode="continuous")
    N = 64
    cat = BatchPlayMeowCat(cfg, N, ((),))
    cat.reset(np.ones(N, dtype=bool), np.random.default_rng(0))
    rng = np.random.default_rng(1)
    pos = np.full((N, 2), [2.0, 1.5])
    near = pos + [0.2, 0.0]  # within the engagement threshold: interest rises, the cat heads for the dot
    st = state(pos, near, np.zeros((N, 2)), ())
    cat.interest[:] = 0.5
    vx, vy = cat.desired_velocity(st, rng)
    assert cat.engaged.all() and np.allclose(cat.interest, 0.55)
    assert np.mean(vx > 0) > 0.9  # toward the dot (noise aside)
    far = pos + [2.5, 0.0]  # out of reach: interest ebbs, the cat wanders slowly
    st = state(pos, far, np.zeros((N, 2)), ())
    vx, vy = cat.desired_velocity(st, rng)
    assert not cat.engaged.any() and np.allclose(cat.interest, 0.54)
    assert (np.hypot(vx, vy) <= cfg.cat_body.v_max + 1e-12).all()


# --------------------------------------------------------------------------- protocol
def _cats(cfg, N, layouts):
    return [BatchStalkingCat(cfg, N, layouts), BatchPlayMeowCat(cfg, N, layouts),
            BatchChaserCat(cfg, N, layouts)]


@pytest.mark.parametrize("mode", MODES)
def test_actions_shapes_dtypes_and_determinism(mode):
    cfg = make_config(layout="living_room", action_mode=mode)
    N = 32
    layouts = (living_room(W, H), ())
    rng = np.random.default_rng(10)
    cat = rng.uniform([0.3, 0.3], [3.7, 2.7], (N, 2))
    tx, ty, tvx, tvy = toy_paths(N, 60, cfg.dt, seed=2)
    for name, cls in BATCHED_CATS.items():
        if name in ("predicted", "external"):  # a trained model, a callable: test_predictor, test_crossplay
            continue
        runs = []
        for _ in range(2):
            c = cls(cfg, N, layouts)
            c.reset(np.ones(N, dtype=bool), np.random.default_rng(11))
            gen = np.random.default_rng(12)
            acts = []
            for k in range(60):
                st = state(cat, np.column_stack([tx[k], ty[k]]), np.column_stack([tvx[k], tvy[k]]), ())
                st.layout = np.arange(N) % 2
                a = c.act(st, gen)
                if mode == "discrete":
                    assert a.shape == (N,) and a.dtype == np.int64 and ((a >= 0) & (a <= 8)).all()
                else:
                    assert a.shape == (N, 2) and a.dtype == np.float32 and (np.abs(a) <= 1).all()
                assert c.interest.shape == (N,) and c.interest.dtype == np.float64
                assert ((c.interest >= 0) & (c.interest <= 1)).all()
                acts.append(a)
            runs.append(np.array(acts))
        assert np.array_equal(runs[0], runs[1]), name


def test_reset_mask_resets_only_the_masked_worlds():
    cfg = make_config(layout="empty", action_mode="continuous")
    N = 10
    tx, ty, tvx, tvy = toy_paths(N, 80, cfg.dt, seed=3)
    cat = np.random.default_rng(13).uniform([0.5, 0.5], [1.5, 2.5], (N, 2))
    mask = np.arange(N) % 3 == 0

    def run(c, start, stop):
        out = None
        for k in range(start, stop):
            st = state(cat, np.column_stack([tx[k], ty[k]]), np.column_stack([tvx[k], tvy[k]]), ())
            out = c.act(st, np.random.default_rng(k))
        return out

    kw = dict(pounce_error=0.0)
    a = BatchStalkingCat(cfg, N, ((),), **kw)
    a.reset(np.ones(N, dtype=bool), np.random.default_rng(0))
    run(a, 0, 50)
    before = (a.interest.copy(), a.phase.copy())
    a.reset(mask, np.random.default_rng(0))
    assert np.all(a.interest[mask] == a.params.initial_interest)
    assert np.all(a.phase[mask] == PHASES.index("stalk"))
    assert (np.array_equal(a.interest[~mask], before[0][~mask])
            and np.array_equal(a.phase[~mask], before[1][~mask]))
    # after the reset: the masked worlds act as a fresh cat's, the others as an un-reset twin's
    twin = BatchStalkingCat(cfg, N, ((),), **kw)
    twin.reset(np.ones(N, dtype=bool), np.random.default_rng(0))
    run(twin, 0, 50)
    fresh = BatchStalkingCat(cfg, N, ((),), **kw)
    fresh.reset(np.ones(N, dtype=bool), np.random.default_rng(0))
    got, kept, new = run(a, 50, 80), run(twin, 50, 80), run(fresh, 50, 80)
    assert np.array_equal(got[~mask], kept[~mask])
    assert np.array_equal(got[mask], new[mask])
    assert np.array_equal(a.interest[mask], fresh.interest[mask])
    for c in _cats(cfg, N, ((),))[1:]:
        c.reset(np.ones(N, dtype=bool), np.random.default_rng(0))
        c.interest[:] = 0.4
        c.reset(mask, np.random.default_rng(0))
        assert np.all(c.interest[mask] == 1.0) and np.all(c.interest[~mask] == 0.4)


def test_bad_arguments_raise_value_errors_naming_them():
    cfg = make_config(layout="empty")
    lay = ((),)
    with pytest.raises(ValueError, match="n_cats"):
        BatchStalkingCat(make_config(n_cats=2), 4, lay)
    with pytest.raises(ValueError, match="agent"):
        BatchChaserCat(cfg, 4, lay, agent="mouse_0")
    with pytest.raises(ValueError, match="n_worlds"):
        BatchPlayMeowCat(cfg, 0, lay)
    with pytest.raises(ValueError, match="config"):
        BatchChaserCat({"layout": "empty"}, 4, lay)
    with pytest.raises(ValueError, match="layouts"):
        BatchChaserCat(cfg, 4, ())
    with pytest.raises(ValueError, match="walk_speed"):
        BatchStalkingCat(cfg, 4, lay, walk_speed=-1.0)
    with pytest.raises(ValueError, match="no_such_field"):
        BatchStalkingCat(cfg, 4, lay, no_such_field=1.0)
    with pytest.raises(ValueError, match="habituation"):
        BatchStalkingCat(cfg, 4, lay, habituation="yes")
    with pytest.raises(ValueError, match="per_motif"):
        BatchStalkingCat(cfg, 4, lay, habituation=[Habituation(), Habituation(per_motif=True)] * 2)
    with pytest.raises(ValueError, match="params"):
        BatchStalkingCat(cfg, 4, lay, params=[StalkingParams()] * 3)
    with pytest.raises(ValueError, match="predict_horizon"):
        BatchStalkingCat(cfg, 4, lay, params=[StalkingParams()] * 3 + [StalkingParams(predict_horizon=2.0)])
    with pytest.raises(ValueError, match="rest_s"):
        BatchStalkingCat(cfg, 4, lay, habituation=Habituation(), rest_s=-1.0)
    with pytest.raises(ValueError, match="params"):
        BatchStalkingCat(cfg, 4, lay, params=StalkingParams(), walk_speed=0.5)
    with pytest.raises(ValueError, match="speed"):
        BatchChaserCat(cfg, 4, lay, speed=-1.0)
    with pytest.raises(ValueError, match="lead"):
        BatchChaserCat(cfg, 4, lay, lead=-1.0)
    with pytest.raises(ValueError, match="speed_range"):
        BatchPlayMeowCat(cfg, 4, lay, speed_range=(0.5, 0.1))
    with pytest.raises(ValueError, match="step_seconds"):
        BatchPlayMeowCat(cfg, 4, lay, step_seconds=0.0)
    with pytest.raises(ValueError, match=r"layouts\[0\]"):
        BatchChaserCat(cfg, 4, ((Box(1.0, 1.0, 0.1, 0.1),),))
    c = BatchChaserCat(cfg, 4, (( Circle(2.0, 1.5, 0.3),),))
    st = state(np.full((4, 2), 1.0), np.full((4, 2), 2.0), np.zeros((4, 2)), ())
    with pytest.raises(ValueError, match="reset"):
        c.act(st, np.random.default_rng(0))
    with pytest.raises(ValueError, match="mask"):
        c.reset(np.ones(3, dtype=bool), np.random.default_rng(0))
    with pytest.raises(ValueError, match="rng"):
        c.reset(np.ones(4, dtype=bool), 0)
    c.reset(np.ones(4, dtype=bool), np.random.default_rng(0))
    with pytest.raises(ValueError, match="st.x"):
        c.act(state(np.full((3, 2), 1.0), np.full((3, 2), 2.0), np.zeros((3, 2)), ()),
              np.random.default_rng(0))
