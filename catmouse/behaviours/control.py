"""Geometry the scripted policies share: paths around furniture, sight lines, free floor.

:class:`Planner` plans shortest paths for a disc on the 5 cm grid of
:func:`catmouse.core.layouts.occupancy` (furniture and walls inflated by the disc's radius), with
``scipy.sparse.csgraph.dijkstra`` over the 8-connected free cells (no corner cutting), and
smooths them by aiming at the farthest path cell in a straight, free line ("string pulling").
:func:`visible` is the exact sight line between two points (furniture blocks it, walls cannot).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from catmouse.core.layouts import GRID, Box, occupancy
from catmouse.core.validate import check_int

__all__ = ["Planner", "visible", "inside_furniture", "segment_hits_box", "segment_hits_circle"]

SQRT2 = math.sqrt(2.0)


def segment_hits_box(x0, y0, x1, y1, bounds) -> bool:
    """The segment (x0, y0)-(x1, y1) meets the box (bx0, by0, bx1, by1) (Liang–Barsky clipping)."""
    bx0, by0, bx1, by1 = bounds
    dx, dy = x1 - x0, y1 - y0
    t0, t1 = 0.0, 1.0
    for p, q in ((-dx, x0 - bx0), (dx, bx1 - x0), (-dy, y0 - by0), (dy, by1 - y0)):
        if p == 0.0:
            if q < 0.0:
                return False
        else:
            t = q / p
            if p < 0.0:
                if t > t0:
                    t0 = t
            elif t < t1:
                t1 = t
            if t0 > t1:
                return False
    return True


def segment_hits_circle(x0, y0, x1, y1, cx, cy, r) -> bool:
    """The segment comes within r of (cx, cy)."""
    dx, dy = x1 - x0, y1 - y0
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0.0 else max(0.0, min(1.0, ((cx - x0) * dx + (cy - y0) * dy) / L2))
    px, py = x0 + t * dx - cx, y0 + t * dy - cy
    return px * px + py * py <= r * r


def visible(shapes, x0, y0, x1, y1) -> bool:
    """True when no piece of furniture stands between the two points. A piece that contains
    either end point (a laser dot on a table, a cat against a sofa) does not hide it."""
    for s in shapes:
        if s.contains(x0, y0) or s.contains(x1, y1):
            continue
        if isinstance(s, Box):
            if segment_hits_box(x0, y0, x1, y1, s.bounds):
                return False
        elif segment_hits_circle(x0, y0, x1, y1, s.x, s.y, s.r):
            return False
    return True


def inside_furniture(shapes, x, y) -> bool:
    return any(s.contains(x, y) for s in shapes)


def linspace(a: float, b: float, n: int) -> np.ndarray:
    """``np.linspace(a, b, n)`` for n >= 2, by the same floating-point operations (``k * step + a``,
    the last point exactly `b`) without its per-call overhead, which dominates for the short lines
    the cats check many times a step. A test checks it against numpy's."""
    step = (b - a) / (n - 1)
    if step == 0.0:  # numpy's special case for denormal steps
        return np.linspace(a, b, n)
    t = np.arange(n, dtype=np.float64)
    t *= step
    t += a
    t[-1] = b
    return t


