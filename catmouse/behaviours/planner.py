"""Sight lines, free floor and paths around the furniture for many worlds at once, on numpy arrays.

What the batched cats (:mod:`catmouse.behaviours.batched`) and toys
(:mod:`catmouse.behaviours.batched_toys`) know of a room; each class is built once per tuple of
layouts and answers for (N,) worlds given their (N,) layout indices:

* :class:`Sight`: :func:`catmouse.behaviours.control.visible` and
  :func:`~catmouse.behaviours.control.inside_furniture` on arrays (the same answers).
* :class:`OccupancyGrids`: the 5 cm occupancy grids and the cell test of
  :class:`catmouse.behaviours.control.Planner`.
* :class:`BatchPlanner`: where a disc heads next on its way to a goal around the furniture.

How :class:`BatchPlanner` plans, and why it differs from :class:`~catmouse.behaviours.control.Planner`
(the batched cats' one deliberate change): the single cats plan on a 5 cm occupancy grid with
a Dijkstra search per goal (:class:`catmouse.behaviours.control.Planner`), too costly per world
and step. :class:`BatchPlanner` keeps the grid only to move a goal the cat cannot reach to the
nearest free cell (exactly as the single cats do) and plans on a **visibility graph**: each piece
of furniture, inflated by the cat's radius + 1 cm (the Planner's margin), is a convex octagon
(boxes: the rounded box's circumscribed octagon; circles: the disc's), whose vertices, 1 cm
further out, are the graph's nodes (those inside the room and outside every other piece); edges
join the nodes that see each other, with all-pairs shortest paths precomputed per layout
(Floyd–Warshall). Per step the cat heads straight for the goal when the straight line keeps its
disc off every octagon (Liang–Barsky over the octagon's four slabs), else for the first node of
the shortest start → node … node → goal path (among the nodes visible from the start and from
the goal; a node's visibility is read from per-cell tables of the nodes seen from / hidden
from the whole cell, and from precomputed shadow half-planes where a shadow's edge crosses the
cell; only ends in cells near an octagon are pushed out of it: the same answers as doing the
geometry everywhere, see ``BatchPlanner.__init__``). Where the straight line is clear both
planners head for the goal itself, so there the batched cats match the single ones (tests check
it); elsewhere the routes may differ (the octagon is at most 8 % of the inflation wider than the
grid's rounded shape at a corner), both going around the furniture. With no route (a goal in a
pocket the octagons close), the cat heads for the goal, as the single cat does without a path.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from catmouse.core.layouts import GRID, Box, Circle, coerce_shapes, occupancy

__all__ = ["Sight", "OccupancyGrids", "BatchPlanner"]


# --------------------------------------------------------------------------- layouts on arrays
def _padded(rows: list, width: int, fill: float = 0.0) -> tuple:
    """Per-layout lists of rows -> an (L, max rows, width) array and its (L, max rows) mask."""
    n = max([len(r) for r in rows] + [1])
    out = np.full((len(rows), n, width), fill)
    ok = np.zeros((len(rows), n), dtype=bool)
    for i, r in enumerate(rows):
        if r:
            out[i, :len(r)] = r
            ok[i, :len(r)] = True
    return out, ok


def _layouts(layouts) -> tuple:
    if isinstance(layouts, (str, bytes)) or not hasattr(layouts, "__iter__"):
        raise ValueError(f"layouts={layouts!r}: must be a tuple of layouts (tuples of Box/Circle)")
    out = []
    for i, lay in enumerate(layouts):
        try:
            out.append(coerce_shapes(lay))
        except ValueError as e:
            raise ValueError(f"layouts[{i}]: {e}") from None
    if not out:
        raise ValueError("layouts=(): needs at least one layout (() is the empty room)")
    return tuple(out)


class Sight:
    """The furniture of every layout as padded arrays, for sight lines over many worlds.

    :meth:`visible` is :func:`catmouse.behaviours.control.visible` (the same float operations, so
    the same answers) and :meth:`inside` is :func:`catmouse.behaviours.control.inside_furniture`,
    each for (N,) points in worlds of (N,) layout indices.
    """

    def __init__(self, layouts):
        self.layouts = _layouts(layouts)
        self.boxes, self.box_ok = _padded([[s.bounds for s in lay if isinstance(s, Box)]
                                           for lay in self.layouts], 4)
        self.circles, self.circle_ok = _padded([[(s.x, s.y, s.r) for s in lay if isinstance(s, Circle)]
                                                for lay in self.layouts], 3)

    def inside(self, layout, x, y):
        """(N,) bool: the point lies in (or on) a piece of furniture."""
        return self._in_box(layout, x, y).any(axis=1) | self._in_circle(layout, x, y).any(axis=1)

    def _of(self, rows, layout):
        """Each world's row of `rows` (per layout); with one layout, that row for all (broadcast)."""
        return rows[:1] if len(self.layouts) == 1 else rows[layout]

    def _in_box(self, layout, x, y):
        b = self._of(self.boxes, layout)
        x, y = x[:, None], y[:, None]
        return ((b[..., 0] <= x) & (x <= b[..., 2]) & (b[..., 1] <= y) & (y <= b[..., 3])
                & self._of(self.box_ok, layout))

    def _in_circle(self, layout, x, y):
        c = self._of(self.circles, layout)
        ex, ey = x[:, None] - c[..., 0], y[:, None] - c[..., 1]
        return (ex * ex + ey * ey <= c[..., 2] * c[..., 2]) & self._of(self.circle_ok, layout)

    def visible(self, layout, x0, y0, x1, y1):
        """(N,) bool: no piece of furniture stands between (x0, y0) and (x1, y1); a piece that
        contains either end does not hide it."""
        skip_b = self._in_box(layout, x0, y0) | self._in_box(layout, x1, y1)
        skip_c = self._in_circle(layout, x0, y0) | self._in_circle(layout, x1, y1)
        b = self._of(self.boxes, layout)
        ax, ay = x0[:, None], y0[:, None]
        dx, dy = (x1 - x0)[:, None], (y1 - y0)[:, None]
        # Liang–Barsky, as segment_hits_box: a side parallel to the segment and outside misses
        shape = (len(x0), b.shape[1])
        t0 = np.zeros(shape)
        t1 = np.ones(shape)
        miss = np.zeros(shape, dtype=bool)
        for p, q in ((-dx, ax - b[..., 0]), (dx, b[..., 2] - ax), (-dy, ay - b[..., 1]),
                     (dy, b[..., 3] - ay)):
            flat = p == 0.0
            miss |= flat & (q < 0.0)
            t = q / np.where(flat, 1.0, p)
            t0 = np.where(~flat & (p < 0.0), np.maximum(t0, t), t0)
            t1 = np.where(~flat & (p > 0.0), np.minimum(t1, t), t1)
        hit_b = ~miss & (t0 <= t1) & self._of(self.box_ok, layout) & ~skip_b
        c = self._of(self.circles, layout)
        L2 = dx * dx + dy * dy
        t = np.where(L2 == 0.0, 0.0,
                     np.maximum(0.0, np.minimum(1.0, ((c[..., 0] - ax) * dx + (c[..., 1] - ay) * dy)
                                                           / np.where(L2 == 0.0, 1.0, L2))))
        px, py = ax + t * dx - c[..., 0], ay + t * dy - c[..., 1]
        hit_c = (px * px + py * py <= c[..., 2] * c[..., 2]) & self._of(self.circle_ok, layout) & ~skip_c
        return ~(hit_b.any(axis=1) | hit_c.any(axis=1))


