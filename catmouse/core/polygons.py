"""The one point-in-polygon test and edge distance, for the env's keep-out zones and the turret's.

A polygon is a sequence of (x, y) vertices, closed implicitly; its edges are taken in the order
(poly[-1], poly[0]), (poly[0], poly[1]), .... The test is the even-odd rule by a ray toward +x:
the edge from a to b counts when ``(a.y > y) != (b.y > y)`` and ``x`` lies left of the edge's
crossing, ``x < (a.x - b.x) * (y - b.y) / (a.y - b.y) + b.x``. So a point on a bottom or left edge
may count as inside and one on a top or right edge as outside (horizontal edges never count);
callers that care keep a margin. :func:`in_polygon` (floats) and :func:`in_polygon_many` (numpy
arrays, element by element) compute the same expression in the same order and agree bit for bit.

:func:`edge_distance` and :func:`edge_distance_many` give the distance to the nearest edge (not
signed; numpy's ``hypot`` may differ from ``math.hypot`` in the last bit, so these two agree to
1e-12), and :func:`closest_on_edge` the nearest point of one edge.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["in_polygon", "in_polygon_many", "closest_on_edge", "edge_distance", "edge_distance_many"]


def in_polygon(x, y, poly) -> bool:
    """Even-odd point-in-polygon test of one point (floats)."""
    inside = False
    j = len(poly) - 1
    for i in range(len(poly)):
        xi, yi = poly[i]
        xj, yj = poly[j]
        if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
            inside = not inside
        j = i
    return inside


def in_polygon_many(x, y, poly):
    """:func:`in_polygon` for arrays of points `x`, `y` (any one shape): a bool array of it.
    Horizontal edges are skipped (they never count, and would divide by zero)."""
    inside = np.zeros(np.shape(x), dtype=bool)
    j = len(poly) - 1
    for i in range(len(poly)):
        (xi, yi), (xj, yj) = poly[i], poly[j]
        if yi != yj:
            inside ^= ((yi > y) != (yj > y)) & (x < (xj - xi) * (y - yi) / (yj - yi) + xi)
        j = i
    return inside


def closest_on_edge(x, y, ax, ay, bx, by) -> tuple[float, float]:
    """The point of the segment a-b nearest to (x, y) (a itself when a == b)."""
    ex, ey = bx - ax, by - ay
    l2 = ex * ex + ey * ey
    s = 0.0 if l2 == 0 else max(0.0, min(1.0, ((x - ax) * ex + (y - ay) * ey) / l2))
    return ax + s * ex, ay + s * ey


def edge_distance(x, y, poly) -> float:
    """Distance from (x, y) to the nearest edge of `poly` (the same inside and out)."""
    best = math.inf
    n = len(poly)
    x0, y0 = poly[n - 1]
    for i in range(n):
        x1, y1 = poly[i]
        qx, qy = closest_on_edge(x, y, x0, y0, x1, y1)
        d = math.hypot(x - qx, y - qy)
        if d < best:
            best = d
        x0, y0 = x1, y1
    return best


def edge_distance_many(x, y, poly):
    """:func:`edge_distance` for arrays of points `x`, `y` (1-D): a float array."""
    p = np.asarray(poly)
    dmin = np.full(len(x), np.inf)
    for (ax, ay), (bx, by) in zip(np.roll(p, 1, axis=0), p):
        ex, ey = bx - ax, by - ay
        l2 = ex * ex + ey * ey
        s = np.clip(((x - ax) * ex + (y - ay) * ey) / l2, 0.0, 1.0) if l2 > 0 else 0.0
        dmin = np.minimum(dmin, np.hypot(x - (ax + s * ex), y - (ay + s * ey)))
    return dmin