class Planner:
    """Shortest paths for a disc of `radius` among `shapes` in a `width` x `height` room.

    ``occupied(x, y)`` tells whether the disc's centre cannot be at (x, y); ``waypoint(start,
    goal)`` is the point to head for next (the goal itself when the straight line is free). It
    keeps the shortest-path trees of the last `trees` goal cells it was asked for (a tree depends
    on the layout and the goal cell only).
    """

    def __init__(self, shapes, width: float, height: float, radius: float, margin: float = 0.01,
                 trees: int = 1024):
        self.shapes = tuple(shapes)
        self.width, self.height = width, height
        occ = occupancy(self.shapes, width, height, radius + margin)
        self.occ = occ
        ny, nx = occ.shape
        self.nx, self.ny = nx, ny
        free = ~occ
        idx = np.arange(ny * nx).reshape(ny, nx)
        src, dst, wts = [], [], []
        for dy, dx, w in ((0, 1, 1.0), (1, 0, 1.0), (1, 1, SQRT2), (1, -1, SQRT2)):
            ys = slice(0, ny - dy)
            yd = slice(dy, ny)
            xs = slice(max(0, -dx), nx - max(0, dx))
            xd = slice(max(0, dx), nx - max(0, -dx) if dx < 0 else nx)
            ok = free[ys, xs] & free[yd, xd]
            if dx != 0 and dy != 0:  # no corner cutting: both orthogonal neighbours free
                ok &= free[ys, xd] & free[yd, xs]
            src.append(idx[ys, xs][ok])
            dst.append(idx[yd, xd][ok])
            wts.append(np.full(int(ok.sum()), w))
        src, dst, wts = np.concatenate(src), np.concatenate(dst), np.concatenate(wts)
        self.graph = sparse.csr_matrix((wts, (src, dst)), shape=(ny * nx, ny * nx))
        # For every cell, the nearest free cell (itself when free).
        if free.any():
            near = ndimage.distance_transform_edt(occ, return_distances=False, return_indices=True)
            self._near = (near[0] * nx + near[1]).ravel()
        else:
            self._near = idx.ravel()
        self._trees = {}   # goal cell -> its shortest-path tree, the `trees` goal cells asked for last
        check_int("Planner", "trees", trees, lo=1)
        self._keep = trees
        self._tree_type = np.min_scalar_type(-max(ny * nx, 9999))  # int16 where it holds every cell and -9999

    # ------------------------------------------------------------------ cells
    def cell(self, x: float, y: float) -> int:
        c = min(max(int(x / GRID), 0), self.nx - 1)
        r = min(max(int(y / GRID), 0), self.ny - 1)
        return r * self.nx + c

    def centre(self, cell: int) -> tuple:
        r, c = divmod(int(cell), self.nx)
        return ((c + 0.5) * GRID, (r + 0.5) * GRID)

    def occupied(self, x: float, y: float) -> bool:
        if not (0.0 <= x < self.width and 0.0 <= y < self.height):
            return True
        return bool(self.occ.flat[self.cell(x, y)])

    def nearest_free(self, x: float, y: float) -> tuple:
        """The centre of the free cell nearest to (x, y)."""
        return self.centre(self._near[self.cell(x, y)])

    def clear(self, x0: float, y0: float, x1: float, y1: float, skip_start: float = 0.0,
              skip_end: float = 0.0) -> bool:
        """The straight line from (x0, y0) to (x1, y1) keeps the disc off furniture and walls
        (checked every half cell, ignoring the first `skip_start` and last `skip_end` metres)."""
        L = math.hypot(x1 - x0, y1 - y0)
        a, b = skip_start, L - skip_end
        if b <= a:
            return True
        n = int((b - a) / (GRID / 2)) + 2
        t = linspace(a, b, n) / max(L, 1e-12)
        xs = x0 + (x1 - x0) * t
        ys = y0 + (y1 - y0) * t
        # np.minimum/np.maximum rather than np.clip: the same integers, without np.clip's overhead.
        cx = np.minimum(np.maximum((xs / GRID).astype(np.int64), 0), self.nx - 1)
        cy = np.minimum(np.maximum((ys / GRID).astype(np.int64), 0), self.ny - 1)
        return not self.occ[cy, cx].any()

    # ------------------------------------------------------------------ paths
    def _tree(self, goal_cell: int):
        """The predecessors of every cell on its shortest path to `goal_cell` (-9999: none)."""
        pred = self._trees.pop(goal_cell, None)
        if pred is None:  # a tree depends on the layout and the goal cell only: kept (10 kB, a 4 x 3 m room)
            _, pred = csgraph.dijkstra(self.graph, directed=False, indices=goal_cell,
                                       return_predecessors=True)
            pred = pred.astype(self._tree_type)
            if len(self._trees) >= self._keep:
                del self._trees[next(iter(self._trees))]  # the one asked for longest ago
        self._trees[goal_cell] = pred
        return pred

    def path(self, sx: float, sy: float, gx: float, gy: float, max_cells: int = 400) -> list:
        """Cells from the start's nearest free cell toward the goal's (at most `max_cells`), or
        ``[]`` when the goal cannot be reached."""
        g = int(self._near[self.cell(gx, gy)])
        s = int(self._near[self.cell(sx, sy)])
        pred = self._tree(g)
        out = [s]
        while s != g and len(out) < max_cells:
            s = int(pred[s])
            if s < 0:
                return []
            out.append(s)
        return out

    def waypoint(self, sx: float, sy: float, gx: float, gy: float, lookahead: int = 60,
                 skip_end: float = 0.0) -> tuple:
        """Where a disc at (sx, sy) should head to reach (gx, gy) around the furniture."""
        if self.clear(sx, sy, gx, gy, skip_start=GRID, skip_end=skip_end):
            return gx, gy
        cells = self.path(sx, sy, gx, gy, max_cells=lookahead + 1)
        if not cells:
            return gx, gy
        if len(cells) == 1:
            return self.centre(cells[0])
        far = cells[:0:-1]  # the farthest path cell in a clear line, as clear() cell by cell would find it
        for k in range(0, len(far), 32):  # 32 at a time: fewer, larger array operations
            ok = self._clear_from(sx, sy, far[k:k + 32], skip_start=GRID)
            if ok.any():
                return self.centre(far[k + int(np.argmax(ok))])
        return self.centre(cells[min(2, len(cells) - 1)])

    def _clear_from(self, x0: float, y0: float, cells, skip_start: float) -> np.ndarray:
        """``clear(x0, y0, *centre(c), skip_start)`` for each of the `cells`, in one pass over a
        (cells, points) array: the same points by the same float operations, so the same answers."""
        r, c = np.divmod(np.asarray(cells, dtype=np.int64), self.nx)
        x1, y1 = (c + 0.5) * GRID, (r + 0.5) * GRID
        L = np.array([math.hypot(a - x0, b - y0) for a, b in zip(x1.tolist(), y1.tolist())])
        a, b = skip_start, L
        n = np.where(b > a, ((b - a) / (GRID / 2)).astype(np.int64) + 2, 2)
        step = (b - a) / (n - 1)  # never 0 where b > a (a tiny span has n = 2): no linspace special case
        t = np.arange(int(n.max()), dtype=np.float64)[None, :] * step[:, None]
        t += a
        t = np.where(np.arange(t.shape[1]) >= (n - 1)[:, None], b[:, None], t)  # the last point is b
        t /= np.maximum(L, 1e-12)[:, None]
        xs = x0 + (x1 - x0)[:, None] * t
        ys = y0 + (y1 - y0)[:, None] * t
        cx, cy = (xs / GRID).astype(np.int64), (ys / GRID).astype(np.int64)
        if cx.min() < 0 or cx.max() >= self.nx or cy.min() < 0 or cy.max() >= self.ny:  # clear() clips
            cx, cy = np.minimum(np.maximum(cx, 0), self.nx - 1), np.minimum(np.maximum(cy, 0), self.ny - 1)
        cy *= self.nx
        cy += cx
        return (b <= a) | ~self.occ.ravel()[cy].any(axis=1)
