"""catmouse.core.polygons: the one point-in-polygon test (floats and arrays agree bit for bit,
vertices and edges included) and the edge distance; the env's rules and the turret's safety layer
use these very functions."""

import math

import numpy as np
import pytest

from catmouse.core import rules, rules_numpy
from catmouse.core.polygons import (closest_on_edge, edge_distance, edge_distance_many, in_polygon,
                                    in_polygon_many)
from catmouse.turret import safety

SQUARE = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))
ARROW = ((0.0, 0.0), (2.0, 0.5), (1.0, 1.0), (2.0, 1.5), (0.0, 2.0), (0.5, 1.0))


def _points(poly, rng, n=4000):
    p = np.asarray(poly, float)
    lo, hi = p.min(0) - 0.5, p.max(0) + 0.5
    e = rng.integers(0, len(p), n)
    t = rng.uniform(0, 1, (n, 1))
    return np.vstack([rng.uniform(lo, hi, (n, 2)), p, p[e] + t * (np.roll(p, -1, 0)[e] - p[e]),
                      np.column_stack([rng.uniform(lo[0], hi[0], n), p[e, 1]])])


def test_callers_use_the_one_test():
    assert rules.in_polygon is in_polygon and safety.point_in_polygon is in_polygon
    assert rules_numpy.in_polygon is in_polygon_many


@pytest.mark.parametrize("poly", [SQUARE, ARROW, ((3.0, 2.2), (3.8, 2.9), (3.0, 2.9))])
def test_scalar_and_array_agree(poly):
    rng = np.random.default_rng(23)
    pts = _points(poly, rng)
    x, y = pts[:, 0], pts[:, 1]
    assert in_polygon_many(x, y, poly).tolist() == [in_polygon(a, b, poly)
                                                    for a, b in zip(x.tolist(), y.tolist())]
    d = edge_distance_many(x, y, poly)
    # numpy's hypot may differ from math.hypot in the last bit
    np.testing.assert_allclose(d, [edge_distance(a, b, poly) for a, b in zip(x.tolist(), y.tolist())],
                               rtol=1e-12, atol=1e-15)


def test_boundary_rule():
    assert in_polygon(0.5, 0.5, SQUARE) and not in_polygon(1.5, 0.5, SQUARE)
    # even-odd by a ray toward +x: the left and bottom edges count as inside, right and top not
    assert in_polygon(0.0, 0.5, SQUARE) and in_polygon(0.5, 0.0, SQUARE)
    assert not in_polygon(1.0, 0.5, SQUARE) and not in_polygon(0.5, 1.0, SQUARE)
    assert (in_polygon(0.75, 1.0, ARROW) and not in_polygon(1.5, 1.0, ARROW)
            and not in_polygon(0.25, 1.0, ARROW))  # notches
    assert in_polygon_many(np.array([0.0, 1.0]), np.array([0.5, 0.5]), SQUARE).tolist() == [True, False]


def test_edge_distance():
    assert edge_distance(0.5, 0.5, SQUARE) == 0.5
    assert edge_distance(2.0, 0.5, SQUARE) == 1.0
    assert edge_distance(2.0, 2.0, SQUARE) == math.hypot(1.0, 1.0)
    assert closest_on_edge(0.5, 3.0, 0.0, 0.0, 1.0, 0.0) == (0.5, 0.0)
    assert closest_on_edge(-1.0, 0.0, 0.0, 0.0, 1.0, 0.0) == (0.0, 0.0)
    assert closest_on_edge(5.0, 5.0, 1.0, 1.0, 1.0, 1.0) == (1.0, 1.0)
