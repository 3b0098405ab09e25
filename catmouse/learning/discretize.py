"""Discretize: one agent's observation -> one index of a table, for tabular methods.

``kinematic`` observations (the default) give an index built from three parts:

=================  ==================================================================  =========
part               bins                                                                count
=================  ==================================================================  =========
other agent        direction of the other agent (the toy for a cat, the nearest cat     sectors ×
                   for the toy) in ``sectors`` sectors centred on E, N, W, S (and the   (len(edges)+1)
                   diagonals), × distance bins split at ``distance_edges`` (m)
own velocity       velocity level −2…2 per axis (v / (v_max/2), rounded): the Game of  25
                   Cat and Mouse state
nearest obstacle   which of the 8 range sensors reads the shortest distance, when it   9
                   is under ``obstacle_near`` (m); "none near" otherwise
=================  ==================================================================  =========

index = ((other · 25) + velocity) · 9 + obstacle; ``n`` = sectors·(len(edges)+1)·25·9 (7200 by
default). ``playmeow`` observations give the other agent's direction and distance as above ×
the engagement indicator (2) × the other agent's speed (3 bins: < 0.05, < 1.0, ≥ 1.0 m/s) ×
the toy's nearness to an x and a y bound (4): 768 by default. With a window, the last frame is
used. The mapping is a pure function of the observation.
"""

from __future__ import annotations

import math

import numpy as np

from catmouse.core.observations import features
from catmouse.core.params import Params
from catmouse.core.rules import MAX_LEVEL

LEVELS = (2 * MAX_LEVEL + 1) ** 2
"""Velocity-level pairs of one agent."""
OBSTACLES = 8 + 1
"""Which range sensor is the nearest obstacle, or none near."""


class Discretize:
    def __init__(self, config, agent: str, sectors: int = 8, distance_edges: tuple = (0.4, 1.0, 2.0),
                 obstacle_near: float = 0.3, bound_near: float = 0.3):
        if agent not in config.agents:
            raise ValueError(f"Discretize: agent={agent!r} is not one of {config.agents}")
        if not isinstance(sectors, int) or isinstance(sectors, bool) or sectors < 1:
            raise ValueError(f"Discretize: sectors={sectors!r} must be an integer >= 1")
        edges = tuple(float(e) for e in distance_edges)
        if any(b <= a for a, b in zip(edges, edges[1:])) or any(e <= 0 for e in edges):
            raise ValueError(f"Discretize: distance_edges={distance_edges!r} must be positive and increasing")
        self.config = config
        self.agent = agent
        self.sectors = sectors
        self.edges = edges
        self.obstacle_near = float(obstacle_near)
        self.bound_near = float(bound_near)
        self._i = config.agents.index(agent)
        self._is_cat = self._i < config.n_cats
        self._mode = config.obs.mode
        names = features(Params.of(config), self._i)
        self._d = len(names)
        self._size = config.obs.window * self._d
        self._W, self._H = config.room.width, config.room.height
        self._diag = config.room.diagonal
        self._cat_vmax = config.cat_body.v_max
        self._other = self.sectors * (len(self.edges) + 1)
        self._shape = (self._size,)
        self._kin = self._mode == "kinematic"
        self._nb = len(self.edges) + 1
        self._sector_scale = self.sectors / (2 * math.pi)
        # where the features it reads sit in the observation (the env's feature table)
        cats = config.cats
        if self._kin:
            self._own = names.index("x")
            self._others = [names.index(f"{a}.x") for a in ((config.agents[-1],) if self._is_cat else cats)]
            self._rays = names.index("ray_E")
        elif self._is_cat:
            self._others = [names.index("toy_dx")]
        else:
            self._others = [names.index(f"{c}.dx") for c in cats]
        if not self._kin:
            self._bounds = names.index("bound_x")

    @property
    def n(self) -> int:
        """Number of table rows."""
        if self._mode == "kinematic":
            return self._other * LEVELS * OBSTACLES
        return self._other * 2 * 3 * 4

    def _relative(self, dx: float, dy: float) -> int:
        sector = int(math.floor(math.atan2(dy, dx) * self._sector_scale + 0.5)) % self.sectors
        d = math.hypot(dx, dy)
        b = 0
        for e in self.edges:
            if d >= e:
                b += 1
        return sector * self._nb + b

    def index(self, obs) -> int:
        """The table index of one observation of this agent."""
        a = obs if type(obs) is np.ndarray else np.asarray(obs)
        if a.shape != self._shape:
            raise ValueError(f"Discretize({self.agent}): observation of shape {a.shape}, expected "
                             f"{self._shape}")
        v = a.tolist() if self._size == self._d else a[self._size - self._d:].tolist()
        if self._kin:
            return self._kinematic(v)
        return self._playmeow(v)

    __call__ = index

    def _kinematic(self, v: list) -> int:
        W2, H2 = self._W / 2, self._H / 2
        i = self._own
        x, y = v[i], v[i + 1]
        lx = min(max(int(round(2 * v[i + 2])), -2), 2) + 2
        ly = min(max(int(round(2 * v[i + 3])), -2), 2) + 2
        best = math.inf
        for j in self._others:  # the toy, for a cat; the nearest cat, for the toy
            ex, ey = (v[j] - x) * W2, (v[j + 1] - y) * H2
            if ex * ex + ey * ey < best:
                best, dx, dy = ex * ex + ey * ey, ex, ey
        rays = v[self._rays:self._rays + 8]
        r = min(rays)
        obstacle = rays.index(r) if (r + 1) * 0.5 * self._diag < self.obstacle_near else 8
        return (self._relative(dx, dy) * LEVELS + lx * 5 + ly) * OBSTACLES + obstacle

    def _playmeow(self, v: list) -> int:
        W, H = self._W, self._H
        best = math.inf
        for j in self._others:  # from the cat to the toy, for a cat; from the toy to the nearest cat
            ex, ey = v[j] * W, v[j + 1] * H
            if ex * ex + ey * ey < best:
                best, dx, dy, vx, vy, eng = ex * ex + ey * ey, ex, ey, v[j + 2], v[j + 3], v[j + 4]
        bx, by = v[self._bounds], v[self._bounds + 1]
        speed = math.hypot(vx, vy) * self._cat_vmax
        sp = 0 if speed < 0.05 else (1 if speed < 1.0 else 2)
        # bounds are scaled 4 d / W - 1: nearness when d < bound_near
        near_x = (bx + 1) * W / 4 < self.bound_near
        near_y = (by + 1) * H / 4 < self.bound_near
        return ((self._relative(dx, dy) * 2 + (eng > 0.5)) * 3 + sp) * 4 + near_x * 2 + near_y
