"""The physics: the one module of the env that touches pymunk (with :mod:`catmouse.core.pymunk_shim`).

A :class:`World` is one ``pymunk.Space``, rebuilt from scratch at every reset with its shapes
added in a fixed order (a reused space diverges through cached contact impulses, pymunk #181).
Bodies are discs with infinite moment (they do not spin) and no friction; the walls are thick
segments whose inner faces are the room's bounds. Shapes keep pymunk's defaults of friction 0
and elasticity 0 (bodies slide along walls and do not bounce). Agents are driven by forces held
constant over a control period (see :func:`catmouse.core.rules.control_force`); collisions are pymunk's.

The world is built and stepped with pymunk's public API, so ``World.space`` is an ordinary
``pymunk.Space``: its ``shapes`` and ``bodies`` are the room's, and its queries
(``point_query``, ``segment_query_first``, ...) work on it. ``World.bodies`` are the agents'
bodies in agent order. Only the tick loop — the force writes, ``Space.step`` and the reads of
positions and velocities — goes through :mod:`catmouse.core.pymunk_shim`, which makes the chipmunk
calls behind them (several times cheaper than pymunk's wrappers).

Collision categories: cats collide with walls, furniture and other cats; a `mouse` toy with walls
and furniture; a `dot` toy with walls only (it passes over furniture). Cats and the toy never
collide: a catch is a distance test in the rules.
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Sequence

import pymunk

from catmouse.core import pymunk_shim as shim
from catmouse.core.layouts import Box

WALL, FURNITURE, CAT, TOY = 1, 2, 4, 8
"""Collision types, and the categories of the shape filters."""
WALL_RADIUS = 0.25
SLOP = 0.001
BIAS = 0.5 ** 60
PENETRATION = 0.01  # metres a disc may sink into a wall before read() clamps it


def _new_space() -> pymunk.Space:
    """An empty space with the solver settings of every room."""
    space = pymunk.Space()
    space.gravity = (0.0, 0.0)
    space.damping = 1.0
    space.collision_slop = SLOP
    # Correct half of an overlap every 1/60 s (pymunk's default is 10 %): a cat slamming into
    # a table at 3 m/s then sinks in ~3 mm instead of ~14 mm.
    space.collision_bias = BIAS
    return space


def _room(space, width: float, height: float, shapes, ox: float = 0.0, oy: float = 0.0) -> list:
    """The static shapes of a room with its lower-left corner at (ox, oy): four thick walls whose
    inner faces are its bounds, then its furniture, in that order (not yet added to `space`)."""
    r = WALL_RADIUS
    corners = [(ox - r, oy - r), (ox + width + r, oy - r), (ox + width + r, oy + height + r),
               (ox - r, oy + height + r)]
    out = []
    for a, b in zip(corners, corners[1:] + corners[:1]):
        seg = pymunk.Segment(space.static_body, a, b, r)
        seg.filter, seg.collision_type = pymunk.ShapeFilter(categories=WALL), WALL
        out.append(seg)
    for s in shapes:
        if isinstance(s, Box):
            x0, y0, x1, y1 = s.bounds
            shape = pymunk.Poly(space.static_body, [(ox + x0, oy + y0), (ox + x1, oy + y0),
                                                    (ox + x1, oy + y1), (ox + x0, oy + y1)])
        else:
            shape = pymunk.Circle(space.static_body, s.r, (ox + s.x, oy + s.y))
        shape.filter, shape.collision_type = pymunk.ShapeFilter(categories=FURNITURE), FURNITURE
        out.append(shape)
    return out


def _filters(toy_passes_furniture: bool, cats_collide: bool) -> tuple:
    """The shape filters of a cat's disc and of the toy's (the categories of the module docstring)."""
    cat = pymunk.ShapeFilter(categories=CAT, mask=WALL | FURNITURE | (CAT if cats_collide else 0))
    toy = pymunk.ShapeFilter(categories=TOY, mask=WALL if toy_passes_furniture else WALL | FURNITURE)
    return cat, toy


def _disc(space, radius: float, mass: float, position, kind: tuple) -> pymunk.Body:
    """An agent's body (a disc that does not spin) at `position`, added to `space`; `kind` is its
    (shape filter, collision type)."""
    body = pymunk.Body(mass, math.inf)
    body.position = position
    disc = pymunk.Circle(body, radius)
    disc.filter, disc.collision_type = kind
    space.add(body, disc)
    return body


class World:
    """Physics of one room. Positions in metres, origin at the room's lower-left corner.

    Body ``i`` follows the env's agent order: cats first, then the toy; :meth:`read` gives their
    positions and velocities.
    """

    def __init__(self, width: float, height: float, shapes: Sequence, radii: Sequence[float],
                 masses: Sequence[float], positions: Sequence[tuple], toy_passes_furniture: bool):
        space = _new_space()
        space.add(*_room(space, width, height, shapes))
        cat_filter, toy_filter = _filters(toy_passes_furniture, cats_collide=True)
        n = len(radii)
        self.bodies = []
        for i, (rad, m, pos) in enumerate(zip(radii, masses, positions)):
            self.bodies.append(_disc(space, rad, m, pos,
                                     (toy_filter, TOY) if i == n - 1 else (cat_filter, CAT)))
        self._handles = [shim.handle(b) for b in self.bodies]
        self.toy_contact = False  # the toy touched a wall or furniture since the flag was cleared
        self.toy_bumps = 0        # new toy contacts since the counter was cleared
        self._touching = 0        # toy contacts open now (begin minus separate)
        # The toy collides with walls and furniture only (its mask), so one handler for the toy
        # and any other shape sees exactly its contacts.
        space.on_collision(TOY, None, begin=self._toy_begin, separate=self._toy_separate)
        self.space = space
        self.width, self.height = width, height
        self.shapes = tuple(shapes)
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

    def set_state(self, xs, ys, vxs, vys) -> None:
        """Put every body at (x, y) with velocity (vx, vy) (one entry per body), the forces cleared:
        a planner's scratch world rolled forward from a given state."""
        for body, x, y, vx, vy in zip(self.bodies, xs, ys, vxs, vys):
            body.position = (x, y)
            body.velocity = (vx, vy)
            body.force = (0.0, 0.0)
            self.space.reindex_shapes_for_body(body)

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


