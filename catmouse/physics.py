"""The one module that touches pymunk.

A :class:`World` is one pymunk ``Space``, rebuilt from scratch at every reset with its shapes
added in a fixed order (a reused space diverges through cached contact impulses, pymunk #181).
Its bodies and shapes are made through pymunk's chipmunk functions directly (the calls pymunk's
classes make; a test checks the World against a room built with those classes, bit for bit).
Bodies are discs with infinite moment (they do not spin) and no friction; the walls are thick
segments whose inner faces are the room's bounds. Shapes keep chipmunk's defaults of friction 0
and elasticity 0 (bodies slide along walls and do not bounce). Agents are driven by forces held
constant over a control period (see :func:`catmouse.rules.control_force`); collisions are pymunk's.

Collision categories: cats collide with walls, furniture and other cats; a `mouse` toy with walls
and furniture; a `dot` toy with walls only (it passes over furniture). Cats and the toy never
collide: a catch is a distance test in the rules.
"""

from __future__ import annotations

import functools
import math
import weakref
from typing import Callable, Optional, Sequence

import pymunk
from pymunk._chipmunk import ffi as _ffi, lib as _cp  # the C functions behind Space.step and Body.force

from catmouse.layouts import Box

WALL, FURNITURE, CAT, TOY = 1, 2, 4, 8
WALL_RADIUS = 0.25
SLOP = 0.001
BIAS = 0.5 ** 60
PENETRATION = 0.01  # metres a disc may sink into a wall before read() clamps it


_IDENTITY = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0)  # the cpTransform that pymunk's Poly passes by default


def _free(cspace, shapes, bodies) -> None:
    """Remove a World's shapes, then its bodies, from its space and free them (what pymunk's
    finalisers do)."""
    for shape in shapes:
        if _cp.cpShapeGetSpace(shape) != _ffi.NULL:
            _cp.cpSpaceRemoveShape(cspace, shape)
        _cp.cpShapeFree(shape)
    for body in bodies:
        if _cp.cpBodyGetSpace(body) != _ffi.NULL:
            _cp.cpSpaceRemoveBody(cspace, body)
        _cp.cpBodyFree(body)


