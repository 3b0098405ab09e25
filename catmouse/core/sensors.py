"""Eight range sensors, computed analytically.

The rays leave the agent's centre in the room frame at 0, 45, ..., 315 degrees (E, NE, N, NW, W,
SW, S, SE) and stop at the first wall or furniture surface. Because the directions are axis
aligned or diagonal and the boxes are axis aligned, each box costs a few float comparisons; this
plain-float version is several times faster than pymunk's ``segment_query_first`` per ray (a test
checks the two agree). A ray that starts inside a shape (a laser dot over a table) reads 0.
"""

from __future__ import annotations

import math

SQRT2 = math.sqrt(2.0)
INV_SQRT2 = 1.0 / SQRT2
RAY_NAMES = ("E", "NE", "N", "NW", "W", "SW", "S", "SE")
"""The rays in the order :func:`ray_distances` returns them."""
DIRECTIONS = tuple((math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)) for k in range(8))
INF = math.inf


def ray_distances(x: float, y: float, boxes: tuple, circles: tuple, width: float, height: float) -> list:
    """Distances (m) along the 8 directions from (x, y) to the walls, boxes and circles.

    `boxes` are (x0, y0, x1, y1) bounds, `circles` (cx, cy, r).
    """
    de, dn, dw, ds = width - x, height - y, x, y
    e, n, w, s = de, dn, dw, ds
    ne = (de if de < dn else dn) * SQRT2
    nw = (dw if dw < dn else dn) * SQRT2
    sw = (dw if dw < ds else ds) * SQRT2
    se = (de if de < ds else ds) * SQRT2
    for x0, y0, x1, y1 in boxes:
        a0 = x0 - x
        a1 = x1 - x
        b0 = y0 - y
        b1 = y1 - y
        if b0 <= 0.0 <= b1:  # the horizontal line through the origin crosses the box
            if a1 >= 0.0:
                d = a0 if a0 > 0.0 else 0.0
                if d < e:
                    e = d
            if a0 <= 0.0:
                d = -a1 if a1 < 0.0 else 0.0
                if d < w:
                    w = d
        if a0 <= 0.0 <= a1:  # the vertical line crosses it
            if b1 >= 0.0:
                d = b0 if b0 > 0.0 else 0.0
                if d < n:
                    n = d
            if b0 <= 0.0:
                d = -b1 if b1 < 0.0 else 0.0
                if d < s:
                    s = d
        # Diagonals: along (+-1, +-1) the parameter t covers x in [a0, a1] and y in [b0, b1].
        if a1 >= 0.0:
            if b1 >= 0.0:  # NE: t in [a0, a1] and [b0, b1]
                lo = a0 if a0 > b0 else b0
                hi = a1 if a1 < b1 else b1
                if lo <= hi:
                    d = (lo if lo > 0.0 else 0.0) * SQRT2
                    if d < ne:
                        ne = d
            if b0 <= 0.0:  # SE: t in [a0, a1] and [-b1, -b0]
                lo = a0 if a0 > -b1 else -b1
                hi = a1 if a1 < -b0 else -b0
                if lo <= hi:
                    d = (lo if lo > 0.0 else 0.0) * SQRT2
                    if d < se:
                        se = d
        if a0 <= 0.0:
            if b1 >= 0.0:  # NW: t in [-a1, -a0] and [b0, b1]
                lo = -a1 if -a1 > b0 else b0
                hi = -a0 if -a0 < b1 else b1
                if lo <= hi:
                    d = (lo if lo > 0.0 else 0.0) * SQRT2
                    if d < nw:
                        nw = d
            if b0 <= 0.0:  # SW: t in [-a1, -a0] and [-b1, -b0]
                lo = -a1 if -a1 > -b1 else -b1
                hi = -a0 if -a0 < -b0 else -b0
                if lo <= hi:
                    d = (lo if lo > 0.0 else 0.0) * SQRT2
                    if d < sw:
                        sw = d
    out = [e, ne, n, nw, w, sw, s, se]
    for cx, cy, r in circles:
        px = cx - x
        py = cy - y
        c = px * px + py * py - r * r
        if c <= 0.0:
            out = [0.0] * 8
            continue
        for k in range(8):
            ux, uy = DIRECTIONS[k]
            b = px * ux + py * uy
            if b <= 0.0:
                continue
            disc = b * b - c
            if disc < 0.0:
                continue
            d = b - math.sqrt(disc)
            if d < out[k]:
                out[k] = d
    return out


def ray_distances_batch(x, y, boxes, circles, width: float, height: float):
    """:func:`ray_distances` for M points at once: `x`, `y` of shape (M,), `boxes` (M, B, 4)
    bounds and `circles` (M, C, 3) of each point's room, padded with NaN rows (a NaN piece is no
    piece: every comparison with it is False). Returns (M, 8) distances in :data:`RAY_NAMES`
    order, the same numbers as :func:`ray_distances`. (The pieces are laid out (B, M) so that
    every operation runs over contiguous rows.)"""
    import numpy as np

    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    de, dn, dw, ds = width - x, height - y, x, y
    out = [de, np.minimum(de, dn) * SQRT2, dn, np.minimum(dw, dn) * SQRT2,
           dw, np.minimum(dw, ds) * SQRT2, ds, np.minimum(de, ds) * SQRT2]
    inf = np.inf
    if boxes.shape[1]:
        bx = np.ascontiguousarray(boxes.transpose(2, 1, 0))  # (4, B, M)
        a0, b0, a1, b1 = bx[0] - x, bx[1] - y, bx[2] - x, bx[3] - y
        horiz, vert = (b0 <= 0.0) & (b1 >= 0.0), (a0 <= 0.0) & (a1 >= 0.0)
        for k, ok, d in ((0, horiz & (a1 >= 0.0), a0), (4, horiz & (a0 <= 0.0), -a1),
                         (2, vert & (b1 >= 0.0), b0), (6, vert & (b0 <= 0.0), -b1)):
            out[k] = np.minimum(out[k], np.where(ok, np.maximum(d, 0.0), inf).min(axis=0))
        for k, (sx, sy) in ((1, (1, 1)), (3, (-1, 1)), (5, (-1, -1)), (7, (1, -1))):
            # along (sx, sy) the parameter t covers the box's x and y ranges, mirrored by the signs
            xl, xh = (a0, a1) if sx > 0 else (-a1, -a0)
            yl, yh = (b0, b1) if sy > 0 else (-b1, -b0)
            lo, hi = np.maximum(xl, yl), np.minimum(xh, yh)
            ok = (xh >= 0.0) & (yh >= 0.0) & (lo <= hi)
            out[k] = np.minimum(out[k], np.where(ok, np.maximum(lo, 0.0) * SQRT2, inf).min(axis=0))
    out = np.stack(out, axis=1)
    if circles.shape[1]:
        cc = np.ascontiguousarray(circles.transpose(2, 1, 0))  # (3, C, M)
        px, py = cc[0] - x, cc[1] - y
        c = px * px + py * py - cc[2] * cc[2]
        for k, (ux, uy) in enumerate(DIRECTIONS):
            b = px * ux + py * uy
            disc = b * b - c
            ok = (b > 0.0) & (disc >= 0.0)  # False for the NaN rows
            d = np.where(ok, b - np.sqrt(np.where(ok, disc, 0.0)), inf)
            out[:, k] = np.minimum(out[:, k], d.min(axis=0))
        out[(c <= 0.0).any(axis=0)] = 0.0
    return out
