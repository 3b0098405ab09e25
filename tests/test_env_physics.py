"""Physics stays in the room and finite; rays agree with pymunk; the fast path equals pymunk's API."""

import math

import numpy as np
import pymunk
import pytest
from hypothesis import given, settings, strategies as st

from catmouse.env import parallel_env
from catmouse.layouts import Box, Circle, connected, living_room, occupancy
from catmouse import physics as P
from catmouse.physics import World, _cp
from catmouse.rules import control_force
from catmouse.sensors import DIRECTIONS, ray_distances


def in_room(env):
    W, H = env.config.room.width, env.config.room.height
    for x, y, vx, vy in zip(env.world.x, env.world.y, env.world.vx, env.world.vy):
        assert all(math.isfinite(v) for v in (x, y, vx, vy))
        assert 0.0 <= x <= W and 0.0 <= y <= H


@pytest.mark.parametrize("cfg", [dict(), dict(toy="dot", action_mode="continuous"), dict(n_cats=3, turn_taking=True),
                                 dict(layout="living_room", action_mode="continuous", n_cats=2)])
def test_long_random_rollouts_stay_finite_and_inside(cfg):
    e = parallel_env(max_cycles=500, **cfg)
    rng = np.random.default_rng(1)
    e.reset(seed=1)
    for _ in range(3000):
        if not e.agents:
            e.reset()
        acts = {}
        for a in e.agents:
            sp = e.action_space(a)
            acts[a] = int(rng.integers(9)) if hasattr(sp, "n") else np.sign(rng.uniform(-1, 1, 2)).astype(np.float32)
        e.step(acts)
        in_room(e)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1),
       actions=st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)),
                        min_size=1, max_size=60))
def test_any_continuous_actions_keep_bodies_in_the_room(seed, actions):
    e = parallel_env(action_mode="continuous", toy="dot")
    e.reset(seed=seed)
    for a in actions:
        if not e.agents:
            break
        e.step({"cat_0": np.array(a[:2], np.float32), "mouse_0": np.array(a[2:], np.float32)})
        in_room(e)


def pymunk_rays(x, y, shapes, W, H, max_range):
    """Reference: pymunk's segment_query_first against a space of the same shapes."""
    space = pymunk.Space()
    for s in shapes:
        if isinstance(s, Box):
            x0, y0, x1, y1 = s.bounds
            space.add(pymunk.Poly(space.static_body, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]))
        else:
            space.add(pymunk.Circle(space.static_body, s.r, (s.x, s.y)))
    out = []
    for ux, uy in DIRECTIONS:
        # walls by plane distance, furniture by pymunk
        tw = min((W - x) / ux if ux > 1e-9 else math.inf, -x / ux if ux < -1e-9 else math.inf,
                 (H - y) / uy if uy > 1e-9 else math.inf, -y / uy if uy < -1e-9 else math.inf)
        hit = space.segment_query_first((x, y), (x + ux * max_range, y + uy * max_range), 0.0,
                                        pymunk.ShapeFilter())
        tf = hit.alpha * max_range if hit is not None else math.inf
        out.append(min(tw, tf))
    return out


def test_rays_match_pymunk_queries():
    rng = np.random.default_rng(0)
    W, H = 4.0, 3.0
    checked = 0
    for trial in range(60):
        e = parallel_env(layout="random" if trial % 3 else "living_room")
        e.reset(seed=trial)
        shapes = e.world.shapes
        boxes = tuple(s.bounds for s in shapes if isinstance(s, Box))
        circles = tuple((s.x, s.y, s.r) for s in shapes if isinstance(s, Circle))
        for _ in range(20):
            x, y = rng.uniform(0.05, W - 0.05), rng.uniform(0.05, H - 0.05)
            if any(s.distance(x, y) < 0.01 for s in shapes):
                continue
            ours = ray_distances(x, y, boxes, circles, W, H)
            ref = pymunk_rays(x, y, shapes, W, H, 10.0)
            np.testing.assert_allclose(ours, ref, atol=1e-6)
            checked += 1
    assert checked > 800