# --------------------------------------------------------------------------- planning
_SQRT2 = math.sqrt(2.0)
_DIRS = ((1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0, -1.0))
"""The slab directions of an octagon: x, y, x + y, x - y."""
_NORMS = np.array([1.0, 1.0, _SQRT2, _SQRT2])
_UNIT = np.array([(-ex, -ey) for ex, ey in _DIRS] + list(_DIRS)) / np.concatenate([_NORMS, _NORMS])[:, None]
"""(8, 2): the outward unit normal of each face: the four low faces, then the four high ones."""


def _project(x, y):
    """The coordinates along the slab directions: (..., 4)."""
    return np.stack([x, y, x + y, x - y], axis=-1)


def _segment_hits(ax, ay, bx, by, lo, hi, ok):
    """Whether the segments a-b meet any of the convex shapes ``lo <= proj <= hi`` (closed).

    `ax` … `by` broadcast to a shape X; `lo`, `hi`: X + (S, 4) (broadcastable), `ok`: X + (S,).
    Liang–Barsky over the four slab directions. Returns X bool.
    """
    pa = _project(ax, ay)
    dp = _project(bx, by) - pa
    inv = 1.0 / np.where(dp == 0.0, 1e-300, dp)  # a parallel slab: t is ±huge (or 0 on its side)
    t0 = t1 = None
    with np.errstate(over="ignore"):
        for k in range(4):
            p, v = pa[..., k, None], inv[..., k, None]
            ta, tb = (lo[..., k] - p) * v, (hi[..., k] - p) * v
            lo_t, hi_t = np.minimum(ta, tb), np.maximum(ta, tb)
            t0 = np.maximum(lo_t, 0.0) if t0 is None else np.maximum(t0, lo_t)
            t1 = np.minimum(hi_t, 1.0) if t1 is None else np.minimum(t1, hi_t)
    return ((t0 <= t1) & ok).any(axis=-1)


