"""Furniture layouts: axis-aligned boxes and circles on the floor of the room.

A layout is a tuple of :class:`Box` and :class:`Circle` (centre coordinates, metres, room frame
with the origin at the lower-left corner). ``living_room`` is fixed; ``random`` is drawn from the
env's RNG at every reset: a count and size range, no overlap with the spawn points, the free floor
kept connected for the cat (checked on a 5 cm grid with obstacles inflated by the cat's radius),
and at most ``max_coverage`` of the floor covered.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Iterable, Sequence, Union

import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class Box:
    """An axis-aligned box centred at (x, y), w wide (along x) and h high (along y)."""

    x: float
    y: float
    w: float
    h: float

    @property
    def bounds(self) -> tuple:
        """(x0, y0, x1, y1)."""
        return (self.x - self.w / 2, self.y - self.h / 2, self.x + self.w / 2, self.y + self.h / 2)

    @property
    def area(self) -> float:
        return self.w * self.h

    def distance(self, px: float, py: float) -> float:
        """Distance from a point to the box (0 inside)."""
        x0, y0, x1, y1 = self.bounds
        dx = max(x0 - px, 0.0, px - x1)
        dy = max(y0 - py, 0.0, py - y1)
        return math.hypot(dx, dy)

    def contains(self, px: float, py: float) -> bool:
        x0, y0, x1, y1 = self.bounds
        return x0 <= px <= x1 and y0 <= py <= y1


@dataclass(frozen=True)
class Circle:
    """A circle centred at (x, y) of radius r."""

    x: float
    y: float
    r: float

    @property
    def bounds(self) -> tuple:
        return (self.x - self.r, self.y - self.r, self.x + self.r, self.y + self.r)

    @property
    def area(self) -> float:
        return math.pi * self.r * self.r

    def distance(self, px: float, py: float) -> float:
        return max(math.hypot(px - self.x, py - self.y) - self.r, 0.0)

    def contains(self, px: float, py: float) -> bool:
        return (px - self.x) ** 2 + (py - self.y) ** 2 <= self.r * self.r


Shape = Union[Box, Circle]


def coerce_shapes(items: Iterable) -> tuple:
    """Turn a user's layout into a tuple of shapes.

    Accepts :class:`Box` / :class:`Circle` instances, or tuples ``("box", x, y, w, h)`` and
    ``("circle", x, y, r)``. Raises ``ValueError`` naming the bad item.
    """
    if isinstance(items, (str, bytes)) or not hasattr(items, "__iter__"):
        raise ValueError("must be 'empty', 'living_room', 'random' or a list of Box/Circle shapes")
    out = []
    for i, it in enumerate(items):
        shape = it
        if isinstance(it, (tuple, list)) and it and it[0] in ("box", "circle"):
            try:
                shape = Box(*map(float, it[1:])) if it[0] == "box" else Circle(*map(float, it[1:]))
            except (TypeError, ValueError):
                raise ValueError(f"layout[{i}]={it!r}: expected ('box', x, y, w, h) or "
                                 "('circle', x, y, r)") from None
        if isinstance(shape, Box):
            vals = (shape.x, shape.y, shape.w, shape.h)
            ok = all(math.isfinite(v) for v in vals) and shape.w >= 0.3 and shape.h >= 0.3
        elif isinstance(shape, Circle):
            vals = (shape.x, shape.y, shape.r)
            ok = all(math.isfinite(v) for v in vals) and shape.r >= 0.15
        else:
            raise ValueError(f"layout[{i}]={it!r}: not a Box, Circle or shape tuple")
        if not ok:
            raise ValueError(f"layout[{i}]={it!r}: needs finite values, box sides >= 0.3 m, circle "
                             "radius >= 0.15 m (thinner obstacles let fast bodies tunnel through at 50 Hz)")
        out.append(shape)
    return tuple(out)


def same_layout(built_for: Sequence[Shape], shapes: Sequence[Shape]) -> bool:
    """Whether something built for the shapes `built_for` (a tuple) serves the layout `shapes`:
    the same object (the cheap common case: one world's layout, step after step) or equal shapes."""
    return built_for is shapes or built_for == tuple(shapes)


def check_inside(shapes: Sequence[Shape], width: float, height: float) -> None:
    for i, s in enumerate(shapes):
        x0, y0, x1, y1 = s.bounds
        if x0 < 0 or y0 < 0 or x1 > width or y1 > height:
            raise ValueError(f"layout[{i}]={s!r}: lies outside the {width} x {height} m room")


def living_room(width: float = 4.0, height: float = 3.0) -> tuple:
    """A fixed living room, scaled to the room: sofa, coffee table, armchair, TV stand, side table."""
    sx, sy = width / 4.0, height / 3.0
    return (
        Box(2.0 * sx, 2.6 * sy, 1.8 * sx, 0.6 * sy),    # sofa along the top wall
        Box(2.0 * sx, 1.55 * sy, 0.9 * sx, 0.45 * sy),  # coffee table
        Box(0.45 * sx, 0.55 * sy, 0.7 * sx, 0.7 * sy),  # armchair, lower-left corner
        Box(3.3 * sx, 0.25 * sy, 1.0 * sx, 0.35 * sy),  # TV stand on the bottom wall
        Circle(3.55 * sx, 2.45 * sy, 0.22 * min(sx, sy)),  # round side table
    )


GRID = 0.05  # metres per cell of the connectivity grid


@functools.lru_cache(maxsize=16)
def _grid(width: float, height: float, inflate: float) -> tuple:
    """Cell centres along x and y, and the cells a disc of radius `inflate` cannot reach for the
    walls (read-only: copy before changing)."""
    nx, ny = int(round(width / GRID)), int(round(height / GRID))
    xs = (np.arange(nx) + 0.5) * GRID
    ys = (np.arange(ny) + 0.5) * GRID
    walls = np.zeros((ny, nx), dtype=bool)
    walls[:, xs < inflate] = True
    walls[:, xs > width - inflate] = True
    walls[ys < inflate, :] = True
    walls[ys > height - inflate, :] = True
    for a in (xs, ys, walls):
        a.flags.writeable = False
    return xs, ys, walls


def occupancy(shapes: Sequence[Shape], width: float, height: float, inflate: float) -> np.ndarray:
    """Boolean grid (ny, nx) of cell centres that a disc of radius `inflate` cannot occupy."""
    xs, ys, walls = _grid(width, height, inflate)
    occ = walls.copy()
    r2 = inflate * inflate
    boxes = [s.bounds for s in shapes if isinstance(s, Box)]
    if boxes:  # all boxes at once: the distance from a cell centre to a box is separable in x and y
        b = np.array(boxes, dtype=float)
        dx = np.maximum(np.maximum(b[:, 0, None] - xs, xs - b[:, 2, None]), 0.0)  # (boxes, nx)
        dy = np.maximum(np.maximum(b[:, 1, None] - ys, ys - b[:, 3, None]), 0.0)  # (boxes, ny)
        occ |= ((dx * dx)[:, None, :] + (dy * dy)[:, :, None] <= r2).any(axis=0)
    circles = [(s.x, s.y, s.r) for s in shapes if isinstance(s, Circle)]
    if circles:
        c = np.array(circles, dtype=float)
        ddx, ddy = xs - c[:, 0, None], ys - c[:, 1, None]
        occ |= ((ddx ** 2)[:, None, :] + (ddy ** 2)[:, :, None]
                <= ((c[:, 2] + inflate) ** 2)[:, None, None]).any(axis=0)
    return occ


def add_shape(occ: np.ndarray, s: Shape, xs: np.ndarray, ys: np.ndarray, inflate: float) -> None:
    x0, y0, x1, y1 = s.bounds
    ix = slice(np.searchsorted(xs, x0 - inflate), np.searchsorted(xs, x1 + inflate, side="right"))
    iy = slice(np.searchsorted(ys, y0 - inflate), np.searchsorted(ys, y1 + inflate, side="right"))
    cx, cy = xs[ix][None, :], ys[iy][:, None]
    if isinstance(s, Box):
        dx = np.maximum(np.maximum(x0 - cx, cx - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - cy, cy - y1), 0.0)
        occ[iy, ix] |= dx * dx + dy * dy <= inflate * inflate
    else:
        occ[iy, ix] |= (cx - s.x) ** 2 + (cy - s.y) ** 2 <= (s.r + inflate) ** 2


_FOUR = ndimage.generate_binary_structure(2, 1)


def connected(occ: np.ndarray) -> bool:
    """True when the free cells form one 4-connected region (and there is one)."""
    _, n = ndimage.label(~occ, structure=_FOUR)
    return n == 1


def random_layout(rng: np.random.Generator, width: float, height: float, spawns: Sequence[tuple],
                  count: tuple, size: tuple, max_coverage: float, clearance: float,
                  tries_per_piece: int = 8) -> tuple:
    """Draw a random layout from `rng`.

    `spawns` are (x, y, radius) discs that no piece may come within `clearance` of. A piece is
    redrawn (up to `tries_per_piece` times, then skipped) if it comes that close to a spawn disc or
    would push the covered fraction over `max_coverage`. Then, if the free floor (for a disc of
    radius `clearance`) is not one connected region, the pieces are laid again in order and any
    piece that would disconnect it is dropped. The result is a pure function of the RNG state and
    the arguments.
    """
    n = int(rng.integers(count[0], count[1] + 1))
    lo, hi = size
    floor = width * height
    shapes: list = []
    covered = 0.0
    for _ in range(n):
        for _ in range(tries_per_piece):
            u = rng.random(4).tolist()
            if u[0] < 0.75:
                w, h = round(lo + (hi - lo) * u[1], 3), round(lo + (hi - lo) * u[2], 3)
                x = round(w / 2 + (width - w) * u[3], 3)
                y = round(h / 2 + (height - h) * float(rng.random()), 3)
                s: Shape = Box(x, y, w, h)
            else:
                r = max(round((lo + (hi - lo) * u[1]) / 2, 3), 0.15)
                x = round(r + (width - 2 * r) * u[2], 3)
                y = round(r + (height - 2 * r) * u[3], 3)
                s = Circle(x, y, r)
            if covered + s.area > max_coverage * floor:
                continue
            if any(s.distance(px, py) < pr + clearance for px, py, pr in spawns):
                continue
            shapes.append(s)
            covered += s.area
            break
    if connected(occupancy(shapes, width, height, clearance)):
        return tuple(shapes)
    xs, ys, _ = _grid(width, height, clearance)
    occ = occupancy((), width, height, clearance)
    kept = []
    for s in shapes:
        trial = occ.copy()
        add_shape(trial, s, xs, ys, clearance)
        if connected(trial):
            occ = trial
            kept.append(s)
    return tuple(kept)


def spawn_points(rng: np.random.Generator, width: float, height: float, radii: Sequence[float], n_cats: int,
                 separation: float, shapes: Sequence[Shape] = (), layout_name="layout") -> list:
    """Spawn points ``[(x, y)]`` of the agents (radii in agent order: the cats, then the toy) on
    the free floor among `shapes`: every disc at least 0.02 m from the furniture, the cats apart,
    the toy at least `separation` from every cat; each drawn uniformly, again until it fits."""
    out = []
    for i, r in enumerate(radii):
        is_toy = i == n_cats
        for _ in range(10_000):
            x = float(r + (width - 2 * r) * rng.random())
            y = float(r + (height - 2 * r) * rng.random())
            if any(s.distance(x, y) < r + 0.02 for s in shapes):
                continue
            if is_toy and any(math.hypot(x - px, y - py) < separation for px, py in out):
                continue
            if not is_toy and any(math.hypot(x - px, y - py) < 2 * r + 0.05 for px, py in out):
                continue
            out.append((x, y))
            break
        else:
            raise ValueError(f"layout={layout_name!r}: no free floor to spawn "
                             f"{'mouse_0' if is_toy else f'cat_{i}'}")
    return out