def test_ray_from_inside_furniture_reads_zero():
    assert ray_distances(2.0, 1.5, ((1.5, 1.0, 2.5, 2.0),), (), 4.0, 3.0) == [0.0] * 8
    assert ray_distances(2.0, 1.5, (), ((2.1, 1.5, 0.3),), 4.0, 3.0) == [0.0] * 8


def pymunk_world(width, height, shapes, radii, masses, positions, dot):
    """Reference: the World's room built through pymunk's public API only (its Segment, Poly,
    Circle, Body and Space.add, in the World's order and with its settings)."""
    space = pymunk.Space()
    space.damping, space.collision_slop, space.collision_bias = 1.0, P.SLOP, P.BIAS
    r = P.WALL_RADIUS
    walls = [((-r, -r), (width + r, -r)), ((width + r, -r), (width + r, height + r)),
             ((width + r, height + r), (-r, height + r)), ((-r, height + r), (-r, -r))]
    statics = [pymunk.Segment(space.static_body, a, b, r) for a, b in walls]
    for seg in statics:
        seg.filter, seg.collision_type = pymunk.ShapeFilter(categories=P.WALL), P.WALL
    for s in shapes:
        if isinstance(s, Box):
            x0, y0, x1, y1 = s.bounds
            shape = pymunk.Poly(space.static_body, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
        else:
            shape = pymunk.Circle(space.static_body, s.r, (s.x, s.y))
        shape.filter, shape.collision_type = pymunk.ShapeFilter(categories=P.FURNITURE), P.FURNITURE
        statics.append(shape)
    space.add(*statics)
    bodies = []
    for i, (rad, m, pos) in enumerate(zip(radii, masses, positions)):
        body = pymunk.Body(m, math.inf)
        body.position = pos
        shape = pymunk.Circle(body, rad)
        toy = i == len(radii) - 1
        shape.filter = pymunk.ShapeFilter(categories=P.TOY if toy else P.CAT, mask=(
            (P.WALL if dot else P.WALL | P.FURNITURE) if toy else P.WALL | P.FURNITURE | P.CAT))
        shape.collision_type = P.TOY if toy else P.CAT
        space.add(body, shape)
        bodies.append(body)
    events = {"begin": 0, "separate": 0, P.WALL: 0, P.FURNITURE: 0}

    def count(kind, other):
        def f(arbiter, space, data):
            events[kind] += 1
            events[other] += kind == "begin"
        return f
    for other in (P.WALL, P.FURNITURE):
        space.on_collision(P.TOY, other, begin=count("begin", other), separate=count("separate", other))
    return space, bodies, events


@pytest.mark.parametrize("dot", [False, True])
def test_world_equals_a_room_built_with_pymunks_api(dot):
    """The World makes its walls and furniture through chipmunk directly and counts the toy's
    contacts with one handler: bodies pushed around a furnished room, into the furniture and the
    walls, move exactly as in the same room built with pymunk's public classes, and the toy's
    contacts open and close as that room's handlers for walls and for furniture see them."""
    shapes = living_room() + (Circle(1.0, 2.0, 0.25),)
    args = (4.0, 3.0, shapes, (0.12, 0.12, 0.04), (4.0, 4.0, 0.2), [(0.5, 1.2), (2.8, 1.2), (3.0, 1.8)])
    fast = World(*args, toy_passes_furniture=dot)
    space, bodies, events = pymunk_world(*args, dot)
    rng = np.random.default_rng(4)
    touched = set()
    bumps = 0
    xs, ys, vxs, vys = ([0.0] * 3 for _ in range(4))
    limits = [(1.0, 12.0, 4.0), (1.0, 12.0, 4.0), (0.5, 6.0, 0.2)]  # v_max (slow: no clamps), a_max, mass
    for t in range(600):
        # the env's control: a random target velocity reached within a period as a_max allows
        forces = [control_force(vx, vy, *rng.uniform(-vm, vm, 2), 0.1, am, m)
                  for (_, _, vx, vy), (vm, am, m) in zip(fast.peek(), limits)]
        if t % 2:  # the env's one-call period, and the general step
            fast.period(forces, 0.02, 5, xs, ys, vxs, vys)
            assert list(zip(xs, ys, vxs, vys)) == fast.peek()
        else:
            fast.clear_events()
            fast.step(forces, 0.02, 5)
        bumps += fast.toy_bumps
        for _ in range(5):
            for b, f in zip(bodies, forces):
                b.force = f
            space.step(0.02)
        for a, b in zip(fast.peek(), bodies):
            assert a == (*b.position, *b.velocity), t
            b.each_arbiter(lambda arb: touched.add(min(s.collision_type for s in arb.shapes)))
        # the toy's contacts: the same openings, and as many open now
        assert bumps == events["begin"] and fast._touching == events["begin"] - events["separate"], t
    assert touched == {P.WALL, P.FURNITURE, P.CAT}  # walls, furniture, and cat on cat were all hit
    assert events[P.WALL] > 5 and (events[P.FURNITURE] == 0 if dot else events[P.FURNITURE] > 5)


def test_a_body_pushed_into_a_wall_is_put_back():
    """read() puts a disc that sinks more than PENETRATION into a wall back inside, stops it on
    that axis, and moves the chipmunk body too (the next tick starts from there)."""
    w = World(4.0, 3.0, (), (0.12, 0.04), (4.0, 0.2), [(1.0, 1.5), (3.0, 1.5)], False)
    cat = w._cbodies[0]
    _cp.cpBodySetPosition(cat, (0.12 - 0.05, 2.0))
    _cp.cpBodySetVelocity(cat, (-1.0, 0.5))
    assert w.read()[0] == (0.12, 2.0, 0.0, 0.5) and w.peek()[0] == (0.12, 2.0, 0.0, 0.5)
    _cp.cpBodySetPosition(cat, (0.12 - 0.005, 2.0))  # within PENETRATION: left as it is
    assert w.read()[0][0] == 0.12 - 0.005
    _cp.cpBodySetPosition(cat, (float("nan"), 2.0))
    with pytest.raises(FloatingPointError, match="NaN"):
        w.read()


def test_random_layouts_follow_their_rules():
    for seed in range(40):
        e = parallel_env()
        e.reset(seed=seed)
        shapes = e.world.shapes
        cfg = e.config.room
        assert cfg.random_count[0] - 1 <= len(shapes) <= cfg.random_count[1]
        assert sum(s.area for s in shapes) <= cfg.max_coverage * cfg.width * cfg.height + 1e-9
        occ = occupancy(shapes, cfg.width, cfg.height, e.config.cat_body.radius + 0.02)
        assert connected(occ)
        for i in range(2):
            assert all(s.distance(e.world.x[i], e.world.y[i]) > e._radii[i] for s in shapes)
    assert connected(occupancy(living_room(), 4.0, 3.0, 0.14))


def test_toy_contacts_open_and_close():
    e = parallel_env(layout="empty", action_mode="continuous")
    e.reset(seed=0, options={"positions": {"cat_0": (3.5, 1.5), "mouse_0": (0.06, 1.5)}})
    z = np.zeros(2, np.float32)
    _, _, _, _, info = e.step({"cat_0": z, "mouse_0": np.array([-1, 0], np.float32)})
    assert info["mouse_0"]["contact"] and info["mouse_0"]["bumps"] == 1
    for _ in range(10):
        _, _, _, _, info = e.step({"cat_0": z, "mouse_0": np.array([1, 0], np.float32)})
    assert not info["mouse_0"]["contact"] and e._physics._touching == 0