@functools.lru_cache(maxsize=None)
def _period(n: int, substeps: int):
    """``run(cspace, dt, body_0, force_0, …)``: `substeps` ticks of chipmunk with every body's
    force set before each tick (chipmunk clears forces after a tick), written out call by call."""
    tick = "".join(f"    set_force(b{i}, f{i})\n" for i in range(n)) + "    space_step(cspace, dt)\n"
    args = ", ".join(f"b{i}, f{i}" for i in range(n))
    ns = {"set_force": _cp.cpBodySetForce, "space_step": _cp.cpSpaceStep}
    exec(f"def run(cspace, dt, {args}):\n" + tick * substeps, ns)
    return ns["run"]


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
        wall_filter = pymunk.ShapeFilter(categories=WALL)
        walls = [((-r, -r), (width + r, -r)), ((width + r, -r), (width + r, height + r)),
                 ((width + r, height + r), (-r, height + r)), ((-r, height + r), (-r, -r))]
        # The bodies and shapes are chipmunk's, made and added directly with the calls (and in the
        # order) that pymunk's Body, Segment, Poly, Circle, Space.static_body and Space.add make:
        # nothing needs them as pymunk objects, and pymunk's wrappers cost more than the physics
        # of a short episode (end-on-bump tasks reset every few seconds). `_free` frees them.
        cspace = space._space
        cstatic = _cp.cpBodyNewStatic()
        _cp.cpSpaceAddBody(cspace, cstatic)
        set_filter, set_type, add_shape = _cp.cpShapeSetFilter, _cp.cpShapeSetCollisionType, _cp.cpSpaceAddShape
        statics = []
        for a, b in walls:
            statics.append((_cp.cpSegmentShapeNew(cstatic, a, b, r), wall_filter, WALL))
        furn_filter = pymunk.ShapeFilter(categories=FURNITURE)
        for s in shapes:
            if isinstance(s, Box):
                x0, y0, x1, y1 = s.bounds
                shape = _cp.cpPolyShapeNew(cstatic, 4, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)], _IDENTITY, 0.0)
            else:
                shape = _cp.cpCircleShapeNew(cstatic, s.r, (s.x, s.y))
            statics.append((shape, furn_filter, FURNITURE))
        for shape, filt, kind in statics:
            set_filter(shape, filt)
            set_type(shape, kind)
            add_shape(cspace, shape)
        cat_filter = pymunk.ShapeFilter(categories=CAT, mask=WALL | FURNITURE | CAT)
        toy_filter = pymunk.ShapeFilter(categories=TOY, mask=WALL if toy_passes_furniture else WALL | FURNITURE)
        n = len(radii)
        self._cbodies, discs = [], []
        for i, (rad, m, pos) in enumerate(zip(radii, masses, positions)):
            body = _cp.cpBodyNew(m, math.inf)
            _cp.cpBodySetPosition(body, pos)
            disc = _cp.cpCircleShapeNew(body, rad, (0.0, 0.0))
            set_filter(disc, cat_filter if i < n - 1 else toy_filter)
            set_type(disc, CAT if i < n - 1 else TOY)
            _cp.cpSpaceAddBody(cspace, body)
            add_shape(cspace, disc)
            self._cbodies.append(body)
            discs.append(disc)
        # Runs when the World is collected, before anything it holds is cleared (the space and
        # the handler are still alive), or at exit.
        weakref.finalize(self, _free, cspace, [shape for shape, _, _ in statics] + discs, self._cbodies + [cstatic])
        self.toy_contact = False  # the toy touched a wall or furniture since the flag was cleared
        self.toy_bumps = 0        # new toy contacts since the counter was cleared
        self._touching = 0        # toy contacts open now (begin minus separate)
        # The toy collides with walls and furniture only (its mask), so one handler for the toy
        # and any other shape sees exactly its contacts.
        space.on_collision(TOY, None, begin=self._toy_begin, separate=self._toy_separate)
        self._cspace = cspace
        # One cpVect per body holds its force for the period: chipmunk reads a struct passed by
        # value faster than it converts a Python tuple, and it is passed every tick.
        self._fptrs = [_ffi.new("cpVect *") for _ in self._cbodies]
        self._fvecs = [p[0] for p in self._fptrs]
        self._pairs = list(zip(self._cbodies, self._fvecs))
        self._flat = tuple(x for pair in self._pairs for x in pair)
        self.space = space
        self.width, self.height = width, height
        self.radii = tuple(radii)
        lo = [r - PENETRATION for r in radii]
        self._inside = [(cb, a, width - a, height - a) for cb, a in zip(self._cbodies, lo)]  # lo, x max, y max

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
        """Advance `substeps` ticks of `dt`, each body pushed by its constant force.

        Bodies with ``moving[i]`` False are held still (velocity zeroed before every tick) — used
        for turn-taking. ``on_substep(world)`` is called after every tick (session recording).
        """
        # The hot loop calls chipmunk directly: pymunk's Space.step and Body.force wrappers cost
        # more than the physics here. Nothing is added to or removed from the space during a
        # step, which is all Space.step's extra work handles; a test checks the World against the
        # same room built and stepped through pymunk's public API, bit for bit.
        cbodies = self._cbodies
        cspace = self._cspace
        set_force = _cp.cpBodySetForce
        space_step = _cp.cpSpaceStep
        self.space._locked = True
        try:
            if moving is None:
                for v, (fx, fy) in zip(self._fvecs, forces):
                    v.x = fx
                    v.y = fy
                if on_substep is None:
                    _period(len(cbodies), substeps)(cspace, dt, *self._flat)
                    return
                for _ in range(substeps):
                    for b, f in self._pairs:
                        set_force(b, f)
                    space_step(cspace, dt)
                    on_substep(self)
                return
            saved = [_cp.cpBodyGetVelocity(cb) for cb in cbodies]
            for _ in range(substeps):
                for cb, f, m in zip(cbodies, forces, moving):
                    if m:
                        set_force(cb, f)
                    else:
                        _cp.cpBodySetVelocity(cb, (0.0, 0.0))
                space_step(cspace, dt)
                if on_substep is not None:
                    on_substep(self)
            for cb, v, m in zip(cbodies, saved, moving):
                if not m:
                    _cp.cpBodySetVelocity(cb, v)
        finally:
            self.space._locked = False

    def period(self, forces: Sequence[tuple], dt: float, substeps: int, xs: list, ys: list, vxs: list,
               vys: list) -> None:
        """One control period on the plain path: :meth:`clear_events`, :meth:`step` (no held
        bodies, no hook) and :meth:`read_into` the lists."""
        self.clear_events()
        self.step(forces, dt, substeps)
        self.read_into(xs, ys, vxs, vys)

    def peek(self) -> list:
        """[(x, y, vx, vy)] per body as chipmunk has them now, unchecked (for per-tick hooks)."""
        get_p, get_v = _cp.cpBodyGetPosition, _cp.cpBodyGetVelocity
        out = []
        for cb in self._cbodies:
            p, v = get_p(cb), get_v(cb)
            out.append((p.x, p.y, v.x, v.y))
        return out

    def read(self) -> list:
        """[(x, y, vx, vy)] per body (see :meth:`read_into`)."""
        n = len(self._cbodies)
        x, y, vx, vy = [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n
        self.read_into(x, y, vx, vy)
        return list(zip(x, y, vx, vy))

    def read_into(self, xs: list, ys: list, vxs: list, vys: list) -> None:
        """Write every body's position and velocity into the lists (one entry per body).

        A body whose disc pushes more than ``PENETRATION`` into a wall is put back inside (the
        thick walls and the speed cap already prevent it; this is the last line of defence).
        """
        get_p, get_v = _cp.cpBodyGetPosition, _cp.cpBodyGetVelocity
        i = 0
        for cb, lo, xmax, ymax in self._inside:
            p = get_p(cb)
            x, y = p.x, p.y
            v = get_v(cb)
            vx, vy = v.x, v.y
            if not (lo <= x <= xmax and lo <= y <= ymax):
                # Never leave the room (and never keep a NaN): clamp and stop the offending axis.
                if x != x or y != y:
                    raise FloatingPointError(f"physics produced a NaN position {(x, y)}")
                r, w, h = self.radii[i], self.width, self.height
                cx, cy = min(max(x, r), w - r), min(max(y, r), h - r)
                if cx != x:
                    vx = 0.0
                if cy != y:
                    vy = 0.0
                _cp.cpBodySetPosition(cb, (cx, cy))
                _cp.cpBodySetVelocity(cb, (vx, vy))
                _cp.cpSpaceReindexShapesForBody(self._cspace, cb)
                x, y = cx, cy
            xs[i] = x
            ys[i] = y
            vxs[i] = vx
            vys[i] = vy
            i += 1
