"""Physics stays in the room and finite; the World is a real pymunk Space whose queries work; rays agree
with pymunk's own queries on it."""

import math

import numpy as np
import pymunk
import pytest
from hypothesis import given, settings, strategies as st

from catmouse.env import parallel_env
from catmouse.core.layouts import Box, Circle, connected, living_room, occupancy, same_layout
from catmouse.core import physics as P
from catmouse.core.physics import World
from catmouse.core.rules import control_force
from catmouse.core.sensors import DIRECTIONS, ray_distances


def in_room(env):
    W, H = env.config.room.width, env.config.room.height
    for x, y, vx, vy in zip(env.world.x, env.world.y, env.world.vx, env.world.vy):
        assert all(math.isfinite(v) for v in (x, y, vx, vy))
        assert 0.0 <= x <= W and 0.0 <= y <= H


@pytest.mark.parametrize("cfg", [dict(), dict(toy="dot", action_mode="continuous"),
                                 dict(n_cats=3, turn_taking=True),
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
            acts[a] = (int(rng.integers(9)) if hasattr(sp, "n")
                       else np.sign(rng.uniform(-1, 1, 2)).astype(np.float32))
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


def pymunk_rays(space, x, y, max_range):
    """Reference: pymunk's segment_query_first on the env's own space, against walls and furniture
    (the walls' inner faces are the room's bounds)."""
    only_room = pymunk.ShapeFilter(mask=P.WALL | P.FURNITURE)
    out = []
    for ux, uy in DIRECTIONS:
        hit = space.segment_query_first((x, y), (x + ux * max_range, y + uy * max_range), 0.0, only_room)
        out.append(hit.alpha * max_range)
    return out


def test_rays_match_pymunk_queries_on_the_env_space():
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
            ref = pymunk_rays(e.physics.space, x, y, 10.0)
            np.testing.assert_allclose(ours, ref, atol=1e-6)
            checked += 1
    assert checked > 800


def test_the_episode_space_is_a_real_pymunk_space():
    """``env.physics.space`` holds the room's shapes and the agents' bodies, and pymunk's queries
    find them."""
    e = parallel_env(layout="living_room", n_cats=2)
    e.reset(seed=5)
    space = e.physics.space
    assert isinstance(space, pymunk.Space)
    furniture = e.world.shapes
    assert len(space.shapes) == 4 + len(furniture) + 3  # walls, furniture, one disc per agent
    assert list(space.bodies) == e.physics.bodies and len(space.bodies) == 3
    kinds = sorted(s.collision_type for s in space.shapes)
    assert kinds == sorted([P.WALL] * 4 + [P.FURNITURE] * len(furniture) + [P.CAT, P.CAT, P.TOY])
    # the cat's own disc, found where the cat is
    cat = space.point_query_nearest((e.world.x[0], e.world.y[0]), 0.0, pymunk.ShapeFilter())
    assert cat is not None and cat.shape.body is e.physics.bodies[0]
    # a point inside a box finds that box
    box = next(s for s in furniture if isinstance(s, Box))
    cx, cy = (box.bounds[0] + box.bounds[2]) / 2, (box.bounds[1] + box.bounds[3]) / 2
    hits = space.point_query((cx, cy), 0.0, pymunk.ShapeFilter(mask=P.FURNITURE))
    assert [h.shape.collision_type for h in hits] == [P.FURNITURE]
    assert hits[0].shape.bb.contains_vect((cx, cy))
    # a segment across the room from the left wall's face hits the furniture or the right wall first
    hit = space.segment_query_first((0.01, 0.3), (3.99, 0.3), 0.0,
                                    pymunk.ShapeFilter(mask=P.WALL | P.FURNITURE))
    assert hit is not None and hit.shape.collision_type in (P.WALL, P.FURNITURE)
    # the agents move their bodies, and their shapes follow
    z = {a: 4 for a in e.agents}
    for _ in range(3):
        e.step({**z, "cat_0": 5})
    assert e.physics.bodies[0].position == (e.world.x[0], e.world.y[0])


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
    """The World counts the toy's contacts with one handler for the toy and any shape: bodies
    pushed around a furnished room, into the furniture and the walls, move exactly as in the same
    room built step by step with pymunk's classes, and the toy's contacts open and close as that
    room's separate handlers for walls and for furniture see them."""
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
        fast.clear_events()
        fast.step(forces, 0.02, 5)
        fast.read_into(xs, ys, vxs, vys)
        assert list(zip(xs, ys, vxs, vys)) == fast.peek()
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
    that axis, and moves the pymunk body too (the next tick starts from there)."""
    w = World(4.0, 3.0, (), (0.12, 0.04), (4.0, 0.2), [(1.0, 1.5), (3.0, 1.5)], False)
    cat = w.bodies[0]
    cat.position = (0.12 - 0.05, 2.0)
    cat.velocity = (-1.0, 0.5)
    assert w.read()[0] == (0.12, 2.0, 0.0, 0.5) and w.peek()[0] == (0.12, 2.0, 0.0, 0.5)
    cat.position = (0.12 - 0.005, 2.0)  # within PENETRATION: left as it is
    assert w.read()[0][0] == 0.12 - 0.005
    cat.position = (float("nan"), 2.0)
    with pytest.raises(FloatingPointError, match="NaN"):
        w.read()


def test_set_state_starts_a_scratch_world_where_the_other_is():
    """A scratch World set to another's state steps as that one does (the oracle's rollouts):
    exactly on free floor, within a millimetre against a wall (pymunk warm-starts a contact from
    the previous tick's impulses, which the scratch world has not had)."""
    radii, masses = (0.12, 0.04), (4.0, 0.2)
    for start, force, close in ((((1.0, 1.0), (3.0, 2.0)), ((8.0, 4.0), (-0.3, 0.2)), 0.0),
                                (((1.0, 0.2), (3.0, 2.0)), ((0.0, -40.0), (0.3, 0.0)), 1e-3)):
        world = World(4.0, 3.0, living_room(), radii, masses, start, False)
        scratch = World(4.0, 3.0, living_room(), radii, masses, [(2.0, 1.5), (0.5, 2.5)], False)
        for _ in range(3):
            world.step(force, 0.02, 5)
        state = world.read()
        scratch.set_state(*zip(*state))
        assert scratch.peek() == state
        for w in (world, scratch):
            w.step(force, 0.02, 5)
        got, want = np.array(scratch.read()), np.array(world.read())
        assert np.abs(got[:, :2] - want[:, :2]).max() <= close
        if close == 0.0:
            assert (got == want).all()
        else:
            assert want[0, 1] == pytest.approx(0.12, abs=0.01)  # the cat pressed against the bottom wall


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
            assert all(s.distance(e.world.x[i], e.world.y[i]) > e.params.radius[i] for s in shapes)
    assert connected(occupancy(living_room(), 4.0, 3.0, 0.14))


def test_same_layout_is_identity_or_equal_shapes():
    room = living_room()
    assert same_layout(room, room)
    assert same_layout(room, list(room))                      # a user's list of the same shapes
    assert same_layout((), [])
    assert not same_layout(room, room[:-1])
    assert not same_layout(room, (*room[:-1], Box(0.5, 0.5, 0.4, 0.4)))


def test_toy_contacts_open_and_close():
    e = parallel_env(layout="empty", action_mode="continuous")
    e.reset(seed=0, options={"positions": {"cat_0": (3.5, 1.5), "mouse_0": (0.06, 1.5)}})
    z = np.zeros(2, np.float32)
    _, _, _, _, info = e.step({"cat_0": z, "mouse_0": np.array([-1, 0], np.float32)})
    assert info["mouse_0"]["contact"] and info["mouse_0"]["bumps"] == 1
    for _ in range(10):
        _, _, _, _, info = e.step({"cat_0": z, "mouse_0": np.array([1, 0], np.float32)})
    assert not info["mouse_0"]["contact"] and e.physics._touching == 0
