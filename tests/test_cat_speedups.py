"""The cheaper stalking cat (issue 25) decides bit for bit as before: each faster routine against
the routine it replaced, kept here as the reference, on recorded and random inputs."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest
from scipy.sparse import csgraph

from catmouse.behaviours import StalkingCat
from catmouse.behaviours.batched import BatchStalkingCat
from catmouse.behaviours.control import Planner
from catmouse.behaviours.planner import BatchPlanner, _segment_hits  # noqa: F401 (the old waypoint's)
from catmouse.core.config import make_config
from catmouse.core.layouts import GRID, Box, Circle, living_room, random_layout
from catmouse.tasks import get_task

LAYOUTS = {
    "living_room": None,  # the task's own furniture
    "pieces": (Box(1.0, 0.8, 1.8, 1.4), Circle(2.8, 2.0, 0.35), Box(2.6, 0.3, 3.2, 0.9)),
}
W, H, R = 4.0, 3.0, 0.12


def _planner(name):
    if LAYOUTS[name] is None:
        env = get_task("playmeow_dot-v1").make_env()
        env.reset(seed=0)
        return Planner(env.world.shapes, W, H, env.config.cat_body.radius)
    return Planner(LAYOUTS[name], W, H, R)


def _old_waypoint(p, sx, sy, gx, gy, lookahead=60):
    """Planner.waypoint before issue 25: clear() on the path cells one at a time, farthest first."""
    if p.clear(sx, sy, gx, gy, skip_start=GRID):
        return gx, gy
    cells = p.path(sx, sy, gx, gy, max_cells=lookahead + 1)
    if not cells:
        return gx, gy
    if len(cells) == 1:
        return p.centre(cells[0])
    for c in reversed(cells[1:]):
        px, py = p.centre(c)
        if p.clear(sx, sy, px, py, skip_start=GRID):
            return px, py
    return p.centre(cells[min(2, len(cells) - 1)])


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_clear_from_is_clear_cell_by_cell(name):
    p = _planner(name)
    rng = np.random.default_rng(0)
    cells = rng.integers(p.nx * p.ny, size=300)
    cells[:3] = p.cell(1.0, 1.0)  # a line shorter than skip_start
    answers = set()
    for _ in range(40):
        sx, sy = rng.uniform(0.0, W), rng.uniform(0.0, H)
        skip = GRID if rng.random() < 0.8 else 0.0
        got = p._clear_from(sx, sy, cells, skip_start=skip)
        want = [p.clear(sx, sy, *p.centre(c), skip_start=skip) for c in cells]
        assert got.dtype == bool and got.tolist() == want
        answers |= set(want)
    assert answers == {True, False}


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_waypoint_is_the_old_waypoint(name):
    p, ref = _planner(name), _planner(name)
    rng = np.random.default_rng(1)
    free = np.flatnonzero(~p.occ.ravel())
    blocked = 0
    for _ in range(300):
        sx, sy = p.centre(rng.choice(free))
        sx, sy = sx + rng.uniform(-0.02, 0.02), sy + rng.uniform(-0.02, 0.02)
        gx, gy = p.centre(rng.choice(free))
        got = p.waypoint(sx, sy, gx, gy)
        assert got == _old_waypoint(ref, sx, sy, gx, gy)
        assert all(type(v) is float for v in got)
        blocked += got != (gx, gy)
    assert blocked > 50  # the path search ran often


def test_the_kept_trees_are_dijkstras_and_bounded():
    p = Planner(LAYOUTS["pieces"], W, H, R, trees=3)
    for g in (100, 2000, 100, 3000, 4000, 2000):
        _, pred = csgraph.dijkstra(p.graph, directed=False, indices=g, return_predecessors=True)
        assert np.array_equal(p._tree(g), pred)
        assert len(p._trees) <= 3
    assert list(p._trees) == [3000, 4000, 2000]  # the one asked for longest ago dropped first
    for bad in (0, 2.5, True):  # none kept could not be (the first tree asked for would crash)
        with pytest.raises(ValueError, match="Planner.trees"):
            Planner(LAYOUTS["pieces"], W, H, R, trees=bad)


class _OldPrediction:
    """StalkingCat._prediction_error before issue 25 (the path a deque, searched as an array)."""

    def __init__(self, cat):
        self.dt, self.horizon_steps, self._half_window = cat.dt, cat.horizon_steps, cat._half_window
        self._path = deque(maxlen=int(round(15.0 / cat.dt)))
        self._pending, self._err, self.turn_rate, self._step = deque(), [None, None], 0.0, 0

    def __call__(self, x, y):
        h = self.horizon_steps
        step = self._step
        a = min(1.0, self.dt / 2.0)
        while self._pending and self._pending[0][0] <= step:
            _, preds = self._pending.popleft()
            for k, pr in enumerate(preds):
                e = 1.0 if pr is None else math.hypot(x - pr[0], y - pr[1])
                old = self._err[k]
                self._err[k] = e if old is None else (1 - a) * old + a * e
        path = self._path
        preds = [None, None]
        m = self._half_window
        if len(path) >= 2 * m:
            (x0, y0), (x1, y1) = path[-2 * m], path[-m]
            h1, h2 = math.atan2(y1 - y0, x1 - x0), math.atan2(y - y1, x - x1)
            v = math.hypot(x - x1, y - y1) / m
            w = math.atan2(math.sin(h2 - h1), math.cos(h2 - h1)) / m
            self.turn_rate = w / self.dt
            px, py, hh = x, y, h2 + w * m / 2
            for _ in range(h):
                hh += w
                px += v * math.cos(hh)
                py += v * math.sin(hh)
            preds[0] = (px, py)
            old = len(path) - h - 5
            if old > h + m:
                arr = np.asarray(path)
                cvx, cvy = x - x1, y - y1
                cn = math.hypot(cvx, cvy)
                pts = arr[m:old]
                dis = arr[m:old] - arr[:old - m]
                d2 = (pts[:, 0] - x) ** 2 + (pts[:, 1] - y) ** 2
                same = dis[:, 0] * cvx + dis[:, 1] * cvy > 0.7 * np.hypot(dis[:, 0], dis[:, 1]) * cn
                d2[~same] = np.inf
                j = int(np.argmin(d2))
                if cn > 0 and d2[j] < 0.1 ** 2:
                    j += m
                    preds[1] = (x + arr[j + h, 0] - arr[j, 0], y + arr[j + h, 1] - arr[j, 1])
            self._pending.append((step + h, preds))
        path.append((x, y))
        self._step += 1
        errs = [e for e in self._err if e is not None]
        return min(errs) if errs else None


def _toy_paths(T=700):
    """Recorded-like toy tracks: a figure-8 (a repeated route), a circle on coarse levels, a random
    walk, a toy that stops and goes, one that stands still, and one along a straight line."""
    rng = np.random.default_rng(2)
    t = np.arange(T) * 0.1
    jitter = 0.005 * rng.standard_normal((2, T))
    walk = np.cumsum(0.05 * rng.standard_normal((2, T)), axis=1)
    stop_go = np.where((t % 4) < 2, t % 4, 2.0)
    return {
        "figure8": (2 + 1.2 * np.sin(0.5 * t) + jitter[0], 1.5 + 0.8 * np.sin(t) + jitter[1]),
        "circle": (np.round((2 + np.cos(0.6 * t)) / 0.04) * 0.04,
                   np.round((1.5 + np.sin(0.6 * t)) / 0.04) * 0.04),
        "walk": (2 + walk[0], 1.5 + walk[1]),
        "stop_go": (1 + 0.3 * stop_go + 0.3 * np.floor(t / 4), 1.5 + 0 * t),
        "still": (2 + 0 * t, 1 + 0 * t),
        "line": (0.5 + 0.02 * t, 0.5 + 0.01 * t),
    }


@pytest.mark.parametrize("track", sorted(_toy_paths()))
@pytest.mark.parametrize("control_hz", [10.0, 5.0, 20.0])  # other windows: 15 s, half-window, horizon
def test_prediction_error_is_the_old_one(track, control_hz):
    cat = StalkingCat(make_config(control_hz=control_hz, physics_hz=40.0), "cat_0")
    xs, ys = _toy_paths()[track]
    for episode in range(2):  # and again after a reset
        cat.reset(np.random.default_rng(0))
        ref = _OldPrediction(cat)
        hits = 0
        for x, y in zip(xs.tolist()[:600 - 300 * episode], ys.tolist()):
            got, want = cat._prediction_error(x, y), ref(x, y)
            cat._step += 1  # as _hunt does
            assert got == want and cat.turn_rate == ref.turn_rate
            hits += ref._pending[-1][1][1] is not None if ref._pending else 0
        assert cat._path == list(ref._path)
    if track in ("figure8", "circle") and control_hz >= 10:  # (at 5 Hz a lap is longer than the 15 s kept)
        assert hits > 50  # the repeated-route predictor found its earlier points


class _OldBatchPrediction(BatchStalkingCat):
    """BatchStalkingCat with its _prediction_error before issue 25 (the route search on every
    candidate of every world)."""

    def _prediction_error(self, x, y):
        h, m, P = self.horizon_steps, self._half_window, self._path_len
        k, g = self._step, self._clock
        a = min(1.0, self.dt / 2.0)
        made = lambda s: np.minimum(s, P) >= 2 * m  # noqa: E731  (a prediction is made at step s)
        due = (k >= h) & made(k - h)
        pr = self._preds[g % h]                                    # made h acts ago: (N, 2, 2)
        e = np.where(np.isnan(pr[..., 0]), 1.0, np.hypot(x[:, None] - pr[..., 0], y[:, None] - pr[..., 1]))
        old = self._err
        self._err = np.where(due[:, None], np.where(np.isnan(old), e, (1 - a) * old + a * e), old)
        # new predictions, where the path is long enough
        n_path = np.minimum(k, P)
        chrono = self._path[:, g % P:g % P + P]              # (5, P, N): the last P acts, oldest first
        x0, y0 = chrono[0, P - 2 * m], chrono[1, P - 2 * m]
        x1, y1 = chrono[0, P - m], chrono[1, P - m]
        h1, h2 = np.arctan2(y1 - y0, x1 - x0), np.arctan2(y - y1, x - x1)
        cvx, cvy = x - x1, y - y1                             # the last half-window's chord
        cn = np.hypot(cvx, cvy)
        v = cn / m
        w = np.arctan2(np.sin(h2 - h1), np.cos(h2 - h1)) / m
        with np.errstate(invalid="ignore"):
            self.turn_rate = np.where(made(k), w / self.dt, 0.0)
        # h steps at constant speed and turn rate; cumulative sums add in the single cat's order
        hh = np.cumsum(np.vstack([h2 + w * m / 2, np.broadcast_to(w, (h, len(w)))]), axis=0)[1:]
        px = np.cumsum(np.vstack([x, v * np.cos(hh)]), axis=0)[-1]
        py = np.cumsum(np.vstack([y, v * np.sin(hh)]), axis=0)[-1]
        preds = np.full((self.n_worlds, 2, 2), np.nan)
        ok = made(k)
        preds[ok, 0, 0], preds[ok, 0, 1] = px[ok], py[ok]
        # the repeated route: the nearest earlier point heading the same way (first in time order)
        route = ok & (n_path - h - 5 > h + m)
        if route.any():
            end = P - h - 5                                   # the single cat's `old`, in the window
            n = end - m
            if self._scratch.get("route", np.empty(0)).shape != (3, n, self.n_worlds):
                self._scratch["route"] = np.empty((3, n, self.n_worlds))
                self._scratch["bad"] = np.empty((n, self.n_worlds), dtype=bool)
            d2, a, b = self._scratch["route"]                 # (candidates, N) scratch, no allocations
            bad = self._scratch["bad"]
            np.subtract(chrono[0, m:end], x, out=d2)          # d2 = ex * ex + ey * ey, as the single cat
            np.multiply(d2, d2, out=d2)
            np.subtract(chrono[1, m:end], y, out=a)
            np.multiply(a, a, out=a)
            np.add(d2, a, out=d2)
            np.multiply(chrono[2, m:end], cvx, out=a)        # not the same way
            np.multiply(chrono[3, m:end], cvy, out=b)
            np.add(a, b, out=a)
            np.multiply(chrono[4, m:end], cn, out=b)
            np.less_equal(a, b, out=bad)
            short = n_path < P                                # candidates from before the episode
            if short.any():
                bad |= np.arange(m, end)[:, None] < P - n_path + m
            np.copyto(d2, np.inf, where=bad)
            # a hit: the least d2 of the same-way candidates is within 0.1 m (then it is no inf);
            # its first index is looked up in the worlds that hit only (argmin over axis 0 is slow)
            hit = route & (cn > 0) & (d2.min(axis=0) < 0.1 ** 2)
            cols = np.nonzero(hit)[0]
            if cols.size:
                cj = m + np.argmin(d2[:, cols], axis=0)       # the single cat's j (after its += m)
                preds[cols, 1, 0] = x[cols] + chrono[0, cj + h, cols] - chrono[0, cj, cols]
                preds[cols, 1, 1] = y[cols] + chrono[1, cj + h, cols] - chrono[1, cj, cols]
        self._preds[g % h] = preds
        # append: the position, its chord over the last half-window and 0.7 x the chord's length
        sample = np.stack([x, y, cvx, cvy, 0.7 * cn])
        self._path[:, g % P] = sample
        self._path[:, g % P + P] = sample
        return np.fmin(self._err[:, 0], self._err[:, 1])


def _batch_tracks(N, T):
    """(T, N) toy positions: the tracks of _toy_paths, each on several worlds, shifted in time."""
    paths = list(_toy_paths(T + 40 * N).values())
    xs = np.stack([paths[w % len(paths)][0][3 * w:3 * w + T] for w in range(N)], axis=1)
    ys = np.stack([paths[w % len(paths)][1][3 * w:3 * w + T] for w in range(N)], axis=1)
    return xs, ys


@pytest.mark.parametrize("control_hz", [10.0, 20.0])
def test_batched_prediction_error_is_the_old_one(control_hz):
    config = make_config(control_hz=control_hz, physics_hz=40.0)
    N, T = 24, 500
    layouts = ((),)
    new, old = (cls(config, N, layouts) for cls in (BatchStalkingCat, _OldBatchPrediction))
    rng = np.random.default_rng(5)
    for cat in (new, old):
        cat.reset(np.ones(N, dtype=bool), np.random.default_rng(0))
    xs, ys = _batch_tracks(N, T)
    hits = 0
    for k in range(T):
        if k % 97 == 50:  # some worlds start a new episode
            mask = rng.random(N) < 0.3
            for cat in (new, old):
                cat.reset(mask, np.random.default_rng(0))
        got, want = new._prediction_error(xs[k], ys[k]), old._prediction_error(xs[k], ys[k])
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(new._preds, old._preds)
        np.testing.assert_array_equal(new.turn_rate, old.turn_rate)
        hits += int(np.isfinite(old._preds[old._clock % old.horizon_steps, :, 1, 0]).sum())
        for cat in (new, old):
            cat._step += 1
            cat._clock += 1
    assert hits > 1000  # the repeated-route predictor found earlier points often


class _OldBatchPlanner(BatchPlanner):
    """BatchPlanner with its waypoint before issue 25 (the start and the goal pushed out of the
    octagons in two passes)."""

    def waypoint(self, layout, sx, sy, gx, gy, arrived: float = 0.02):
        """(N,) points to head for from (sx, sy) to reach the free goal (gx, gy) around the
        furniture: the goal itself when the straight line is clear (or no route exists)."""
        lo, hi, ok = self.lo[layout], self.hi[layout], self.shape_ok[layout]
        s_x, s_y = self._clamp(sx, sy)
        g_x, g_y = self._clamp(gx, gy)
        cs, cg = self._cell(s_x, s_y), self._cell(g_x, g_y)
        # only the ends in cells near an octagon can be in one: push those out (exactly as all)
        n = np.nonzero(self.touch[layout, cs] | self.touch[layout, cg])[0]
        exact = np.zeros(len(layout), dtype=bool)
        if n.size:
            ln, hn, on = lo[n], hi[n], ok[n]
            s_x[n], s_y[n] = self._push_out(ln, hn, on, s_x[n], s_y[n])
            g_x[n], g_y[n] = self._push_out(ln, hn, on, g_x[n], g_y[n])
            cs[n], cg[n] = self._cell(s_x[n], s_y[n]), self._cell(g_x[n], g_y[n])
            # a piece still containing an end (overlapping pieces, a tight corner) does not block it
            ok[n] = on & ~self._inside(ln, hn, on, s_x[n], s_y[n]) & ~self._inside(ln, hn, on, g_x[n], g_y[n])
            exact[n] = (ok[n] != on).any(axis=-1)
        blocked = _segment_hits(s_x, s_y, g_x, g_y, lo, hi, ok)
        wx, wy = np.array(gx, dtype=np.float64), np.array(gy, dtype=np.float64)
        rows = np.nonzero(blocked)[0]
        if rows.size == 0 or self.node_ok.shape[1] == 0:
            return wx, wy
        lb = layout[rows]
        nodes, nok = self.nodes[lb], self.node_ok[lb]           # (m, K, 2), (m, K)
        ends_x = np.concatenate([s_x[rows], g_x[rows]])
        ends_y = np.concatenate([s_y[rows], g_y[rows]])
        hidden = self._hidden(np.concatenate([lb, lb]), np.concatenate([cs[rows], cg[rows]]), ends_x, ends_y,
                              np.concatenate([ok[rows], ok[rows]]),
                              np.concatenate([exact[rows], exact[rows]]))
        ends_x, ends_y = ends_x[:, None], ends_y[:, None]
        m = rows.size
        seen_s, seen_g = nok & ~hidden[:m], nok & ~hidden[m:]
        ds = np.hypot(nodes[..., 0] - ends_x[:m], nodes[..., 1] - ends_y[:m])
        dg = np.hypot(nodes[..., 0] - ends_x[m:], nodes[..., 1] - ends_y[m:])
        cg = np.where(seen_g, dg, np.inf)
        dist = self.dist[0][None] if len(self.layouts) == 1 else self.dist[lb]
        via = dist + cg[:, None, :]                             # (m, K first, K last)
        last = np.argmin(via, axis=-1)
        cost = np.where(seen_s, ds, np.inf) + np.take_along_axis(via, last[..., None], axis=-1)[..., 0]
        first = np.argmin(cost, axis=-1)
        r = np.arange(m)
        found = np.isfinite(cost[r, first])
        # at the first node already: head for the one after it (or the goal, when it is the last)
        j = last[r, first]
        step = np.where((ds[r, first] < arrived) & (first != j), self.next[lb, first, j], first)
        at_last = (ds[r, first] < arrived) & (first == j)
        pick = found & ~at_last
        wx[rows[pick]] = nodes[r, step, 0][pick]
        wy[rows[pick]] = nodes[r, step, 1][pick]
        return wx, wy


@pytest.mark.parametrize("which", ["living_room", "random"])
def test_batched_waypoint_is_the_old_one(which):
    cfg = make_config()
    rng = np.random.default_rng(7)
    layouts = ((living_room(4.0, 3.0),) if which == "living_room" else
               tuple(random_layout(rng, 4.0, 3.0, [], cfg.room.random_count, cfg.room.random_size,
                                   cfg.room.max_coverage, clearance=0.1) for _ in range(4)))
    new, old = (cls(layouts, 4.0, 3.0, cfg.cat_body.radius) for cls in (BatchPlanner, _OldBatchPlanner))
    N = 4000  # ends anywhere: in the open, near furniture, inside it, at the walls
    lay = rng.integers(len(layouts), size=N)
    sx, sy, gx, gy = (rng.uniform(0.0, size, N) for size in (4.0, 3.0, 4.0, 3.0))
    gx, gy = new.free_goal(lay, gx, gy)
    got, want = new.waypoint(lay, sx, sy, gx, gy), old.waypoint(lay, sx, sy, gx, gy)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert np.count_nonzero(got[0] != gx) > 200  # many lines were blocked
    assert np.count_nonzero(new.touch[lay, new._cell(sx, sy)]) > 100  # many starts were pushed out


@pytest.mark.parametrize("n_layouts", [1, 3])
def test_sight_with_one_layout_or_several_is_the_single_visible(n_layouts):
    """One layout takes the broadcast path (no per-world copies of the furniture), several the
    gathered one: both give control.visible and inside_furniture's answers."""
    from catmouse.behaviours.control import inside_furniture, visible
    from catmouse.behaviours.planner import Sight

    rng = np.random.default_rng(11)
    layouts = (living_room(4.0, 3.0), LAYOUTS["pieces"], (Circle(2.0, 1.5, 0.5),))[:n_layouts]
    sight = Sight(layouts)
    N = 1500
    lay = rng.integers(n_layouts, size=N)
    p = rng.uniform([0, 0, 0, 0], [4.0, 3.0, 4.0, 3.0], (N, 4))
    p[:100, 2] = p[:100, 0]  # vertical and horizontal segments: the parallel cases
    p[100:200, 3] = p[100:200, 1]
    got = sight.visible(lay, p[:, 0], p[:, 1], p[:, 2], p[:, 3])
    inside = sight.inside(lay, p[:, 0], p[:, 1])
    assert got.tolist() == [visible(layouts[k], *q) for k, q in zip(lay, p)]
    assert inside.tolist() == [inside_furniture(layouts[k], q[0], q[1]) for k, q in zip(lay, p)]
    assert 0 < got.sum() < N and 0 < inside.sum() < N


def test_batched_level_targets_are_made_once_read_only_and_by_the_scalar_rule():
    from catmouse.behaviours.batched import _LEVELS, _level_targets
    from catmouse.core import rules

    t = _level_targets(1.5)
    assert _level_targets(1.5) is t and not t.flags.writeable
    assert t.tolist() == [list(rules.target_velocity_discrete(int(a), int(b), 1.5)) for a, b in _LEVELS]
    with pytest.raises(ValueError):
        t[0, 0] = 0.0