# --------------------------------------------------------------------------- many worlds in one space
TILE_GAP = 2.0
"""Metres of empty space between two tiles of a :class:`TiledWorlds` (walls are 0.25 m thick)."""


class TiledWorlds:
    """Physics of N worlds at once: rooms tiled far apart in **one** ``pymunk.Space``.

    Every room ``layouts[r]`` (its walls and furniture) is built ``copies`` times, once per tile;
    tile ``t`` holds room ``t // copies`` (:attr:`tile_room`), and the shapes never change after
    construction. World k has its ``n_agents`` bodies in one tile at a time; :meth:`place` moves
    a world's bodies into a tile (a new episode, perhaps in another room), and
    :meth:`tiles_of` says which tile of a room a world uses: copy ``k % copies`` of it. With
    ``tile_per_world`` (the default) there are ``copies = ceil(n_worlds / len(layouts))`` of each
    room, so the worlds spread over at least as many tiles as there are worlds: N worlds of one
    fixed room each have a tile of their own, and worlds drawing from a pool of rooms meet about
    one other world's bodies in a tile on average, however large N is. pymunk's broad phase then
    pairs a body only with the shapes of its own tile, so the cost of a tick per world does not
    grow with N (with all worlds in one tile it grows as the worlds' bodies overlap). Without it,
    one tile per room (``copies == 1``), as before the option existed.

    The bodies collide with walls and furniture as in :class:`World` (the same categories,
    masks, radii, masses and solver settings) and never with another world's: cats and the toy
    never collide anyway, and with one cat (``cats_collide=False``) a cat's mask leaves out other
    cats, so several worlds may share a tile. With several cats (``cats_collide=True``) the caller
    keeps each world in tiles of its own. Tiles are :data:`TILE_GAP` apart. Forces are written
    and positions and velocities read for every body in one call each through pymunk's public
    ``pymunk.batch`` module. Positions in and out are room-local (origin at the room's
    lower-left corner); the tile's origin (:attr:`origins`) is added on the way in and taken off
    on the way out, so pymunk works in coordinates up to a few hundred metres, whose last bits
    are coarser than a room's own (about 6e-14 m at 384 m against 9e-16 at 4 m); arrays are
    (N, n_agents).

    A shared space is not rebuilt at every episode (:class:`World` is): an episode that starts in
    a tile that another episode used meets pymunk's cached state there, so a batch is
    deterministic as a whole for its construction and its inputs, and agrees with the single env
    in distribution, not bit for bit.
    """

    def __init__(self, width: float, height: float, layouts: Sequence, n_worlds: int, radii: Sequence[float],
                 masses: Sequence[float], toy_passes_furniture: bool, cats_collide: bool,
                 tile_per_world: bool = True):
        import numpy as np
        import pymunk.batch as pb

        self._np, self._pb = np, pb
        space = _new_space()
        self.copies = max(1, math.ceil(n_worlds / len(layouts))) if tile_per_world else 1
        """Tiles of each room (see the class docstring)."""
        self.tile_room = np.repeat(np.arange(len(layouts)), self.copies)
        """(T,) the room (index in `layouts`) of each tile."""
        n_tiles = len(self.tile_room)
        cols = max(1, math.ceil(math.sqrt(n_tiles)))
        pitch_x, pitch_y = width + TILE_GAP, height + TILE_GAP
        self.origins = np.array([((t % cols) * pitch_x, (t // cols) * pitch_y) for t in range(n_tiles)])
        """(T, 2) each tile's lower-left corner in the space's coordinates."""
        space.add(*[shape for (ox, oy), r in zip(self.origins.tolist(), self.tile_room.tolist())
                    for shape in _room(space, width, height, layouts[r], ox, oy)])
        n_agents = len(radii)
        worlds = np.arange(n_worlds)
        # The bodies are built in tiles of their own where there are enough (tile_per_world): pymunk's
        # tree of moving shapes never rebalances, and one built from N boxes at one place stays deep
        # (at N = 4096 worlds of 4096 rooms a tick cost about 12 times as much). They are placed in
        # their episodes' tiles before the first tick.
        rooms = worlds % len(layouts) if tile_per_world else np.zeros(n_worlds, dtype=np.int64)
        self.tile = self.tiles_of(worlds, rooms)
        """(N,) the tile each world's bodies are in."""
        cat_filter, toy_filter = _filters(toy_passes_furniture, cats_collide)
        self.bodies = []
        self._world_of_toy = {}
        for k, (ox, oy) in enumerate(self.origins[self.tile].tolist()):
            for i, (rad, m) in enumerate(zip(radii, masses)):
                toy = i == n_agents - 1
                body = _disc(space, rad, m, (ox + width * (i + 1) / (n_agents + 1), oy + height / 2),
                             (toy_filter, TOY) if toy else (cat_filter, CAT))
                self.bodies.append(body)
                if toy:
                    self._world_of_toy[next(iter(body.shapes))] = k
        space.on_collision(TOY, None, begin=self._toy_begin, separate=self._toy_separate)
        self.space = space
        self.width, self.height = width, height
        self.n_worlds, self.n_agents = n_worlds, n_agents
        self.radii = np.array(radii, dtype=np.float64)
        self.toy_contact = np.zeros(n_worlds, dtype=bool)
        """(N,) the toy touched a wall or furniture since the flags were cleared."""
        self.toy_bumps = np.zeros(n_worlds, dtype=np.int64)
        """(N,) new toy contacts since the counters were cleared."""
        self._touching = np.zeros(n_worlds, dtype=np.int64)
        self._carried = np.zeros(n_worlds, dtype=np.int64)  # contacts met again after a rebuild: no bumps
        self._episode = np.zeros(n_worlds, dtype=np.int64)
        self._open = {}  # (toy shape, other shape) -> the episode of its world when the contact began
        self._state_fields = pb.BodyFields.POSITION | pb.BodyFields.VELOCITY
        layout = pb.get_body_layout(self._state_fields)
        self._pos = layout[pb.BodyFields.POSITION][0]
        self._vel = layout[pb.BodyFields.VELOCITY][0]
        self._stride = layout.float_stride
        self._buf = pb.Buffer()
        # pymunk.batch lists the agents' bodies in the order they were added, then the static body;
        # a set call must give a record for every one of them (it reads that many).
        ids = pb.Buffer()
        pb.get_space_bodies(space, pb.BodyFields.BODY_ID, ids)
        listed = list(memoryview(ids.int_buf()).cast("P"))
        if listed[:len(self.bodies)] != [b.id for b in self.bodies]:
            raise RuntimeError("pymunk.batch lists the bodies in another order than they were added")
        self._forces = np.zeros((len(listed), 2))

    def tiles_of(self, worlds, rooms):
        """(K,) the tile where worlds `worlds` (K,) play an episode in rooms `rooms` (K,): copy
        ``world % copies`` of the room."""
        return self._np.asarray(rooms, dtype=self._np.int64) * self.copies + \
            self._np.asarray(worlds, dtype=self._np.int64) % self.copies

    # ---------------------------------------------------------------- contacts
    def _contact(self, arbiter):
        """(toy shape, other shape, world) of a contact of a toy."""
        a, b = arbiter.shapes
        if a in self._world_of_toy:
            return a, b, self._world_of_toy[a]
        return b, a, self._world_of_toy.get(b)

    def _toy_begin(self, arbiter, space, data):
        toy, other, k = self._contact(arbiter)
        self._open[toy, other] = self._episode[k]
        self._touching[k] += 1
        self.toy_contact[k] = True
        if self._carried[k] > 0:
            self._carried[k] -= 1
        else:
            self.toy_bumps[k] += 1

    def _toy_separate(self, arbiter, space, data):
        toy, other, k = self._contact(arbiter)
        # not a contact of an earlier episode
        if k is not None and self._open.pop((toy, other), None) == self._episode[k]:
            self._touching[k] -= 1

    def clear_events(self) -> None:
        """Start a new control period: a world's contact flag holds if its toy is still touching
        (or touched before a rebuild: the contacts carried over are met again in the next tick)."""
        self.toy_contact[:] = (self._touching > 0) | (self._carried > 0)
        self.toy_bumps[:] = 0

    # ---------------------------------------------------------------- state
    def _records(self):
        """Every body's [x, y, vx, vy] in space coordinates, (N * n_agents + 1, stride) (a copy;
        the last row is the static body's)."""
        self._buf.clear()
        self._pb.get_space_bodies(self.space, self._state_fields, self._buf)
        return self._np.frombuffer(self._buf.float_buf(),
                                   dtype=self._np.float64).reshape(-1, self._stride).copy()

    def _write(self, rec) -> None:
        buf = self._pb.Buffer()
        buf.set_float_buf(self._np.ascontiguousarray(rec).tobytes())
        self._pb.set_space_bodies(self.space, self._state_fields, buf)

    def place(self, worlds, tiles, x, y, vx=0.0, vy=0.0, carried_contacts=None) -> None:
        """Put the bodies of `worlds` (K,) in `tiles` (K,) at room-local `x`, `y` (K, n_agents),
        moving at `vx`, `vy` (default at rest): new episodes, whose worlds' contacts of earlier
        episodes stop counting. `carried_contacts` (K,), for a rebuilt space: how many contacts
        each world's toy had open, so that meeting them again is no new bump."""
        np = self._np
        worlds = np.asarray(worlds, dtype=np.int64)
        if not len(worlds):
            return
        self.tile[worlds] = tiles
        rec = self._records()
        o = self.origins[tiles]
        rows = (worlds[:, None] * self.n_agents + np.arange(self.n_agents)).ravel()
        rec[rows, self._pos] = (x + o[:, :1]).ravel()
        rec[rows, self._pos + 1] = (y + o[:, 1:]).ravel()
        rec[rows, self._vel] = np.broadcast_to(vx, np.shape(x)).ravel()
        rec[rows, self._vel + 1] = np.broadcast_to(vy, np.shape(x)).ravel()
        self._write(rec)
        self._episode[worlds] += 1
        self._touching[worlds] = 0
        self.toy_contact[worlds] = False
        self.toy_bumps[worlds] = 0
        self._carried[worlds] = 0 if carried_contacts is None else carried_contacts

    @property
    def touching(self):
        """(N,) contacts of each world's toy open now (a copy)."""
        return self._touching.copy()

    def step(self, fx, fy, dt: float, substeps: int) -> None:
        """Advance `substeps` ticks of `dt`, every body pushed by its force (`fx`, `fy`: (N,
        n_agents)), held constant over the ticks (pymunk clears forces after each)."""
        pb = self._pb
        f = self._forces
        n = self.n_worlds * self.n_agents
        f[:n, 0], f[:n, 1] = fx.ravel(), fy.ravel()
        forces = pb.Buffer()
        forces.set_float_buf(f.tobytes())
        space = self.space
        for _ in range(substeps):
            pb.set_space_bodies(space, pb.BodyFields.FORCE, forces)
            space.step(dt)
        self._carried[:] = 0

    def read(self) -> tuple:
        """Room-local ``(x, y, vx, vy)`` arrays (N, n_agents). A disc that pushes more than
        ``PENETRATION`` into a wall is put back inside, as :meth:`World.read_into` does."""
        np = self._np
        N, A = self.n_worlds, self.n_agents
        rec = self._records()[:N * A]
        o = self.origins[self.tile]
        x = rec[:, self._pos].reshape(N, A) - o[:, :1]
        y = rec[:, self._pos + 1].reshape(N, A) - o[:, 1:]
        vx = rec[:, self._vel].reshape(N, A)
        vy = rec[:, self._vel + 1].reshape(N, A)
        lo = self.radii - PENETRATION
        out = ~((lo <= x) & (x <= self.width - lo) & (lo <= y) & (y <= self.height - lo))
        if out.any():
            if np.isnan(x[out]).any() or np.isnan(y[out]).any():
                raise FloatingPointError("physics produced a NaN position")
            for k, i in zip(*np.nonzero(out)):
                r = self.radii[i]
                cx, cy = min(max(x[k, i], r), self.width - r), min(max(y[k, i], r), self.height - r)
                if cx != x[k, i]:
                    vx[k, i] = 0.0
                if cy != y[k, i]:
                    vy[k, i] = 0.0
                body = self.bodies[k * A + i]
                body.position = (cx + o[k, 0], cy + o[k, 1])
                body.velocity = (vx[k, i], vy[k, i])
                self.space.reindex_shapes_for_body(body)
                x[k, i], y[k, i] = cx, cy
        return x, y, vx, vy
