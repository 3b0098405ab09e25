"""The physics: the one module of the env that touches pymunk (with :mod:`catmouse.pymunk_shim`).

A :class:`World` is one ``pymunk.Space``, rebuilt from scratch at every reset with its shapes
added in a fixed order (a reused space diverges through cached contact impulses, pymunk #181).
Bodies are discs with infinite moment (they do not spin) and no friction; the walls are thick
segments whose inner faces are the room's bounds. Shapes keep pymunk's defaults of friction 0
and elasticity 0 (bodies slide along walls and do not bounce). Agents are driven by forces held
constant over a control period (see :func:`catmouse.rules.control_force`); collisions are pymunk's.

The world is built and stepped with pymunk's public API, so ``World.space`` is an ordinary
``pymunk.Space``: its ``shapes`` and ``bodies`` are the room's, and its queries
(``point_query``, ``segment_query_first``, ...) work on it. ``World.bodies`` are the agents'
bodies in agent order. Only the tick loop — the force writes, ``Space.step`` and the reads of
positions and velocities — goes through :mod:`catmouse.pymunk_shim`, which makes the chipmunk
calls behind them (several times cheaper than pymunk's wrappers).

Collision categories: cats collide with walls, furniture and other cats; a `mouse` toy with walls
and furniture; a `dot` toy with walls only (it passes over furniture). Cats and the toy never
collide: a catch is a distance test in the rules.
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Sequence

import pymunk

from catmouse import pymunk_shim as shim
from catmouse.layouts import Box

WALL, FURNITURE, CAT, TOY = 1, 2, 4, 8
"""Collision types, and the categories of the shape filters."""
WALL_RADIUS = 0.25
SLOP = 0.001
BIAS = 0.5 ** 60
PENETRATION = 0.01  # metres a disc may sink into a wall before read() clamps it


class World:
    """Physics of one room. Positions in metres, origin at the room's lower-left corner.

    Body ``i`` follows the env's agent order: cats first, then the toy; :meth:`read` gives their
    positions and velocities.
    """

    def __init__(self, width: float, height: float, shapes: Sequence, radii: Sequence[float],
                 masses: Sequence[float], positions: Sequence[tuple], toy_passes_furniture: bool):
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.damping = 1.0
        space.collision_slop = SLOP
        # Correct half of an overlap every 1/60 s (pymunk's default is 10 %): a cat slamming into
        # a table at 3 m/s then sinks in ~3 mm instead of ~14 mm.
        space.collision_bias = BIAS
        r = WALL_RADIUS
        walls = [((-r, -r), (width + r, -r)), ((width + r, -r), (width + r, height + r)),
                 ((width + r, height + r), (-r, height + r)), ((-r, height + r), (-r, -r))]
        statics = []
        for a, b in walls:
            seg = pymunk.Segment(space.static_body, a, b, r)
            seg.filter, seg.collision_type = pymunk.ShapeFilter(categories=WALL), WALL
            statics.append(seg)
        for s in shapes:
            if isinstance(s, Box):
                x0, y0, x1, y1 = s.bounds
                shape = pymunk.Poly(space.static_body, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
            else:
                shape = pymunk.Circle(space.static_body, s.r, (s.x, s.y))
            shape.filter, shape.collision_type = pymunk.ShapeFilter(categories=FURNITURE), FURNITURE
            statics.append(shape)
        space.add(*statics)
        cat_filter = pymunk.ShapeFilter(categories=CAT, mask=WALL | FURNITURE | CAT)
        toy_filter = pymunk.ShapeFilter(categories=TOY, mask=WALL if toy_passes_furniture else WALL | FURNITURE)
        n = len(radii)
        self.bodies = []
        for i, (rad, m, pos) in enumerate(zip(radii, masses, positions)):
            toy = i == n - 1
            body = pymunk.Body(m, math.inf)
            body.position = pos
            disc = pymunk.Circle(body, rad)
            disc.filter, disc.collision_type = (toy_filter, TOY) if toy else (cat_filter, CAT)
            space.add(body, disc)
            self.bodies.append(body)
        self._handles = [shim.handle(b) for b in self.bodies]
        self.toy_contact = False  # the toy touched a wall or furniture since the flag was cleared
        self.toy_bumps = 0        # new toy contacts since the counter was cleared
        self._touching = 0        # toy contacts open now (begin minus separate)
        # The toy collides with walls and furniture only (its mask), so one handler for the toy
        # and any other shape sees exactly its contacts.
        space.on_collision(TOY, None, begin=self._toy_begin, separate=self._toy_separate)
        self.space = space
        self.width, self.height = width, height
        self.radii = tuple(radii)

    def _toy_begin(self, arbiter, space, data):
        self._touching += 1
        self.toy_contact = True
        self.toy_bumps += 1

    def _toy_separate(self, arbiter, space, data):
        self._touching -= 1

    def clear_events(self) -> None:
        """Start a new control period: the contact flag holds if the toy is still touching."""
        self.toy_contact = self._touching > 0
        self.toy_bumps = 0

    def step(self, forces: Sequence[tuple], dt: float, substeps: int,
             moving: Optional[Sequence[bool]] = None,
             on_substep: Optional[Callable[["World"], None]] = None) -> None:
        """Advance `substeps` ticks of `dt`, each body pushed by its constant force (pymunk
        clears forces after every tick, so they are set before each).

        Bodies with ``moving[i]`` False are held still (velocity zeroed before every tick, and
        given back after the last) — used for turn-taking. ``on_substep(world)`` is called after
        every tick (session recording).
        """
        space, set_force, space_step = self.space, shim.set_force, shim.step
        if moving is None:
            pairs = list(zip(self._handles, forces))
            for _ in range(substeps):
                for h, force in pairs:
                    set_force(h, force)
                space_step(space, dt)
                if on_substep is not None:
                    on_substep(self)
            return
        held = [(b, b.velocity) for b, m in zip(self.bodies, moving) if not m]
        for _ in range(substeps):
            for body, h, force, m in zip(self.bodies, self._handles, forces, moving):
                if m:
                    set_force(h, force)
                else:
                    body.velocity = (0.0, 0.0)
            space_step(space, dt)
            if on_substep is not None:
                on_substep(self)
        for body, v in held:
            body.velocity = v

    def peek(self) -> list:
        """[(x, y, vx, vy)] per body as pymunk has them now, unchecked (for per-tick hooks)."""
        return [shim.state(h) for h in self._handles]

    def read(self) -> list:
        """[(x, y, vx, vy)] per body (see :meth:`read_into`)."""
        n = len(self.bodies)
        x, y, vx, vy = [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n
        self.read_into(x, y, vx, vy)
        return list(zip(x, y, vx, vy))

    def read_into(self, xs: list, ys: list, vxs: list, vys: list) -> None:
        """Write every body's position and velocity into the lists (one entry per body).

        A body whose disc pushes more than ``PENETRATION`` into a wall is put back inside (the
        thick walls and the speed cap already prevent it; this is the last line of defence).
        """
        for i, (body, h, r) in enumerate(zip(self.bodies, self._handles, self.radii)):
            x, y, vx, vy = shim.state(h)
            lo = r - PENETRATION
            if not (lo <= x <= self.width - lo and lo <= y <= self.height - lo):
                # Never leave the room (and never keep a NaN): clamp and stop the offending axis.
                if x != x or y != y:
                    raise FloatingPointError(f"physics produced a NaN position {(x, y)}")
                cx, cy = min(max(x, r), self.width - r), min(max(y, r), self.height - r)
                if cx != x:
                    vx = 0.0
                if cy != y:
                    vy = 0.0
                body.position = (cx, cy)
                body.velocity = (vx, vy)
                self.space.reindex_shapes_for_body(body)
                x, y = cx, cy
            xs[i], ys[i], vxs[i], vys[i] = x, y, vx, vy