def _inflated(s, inflate: float) -> tuple:
    """``(x0, y0, x1, y1, rho)``: a box's bounds grown by rho = `inflate`, or a circle's centre as a
    point grown by rho = r + `inflate` (the octagons below are built around these)."""
    if isinstance(s, Box):
        return s.bounds + (inflate,)
    return s.x, s.y, s.x, s.y, s.r + inflate


def _octagons(shapes, inflate: float) -> list:
    """Each piece inflated by `inflate` as octagon slabs: a row (lo x, y, x+y, x-y, hi x, y, x+y, x-y)."""
    rows = []
    for s in shapes:
        x0, y0, x1, y1, rho = _inflated(s, inflate)
        d = rho * _SQRT2
        rows.append((x0 - rho, y0 - rho, x0 + y0 - d, x0 - y1 - d, x1 + rho, y1 + rho,
                     x1 + y1 + d, x1 - y0 + d))
    return rows


def _octagon_vertices(shapes, inflate: float) -> list:
    """The eight vertices of each piece's octagon inflated by `inflate`, around each piece."""
    out = []
    for s in shapes:
        x0, y0, x1, y1, rho = _inflated(s, inflate)
        c = rho * (_SQRT2 - 1.0)
        out += [(x0 - rho, y0 - c), (x0 - c, y0 - rho), (x1 + c, y0 - rho), (x1 + rho, y0 - c),
                (x1 + rho, y1 + c), (x1 + c, y1 + rho), (x0 - c, y1 + rho), (x0 - rho, y1 + c)]
    return out


class OccupancyGrids:
    """The 5 cm occupancy grids of :func:`catmouse.core.layouts.occupancy` for a disc of radius
    `inflate`, one per layout, and the cell test of :meth:`catmouse.behaviours.control.Planner.occupied`
    on arrays: ``occupied(layout, x, y)``."""

    def __init__(self, layouts, width: float, height: float, inflate: float):
        self.width, self.height = float(width), float(height)
        occ = np.array([occupancy(lay, width, height, inflate) for lay in layouts])
        self.ny, self.nx = occ.shape[1:]
        self.occ = occ.reshape(len(occ), -1)
        """(L, ny * nx) bool: the disc's centre cannot be in the cell."""

    def occupied(self, layout, x, y):
        """Bool arrays: the disc's centre cannot be at (x, y) in the rooms `layout` (the Planner's
        cell test; outside the room counts as occupied)."""
        inside = (x >= 0.0) & (x < self.width) & (y >= 0.0) & (y < self.height)
        return ~inside | self.occ[layout, self._cell(x, y)]

    def _cell(self, x, y):
        c = np.minimum(np.maximum((x / GRID).astype(np.int64), 0), self.nx - 1)
        r = np.minimum(np.maximum((y / GRID).astype(np.int64), 0), self.ny - 1)
        return r * self.nx + c


class BatchPlanner(OccupancyGrids):
    """Paths around the furniture for a disc of `radius`, for many worlds at once.

    Built once per set of layouts (see the module docstring): the 5 cm occupancy grid of
    :class:`catmouse.behaviours.control.Planner` (the same cells and nearest free cells), and per
    layout a visibility graph over the vertices of the furniture's octagons with all-pairs shortest
    paths. ``free_goal`` moves goals the disc cannot reach to the nearest free cell; ``waypoint``
    is where to head next.
    """

    def __init__(self, layouts, width: float, height: float, radius: float, margin: float = 0.01,
                 node_gap: float = 0.01):
        self.layouts = _layouts(layouts)
        inflate = radius + margin
        self.inflate = inflate
        # the grid, exactly as Planner builds it (same occupancy, same nearest free cells)
        super().__init__(self.layouts, width, height, inflate)
        idx = np.arange(self.ny * self.nx)
        near = []
        for o in self.occ.reshape(-1, self.ny, self.nx):
            if (~o).any():
                n = ndimage.distance_transform_edt(o, return_distances=False, return_indices=True)
                near.append((n[0] * self.nx + n[1]).ravel())
            else:
                near.append(idx)
        self.near = np.array(near, dtype=np.int64)
        # octagons (L, S, 4) and graph nodes (L, K, 2)
        octs, self.shape_ok = _padded([_octagons(lay, inflate) for lay in self.layouts], 8, fill=np.inf)
        self.lo, self.hi = octs[..., :4], octs[..., 4:]
        self.lo[~self.shape_ok], self.hi[~self.shape_ok] = np.inf, -np.inf
        nodes = []
        for i, lay in enumerate(self.layouts):
            v = np.array(_octagon_vertices(lay, inflate + node_gap)).reshape(-1, 2)
            if len(v):
                keep = (self._in_room(v[:, 0], v[:, 1], 0.0)
                        & ~self._inside(self.lo[i], self.hi[i], self.shape_ok[i], v[:, 0], v[:, 1])
                        .any(axis=-1))
                v = v[keep]
            nodes.append([tuple(p) for p in v])
        self.nodes, self.node_ok = _padded(nodes, 2)
        L, K = self.node_ok.shape
        self.shadows = np.array([self._shadows(i) for i in range(L)])   # (L, K * S * 3, 3)
        self.dist = np.full((L, K, K), np.inf)
        self.next = np.tile(np.arange(K), (L, K, 1))
        for i in range(L):
            self.dist[i], self.next[i] = self._shortest_paths(i)
        # Per-cell tables (the 5 cm grid above), so that a step looks up what it can instead of
        # doing geometry; both are conservative, and a step does the exact test where they cannot
        # answer, so the answers are those of the geometry itself:
        # * ``touch`` (L, cells) bool, 1 byte a cell (4.8 kB a layout in a 4 x 3 m room): the cell
        #   comes within 2 mm of an octagon. A point in a cell without it is in no octagon, so
        #   pushing it out leaves it where it is and it blocks no piece of the route's ends.
        # * ``seen_all``, ``hidden_all`` (L, cells, ceil(K / 8)) uint8, node bits packed (np.packbits,
        #   big-endian bits; 2 x 4800 x 3 B = 29 kB a layout with K = 24 nodes, 48 kB with K = 40):
        #   node k is visible from every point of the cell / hidden from every point of it (the cell
        #   entirely outside every shadow of node k, or entirely inside one, by 1e-6 of the
        #   half-planes' values). Neither bit: a shadow's edge crosses the cell, and :meth:`_hidden`
        #   evaluates that node's shadows at the point.
        tables = [self._cell_tables(i) for i in range(L)]
        self.touch = np.array([t[0] for t in tables]).reshape(L, -1)
        self.seen_all = np.array([t[1] for t in tables]).reshape(L, self.ny * self.nx, -1)
        self.hidden_all = np.array([t[2] for t in tables]).reshape(L, self.ny * self.nx, -1)

    # ------------------------------------------------------------------ geometry
    def _in_room(self, x, y, eps):
        a = self.inflate + eps
        return (x >= a) & (x <= self.width - a) & (y >= a) & (y <= self.height - a)

    @staticmethod
    def _inside(lo, hi, ok, x, y):
        """(..., S) bool: the points (...) inside (or on) each octagon."""
        p = _project(x, y)[..., None, :]
        return ((p >= lo) & (p <= hi)).all(axis=-1) & ok

    def _shadows(self, i: int) -> np.ndarray:
        """The shadow each octagon of layout `i` casts seen from each node, as three half-planes
        ``a x + b y + c >= 0`` (rows (K * S * 3, 3)): a point outside the octagon is hidden from the
        node iff it is in all three — inside the cone of the two tangents from the node, and beyond
        the chord between the tangent vertices (the octagon is convex and the node outside it)."""
        K, S = self.node_ok.shape[1], self.shape_ok.shape[1]
        out = np.zeros((K, S, 3, 3))
        out[..., 2] = -1.0  # padding: never hidden
        verts = np.array(_octagon_vertices(self.layouts[i], self.inflate)).reshape(-1, 8, 2)
        for j in range(K):
            if not self.node_ok[i, j]:
                continue
            n = self.nodes[i, j]
            for k, v in enumerate(verts):
                d = v - n
                c = v.mean(axis=0) - n
                ang = np.arctan2(d[:, 1], d[:, 0]) - math.atan2(c[1], c[0])
                ang = (ang + math.pi) % (2 * math.pi) - math.pi
                d1, d2 = d[np.argmin(ang)], d[np.argmax(ang)]   # clockwise-most, counter-clockwise-most
                t1 = v[np.argmin(ang)]
                chord = v[np.argmax(ang)] - t1
                u = np.array([chord[1], -chord[0]])
                if u @ (n - t1) > 0:
                    u = -u
                out[j, k, 0] = (-d1[1], d1[0], d1[1] * n[0] - d1[0] * n[1])
                out[j, k, 1] = (d2[1], -d2[0], -d2[1] * n[0] + d2[0] * n[1])
                out[j, k, 2] = (u[0], u[1], -(u @ t1))
        return out.reshape(K * S * 3, 3)

    def hidden(self, layout, x, y, ok):
        """(m, K) bool: node k of each world's layout is hidden from (x, y) by an octagon that
        `ok` (m, S) lets count; (x, y) outside the counted octagons."""
        K, S = self.node_ok.shape[1], self.shape_ok.shape[1]
        if len(self.layouts) == 1:  # one layout: one matrix product
            f = (self.shadows[0] @ np.stack([x, y, np.ones_like(x)])).T
        else:
            a = self.shadows[layout]
            f = a[..., 0] * x[:, None] + a[..., 1] * y[:, None] + a[..., 2]
        inside = f.reshape(len(x), K, S, 3).min(axis=-1) >= 0.0
        return (inside & ok[:, None, :]).any(axis=-1)

    def _cell_tables(self, i: int) -> tuple:
        """Layout `i`'s rows of ``touch`` (ny, nx), ``seen_all`` and ``hidden_all`` (ny, nx, bytes)."""
        K, S = self.node_ok.shape[1], self.shape_ok.shape[1]
        nx, ny, e = self.nx, self.ny, 1e-9      # cells a hair wider: x / GRID rounds either way
        x0, y0 = np.arange(nx) * GRID - e, np.arange(ny) * GRID - e
        x1, y1 = x0 + GRID + 2 * e, y0 + GRID + 2 * e
        # touch: the cell and an octagon (2 mm larger) overlap on all four slab directions
        # (separating axes: the octagon's faces lie across them, the cell's across x and y)
        lo, hi = self.lo[i][:, None, None, :] - 2e-3, self.hi[i][:, None, None, :] + 2e-3   # (S, 1, 1, 4)
        cell_lo = np.stack(np.broadcast_arrays(x0[None, :], y0[:, None], x0[None, :] + y0[:, None],
                                               x0[None, :] - y1[:, None]), axis=-1)
        cell_hi = np.stack(np.broadcast_arrays(x1[None, :], y1[:, None], x1[None, :] + y1[:, None],
                                               x1[None, :] - y0[:, None]), axis=-1)
        touch = ((lo <= cell_hi) & (cell_lo <= hi)).all(axis=-1).any(axis=0)           # (ny, nx)
        # shadows: per half-plane a x + b y + c and row of cells, its least and greatest value over
        # a cell is linear in the column j, C + a GRID j; solve for the columns where it is >= eps
        # (the whole cell inside) and where it is <= -eps (the whole cell outside), intervals.
        hp = self.shadows[i].reshape(K, S, 3, 3)
        a, b, c = hp[..., 0, None], hp[..., 1, None], hp[..., 2, None]                # (K, S, 3, 1)
        eps = 1e-6
        c_in = c + np.minimum(b * y0, b * y1) + np.where(a >= 0, -a * e, a * (GRID + e))   # (K, S, 3, ny)
        c_out = c + np.maximum(b * y0, b * y1) + np.where(a >= 0, a * (GRID + e), -a * e)
        slope = np.where(a == 0, 1.0, a * GRID)
        with np.errstate(invalid="ignore"):
            t_in = np.clip((eps - c_in) / slope, -2, nx + 2)       # inside from/up to this column
            t_out = np.clip((-eps - c_out) / slope, -2, nx + 2)    # outside up to/from this column
        pos, neg = a > 0, a < 0
        flat_in, flat_out = (a == 0) & (c_in >= eps), (a == 0) & (c_out <= -eps)
        # the whole cell inside the half-plane: columns [in_lo, in_hi)
        in_lo = np.where(pos, np.ceil(t_in), np.where(neg | flat_in, 0, nx))
        in_hi = np.where(neg, np.floor(t_in) + 1, np.where(pos | flat_in, nx, 0))
        # not the whole cell outside it: columns [nd_lo, nd_hi)
        nd_lo = np.where(pos, np.floor(t_out) + 1, np.where(neg | ~flat_out, 0, nx))
        nd_hi = np.where(neg, np.ceil(t_out), np.where(pos | ~flat_out, nx, 0))
        # a shadow is the meet of its three half-planes: the meet of the three intervals; a node's
        # cells are the union of its S shadows' intervals per row (counted: +1 at the start, -1 at the end)
        rows = (np.arange(K)[:, None, None] * ny + np.arange(ny)) * (nx + 1)             # (K, 1, ny)

        def union(lo, hi):
            lo = np.clip(lo.max(axis=2), 0, nx).astype(np.int64)
            hi = np.clip(hi.min(axis=2), 0, nx).astype(np.int64)
            empty = lo >= hi
            lo[empty] = hi[empty] = 0
            n = np.bincount((rows + lo).ravel(), minlength=K * ny * (nx + 1)) \
                - np.bincount((rows + hi).ravel(), minlength=K * ny * (nx + 1))
            return np.cumsum(n.reshape(K, ny, nx + 1), axis=-1)[..., :nx] > 0           # (K, ny, nx)

        inside, meets = union(in_lo, in_hi), union(nd_lo, nd_hi)
        # (K, ny, nx) -> (ny, nx, bytes)
        pack = lambda m: np.packbits(m.transpose(1, 2, 0), axis=-1)  # noqa: E731
        return touch, pack(~meets), pack(inside)

    def _hidden(self, layout, cell, x, y, ok, exact):
        """:meth:`hidden` by the cell tables: (m, K) bool. Rows where `exact` (an octagon left out
        of `ok`) and the nodes whose shadow edges cross the cell are evaluated at the point."""
        K = self.node_ok.shape[1]
        seen = np.unpackbits(self.seen_all[layout, cell], axis=-1, count=K).view(bool)
        out = np.unpackbits(self.hidden_all[layout, cell], axis=-1, count=K).view(bool)
        out[exact] = False
        mixed = ~(seen | out)
        mixed[exact] = True
        r, k = np.nonzero(mixed)
        if r.size:
            S = self.shape_ok.shape[1]
            a = self.shadows.reshape(len(self.layouts), K, S * 3, 3)[layout[r], k]      # (pairs, S * 3, 3)
            f = a[..., 0] * x[r, None] + a[..., 1] * y[r, None] + a[..., 2]
            out[r, k] = ((f.reshape(r.size, S, 3).min(axis=-1) >= 0.0) & ok[r]).any(axis=-1)
        return out

    def _shortest_paths(self, i: int) -> tuple:
        """Floyd–Warshall over the nodes of layout `i` that see each other: (distances, next node)."""
        K = self.node_ok.shape[1]
        p, ok = self.nodes[i], self.node_ok[i]
        hits = _segment_hits(p[:, None, 0], p[:, None, 1], p[None, :, 0], p[None, :, 1], self.lo[i],
                             self.hi[i], self.shape_ok[i])
        edge = ~hits & ok[:, None] & ok[None, :]
        d = np.where(edge, np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1]), np.inf)
        np.fill_diagonal(d, np.where(ok, 0.0, np.inf))
        nxt = np.tile(np.arange(K), (K, 1))
        for k in range(K):
            alt = d[:, k, None] + d[None, k, :]
            better = alt < d
            d = np.where(better, alt, d)
            nxt = np.where(better, nxt[:, k, None], nxt)
        return d, nxt

    def _push_out(self, lo, hi, ok, x, y):
        """Points moved out of the octagons that contain them, to the nearest face that keeps them
        in the room (twice, for overlapping pieces), then clamped to the room."""
        x, y = self._clamp(x, y)
        for _ in range(2):
            inside = self._inside(lo, hi, ok, x, y)
            rows = np.nonzero(inside.any(axis=-1))[0]
            if rows.size == 0:
                break
            s = np.argmax(inside[rows], axis=-1)
            l, h = lo[rows, s], hi[rows, s]                  # (m, 4): the first octagon containing each
            p = _project(x[rows], y[rows])
            depth = np.concatenate([(p - l) / _NORMS, (h - p) / _NORMS], axis=-1) + 1e-3   # (m, 8)
            cx = x[rows, None] + depth * _UNIT[:, 0]
            cy = y[rows, None] + depth * _UNIT[:, 1]
            f = np.argmin(np.where(self._in_room(cx, cy, -1e-9), depth, np.inf), axis=-1)
            m = np.arange(rows.size)
            x[rows], y[rows] = cx[m, f], cy[m, f]
        return self._clamp(x, y)

    def _clamp(self, x, y):
        a = self.inflate
        return np.minimum(np.maximum(x, a), self.width - a), np.minimum(np.maximum(y, a), self.height - a)

    # ------------------------------------------------------------------ queries
    def free_goal(self, layout, gx, gy):
        """Goals the disc cannot reach moved to the centre of the nearest free cell."""
        occ = self.occupied(layout, gx, gy)
        if not occ.any():
            return gx, gy
        cell = self.near[layout, self._cell(gx, gy)]
        r, c = np.divmod(cell, self.nx)
        return np.where(occ, (c + 0.5) * GRID, gx), np.where(occ, (r + 0.5) * GRID, gy)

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
            # both ends in one pass (each point on its own: the same answers as two)
            k = n.size
            l2, h2, o2 = (np.concatenate([a[n], a[n]]) for a in (lo, hi, ok))
            ex, ey = self._push_out(l2, h2, o2, np.concatenate([s_x[n], g_x[n]]),
                                    np.concatenate([s_y[n], g_y[n]]))
            s_x[n], s_y[n], g_x[n], g_y[n] = ex[:k], ey[:k], ex[k:], ey[k:]
            cell = self._cell(ex, ey)
            cs[n], cg[n] = cell[:k], cell[k:]
            # a piece still containing an end (overlapping pieces, a tight corner) does not block it
            inside = self._inside(l2, h2, o2, ex, ey)
            on = o2[:k]
            ok[n] = on & ~inside[:k] & ~inside[k:]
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
