"""The scripted cats on numpy arrays: one call acts for N worlds at once (for a batched env).

Each class here is the array form of the single-world cat of the same name in
:mod:`catmouse.behaviours.cats` — the same parameters (:class:`BatchStalkingCat` takes
:class:`~catmouse.behaviours.stalking.StalkingParams`), the same phases and the same rules, written
out with numpy's element-wise operations and ``np.where`` masks (no Python loop over worlds; the
loops left run over the four slab directions of a shape, the steps of a prediction, or the 25
velocity levels)::

    cat = BatchStalkingCat(config, n_worlds, layouts)   # layouts: tuple of layouts (tuples of Box/Circle)
    cat.reset(mask, rng)                                # (N,) bool: the worlds that start an episode
    actions = cat.act(st, rng)                          # st: the batched state
                                                        # (catmouse.envs.batched.BatchState)
    cat.interest                                        # (N,) float64, 0..1

``st`` has the attributes of :class:`catmouse.core.state.WorldState` as arrays over worlds (``x, y, vx,
vy, level_x, level_y``: (N, n+1); ``heading, tiredness, since_engaged, interest, engaged``: (N, n);
``step``: (N,)), room-local metres, and ``layout`` (N,): each world's index into ``layouts``.
Actions: (N,) int64 in 0..8 in discrete mode, (N, 2) float32 in [-1, 1] in continuous mode, made by
:func:`velocity_to_action` (the array form of :func:`catmouse.behaviours.base.velocity_to_action`;
a test checks they agree element by element). Only one cat (``cat_0``) is supported.

Where the batched cats differ from the single ones, and why:

* **Random numbers.** Every draw comes from the ``rng`` passed to ``reset``/``act``, on arrays
  (PlayMeow's cat draws a fixed block per world and step; the stalker draws the pounce errors of
  the worlds that launch), so the stream differs from the single cats', which draw scalars in
  branch order. The rules are the same; a seed gives the same actions for a batched cat again.
* **Path planning** (the one deliberate change). The single cats plan on a 5 cm occupancy grid with
  a Dijkstra search per goal (:class:`catmouse.behaviours.control.Planner`), too costly per world
  and step; the batched cats plan on a visibility graph over the corners of the furniture
  (:class:`catmouse.behaviours.planner.BatchPlanner`; its module says how). Where the straight line
  is clear both planners head for the goal itself, so there the batched cats match the single ones
  (tests check it); elsewhere the routes may differ, both going around the furniture.
* **A cat per world.** :class:`BatchStalkingCat` takes one :class:`StalkingParams` for every
  world or a sequence of ``n_worlds`` of them (then every field is an (N,) array, ``params`` a
  view of them; ``predict_horizon`` must be the same in all); with one, the arrays are scalars
  and the cat is exactly the one-parameter-set cat it always was.
* **Habituation** (:class:`~catmouse.behaviours.stalking.Habituation`, per toy or per motion
  motif) is batched with the same equations: ``habit`` (N, 1) or (N, 7) holds every world's
  levels, a world's sessions are its episodes, ``rest_s`` the rest between two of them.
  :class:`BatchPopulationCat` plays days of sessions, a cat of the population per world.
* Floats: numpy's ``hypot`` and ``arctan2`` may differ from ``math``'s in the last bit, so interest
  and velocities agree with the single cats to float rounding, decisions away from their thresholds.
"""

from __future__ import annotations

import functools
import math
from dataclasses import fields

import numpy as np

from catmouse.behaviours.external import BatchExternalPolicy
from catmouse.behaviours.planner import BatchPlanner, OccupancyGrids, Sight, _layouts
from catmouse.behaviours.population import check_day, get_population
from catmouse.behaviours.stalking import (MOTIF_SPEEDS, MOTIF_TURN, MOTIFS, WOBBLE_TAU, Habituation,
                                          StalkingParams)
from catmouse.core import rules
from catmouse.core.config import EnvConfig
from catmouse.data.processing import Track, feature_matrix

__all__ = ["velocity_to_action", "Sight", "OccupancyGrids", "BatchPlanner", "BatchChaserCat",
           "BatchStalkingCat", "BatchPlayMeowCat", "BatchPopulationCat", "BATCHED_CATS", "PHASES",
           "motifs_of", "rebound"]

# --------------------------------------------------------------------------- actions
_LEVELS = np.array([(lx, ly) for ly in range(-rules.MAX_LEVEL, rules.MAX_LEVEL + 1)
                    for lx in range(-rules.MAX_LEVEL, rules.MAX_LEVEL + 1)], dtype=np.int64)
"""(25, 2): every velocity level, in the order the scalar choice scans them."""
_WIDTH = 2 * rules.MAX_LEVEL + 1


@functools.lru_cache(maxsize=64)
def _level_targets(v_max: float) -> np.ndarray:
    """(25, 2): the commanded velocity of each level of `_LEVELS`, by the scalar rule itself (made
    once per v_max: 25 scalar calls cost more than the rest of a step's choice; read-only)."""
    t = np.array([rules.target_velocity_discrete(int(lx), int(ly), v_max) for lx, ly in _LEVELS])
    t.flags.writeable = False
    return t


def velocity_to_action(discrete: bool, v_max: float, level_x, level_y, vx, vy, residual):
    """:func:`catmouse.behaviours.base.velocity_to_action` for arrays of worlds.

    `level_x`, `level_y`: (N,) int velocity levels; `vx`, `vy`: (N,) desired velocities (m/s);
    `residual`: ``(rx, ry)``, two (N,) arrays, the error the earlier steps left. Returns
    ``(action, (level_x, level_y), (rx, ry))``: action (N,) int64 in discrete mode, (N, 2) float32
    in continuous mode (levels and residual then come back unchanged).
    """
    vx = np.asarray(vx, dtype=np.float64)
    vy = np.asarray(vy, dtype=np.float64)
    if not (np.isfinite(vx).all() and np.isfinite(vy).all()):
        raise ValueError("velocity_to_action: a desired velocity is not finite")
    rx, ry = residual
    if not discrete:
        ax, ay = vx / v_max, vy / v_max
        n = np.hypot(ax, ay)
        s = np.where(n > 1.0, n, 1.0)
        a = np.stack([ax / s, ay / s], axis=-1).astype(np.float32)
        np.clip(a, -1.0, 1.0, out=a)
        return a, (level_x, level_y), (rx, ry)
    zero = (vx == 0.0) & (vy == 0.0)
    wx = vx + np.where(zero, 0.0, rx)
    wy = vy + np.where(zero, 0.0, ry)
    t = _level_targets(v_max)
    ex, ey = t[:, 0] - wx[:, None], t[:, 1] - wy[:, None]
    d = ex * ex + ey * ey                                   # (N, 25)
    best = np.argmin(d, axis=1)
    # The scalar scan keeps the first level unless a later one is nearer by more than 1e-12: the
    # same as argmin unless two levels are within 1e-12 of the least; scan those rows as it does.
    amb = np.nonzero(np.count_nonzero(d <= d.min(axis=1, keepdims=True) + 1e-12, axis=1) > 1)[0]
    if amb.size:
        sub = d[amb]
        b = np.zeros(amb.size, dtype=np.int64)
        bd = np.full(amb.size, np.inf)
        for k in range(sub.shape[1]):
            better = sub[:, k] < bd - 1e-12
            b = np.where(better, k, b)
            bd = np.where(better, sub[:, k], bd)
        best[amb] = b
    lx, ly = np.asarray(level_x, dtype=np.int64), np.asarray(level_y, dtype=np.int64)
    dx = np.sign(_LEVELS[best, 0] - lx)
    dy = np.sign(_LEVELS[best, 1] - ly)
    nx, ny = lx + dx, ly + dy
    tn = t[(ny + rules.MAX_LEVEL) * _WIDTH + (nx + rules.MAX_LEVEL)]
    h = v_max / rules.MAX_LEVEL
    rx = np.minimum(np.maximum(wx - tn[:, 0], -h), h)
    ry = np.minimum(np.maximum(wy - tn[:, 1], -h), h)
    return (dx + 1) + 3 * (dy + 1), (nx, ny), (rx, ry)


# --------------------------------------------------------------------------- cats
PHASES = ("watch", "stalk", "crouch", "sprint", "pounce", "recover", "leave")
"""The stalker's phases: ``BatchStalkingCat.phase`` holds indices into this tuple."""
WATCH, STALK, CROUCH, SPRINT, POUNCE, RECOVER, LEAVE = range(len(PHASES))


class _BatchCat:
    """What every batched cat shares: checks, the worlds' residuals, actions from velocities."""

    def __init__(self, config: EnvConfig, n_worlds: int, layouts: tuple, agent: str = "cat_0"):
        name = type(self).__name__
        if not isinstance(config, EnvConfig):
            raise ValueError(f"{name}: config={config!r} must be the env's EnvConfig")
        if config.n_cats != 1:
            raise ValueError(f"{name}: EnvConfig.n_cats={config.n_cats}: the batched cats "
                             "support one cat only")
        if agent != "cat_0":
            raise ValueError(f"{name}: agent={agent!r}: the batched cats act for 'cat_0' only")
        if isinstance(n_worlds, bool) or not isinstance(n_worlds, (int, np.integer)) or n_worlds < 1:
            raise ValueError(f"{name}: n_worlds={n_worlds!r} must be a positive integer")
        self.config = config
        self.agent = agent
        self.n_worlds = int(n_worlds)
        self.layouts = _layouts(layouts)
        self.index, self.toy_index = 0, config.n_cats
        self.width, self.height = config.room.width, config.room.height
        self.radius = config.cat_body.radius
        self.v_max = config.cat_body.v_max
        self.dt = config.dt
        self.discrete = config.action_mode == "discrete"
        N = self.n_worlds
        self.interest = np.ones(N)
        self._residual = (np.zeros(N), np.zeros(N))
        self._started = np.zeros(N, dtype=bool)

    # ------------------------------------------------------------------ protocol
    def _checked_mask(self, mask, rng) -> np.ndarray:
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"{type(self).__name__}.reset(rng={rng!r}): rng must be a numpy Generator")
        mask = np.asarray(mask)
        if mask.shape != (self.n_worlds,) or mask.dtype != bool:
            raise ValueError(f"{type(self).__name__}.reset: mask must be a ({self.n_worlds},) bool array, "
                             f"got {mask.dtype} {mask.shape}")
        return mask

    def reset(self, mask, rng: np.random.Generator) -> None:
        """Start a new episode in the worlds where `mask` (N,) is True."""
        mask = self._checked_mask(mask, rng)
        self._started |= mask
        for r in self._residual:
            r[mask] = 0.0
        self.interest[mask] = 1.0  # the cats without an interest model stay at 1
        self._reset(mask)

    def act(self, st, rng: np.random.Generator) -> np.ndarray:
        """The action of every world for the batched state `st` (and ``interest`` updated)."""
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"{type(self).__name__}.act(rng={rng!r}): rng must be a numpy Generator")
        if not self._started.all():
            raise ValueError(f"{type(self).__name__}: call reset(mask, rng) for every world before act()")
        n = self.config.n_cats + 1
        if np.shape(st.x) != (self.n_worlds, n):
            raise ValueError(f"{type(self).__name__}.act: st.x has shape {np.shape(st.x)}, expected "
                             f"({self.n_worlds}, {n})")
        vx, vy = self.desired_velocity(st, rng)
        i = self.index
        action, _, self._residual = velocity_to_action(self.discrete, self.v_max, st.level_x[:, i],
                                                       st.level_y[:, i], vx, vy, self._residual)
        return action

    def desired_velocity(self, st, rng) -> tuple:
        raise NotImplementedError

    def _reset(self, mask) -> None:
        pass


class _PlanningCat(_BatchCat):
    def __init__(self, config, n_worlds, layouts, agent="cat_0"):
        super().__init__(config, n_worlds, layouts, agent)
        self.planner = BatchPlanner(self.layouts, self.width, self.height, self.radius)

    def head_for(self, layout, x, y, gx, gy, speed, arrive):
        """:meth:`catmouse.behaviours.base._Cat.head_for` for arrays: velocities toward the goals
        around the furniture at `speed`, slowing to stop on the goal where `arrive`."""
        gx, gy = self.planner.free_goal(layout, gx, gy)
        wx, wy = self.planner.waypoint(layout, x, y, gx, gy)
        dx, dy = wx - x, wy - y
        d = np.hypot(dx, dy)
        speed = np.where(arrive, np.minimum(speed, np.hypot(gx - x, gy - y) / self.dt), speed)
        moving = d >= 1e-9
        d = np.where(moving, d, 1.0)
        return np.where(moving, speed * dx / d, 0.0), np.where(moving, speed * dy / d, 0.0)


class BatchChaserCat(_PlanningCat):
    """:class:`catmouse.behaviours.cats.ChaserCat` on arrays: runs at `speed` (default v_max)
    toward where the toy will be in `lead` s, around the furniture. Interest stays 1."""

    def __init__(self, config, n_worlds, layouts, agent="cat_0", speed=None, lead=0.1):
        super().__init__(config, n_worlds, layouts, agent)
        self.speed = self.v_max if speed is None else float(speed)
        if not (math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"BatchChaserCat.speed={speed!r}: must be a positive number")
        self.lead = float(lead)
        if not (math.isfinite(self.lead) and self.lead >= 0):
            raise ValueError(f"BatchChaserCat.lead={lead!r}: must be a non-negative number of seconds")

    def desired_velocity(self, st, rng):
        t, i = self.toy_index, self.index
        gx = np.minimum(np.maximum(st.x[:, t] + self.lead * st.vx[:, t], 0.0), self.width)
        gy = np.minimum(np.maximum(st.y[:, t] + self.lead * st.vy[:, t], 0.0), self.height)
        return self.head_for(np.asarray(st.layout), st.x[:, i], st.y[:, i], gx, gy, self.speed, True)


class BatchPlayMeowCat(_BatchCat):
    """:class:`catmouse.behaviours.cats.PlayMeowCat` (PlayMeow's simulated cat) on arrays: the
    same interest rule, steering, wandering and impulses; each step draws one block of uniforms
    and normals per world from the `rng` given to :meth:`act`. ``engaged`` is the simulator's test."""

    def __init__(self, config, n_worlds, layouts, agent="cat_0", speed_range=(0.1, 0.8), step_seconds=0.2,
                 engagement_threshold=0.3):
        super().__init__(config, n_worlds, layouts, agent)
        lo, hi = (float(v) for v in speed_range)
        if not (0 <= lo <= hi and math.isfinite(hi)):
            raise ValueError(f"BatchPlayMeowCat.speed_range={speed_range!r}: must be (min, max) with 0 "
                             "<= min <= max")
        step_seconds = float(step_seconds)
        if not (math.isfinite(step_seconds) and step_seconds > 0):
            raise ValueError(f"BatchPlayMeowCat.step_seconds={step_seconds!r}: must be a positive "
                             "number of seconds")
        self.step_seconds = step_seconds
        self.speed_range = (lo / step_seconds, hi / step_seconds)
        self.engagement_threshold = float(engagement_threshold)
        N = self.n_worlds
        self.engaged = np.zeros(N, dtype=bool)
        self._vx, self._vy = np.zeros(N), np.zeros(N)

    def _reset(self, mask):
        self.engaged[mask] = False
        self._vx[mask] = 0.0
        self._vy[mask] = 0.0

    def desired_velocity(self, st, rng):
        i, t = self.index, self.toy_index
        N, r, W, H = self.n_worlds, self.radius, self.width, self.height
        x, y = st.x[:, i], st.y[:, i]
        dx, dy = st.x[:, t] - x, st.y[:, t] - y
        dist = np.hypot(dx, dy)
        self.engaged = (dist < self.engagement_threshold) & (self.interest > 0.3)
        self.interest = np.where(self.engaged, np.minimum(1.0, self.interest + 0.05),
                                 np.maximum(0.0, self.interest - 0.01))
        interest = self.interest
        pos = dist > 0
        ux, uy = (np.where(pos, dx / np.where(pos, dist, 1.0), 0.0),
                  np.where(pos, dy / np.where(pos, dist, 1.0), 0.0))
        m = 0.25 + r
        near_x = (x < m) | (x > W - m)
        near_y = (y < m) | (y > H - m)
        near, corner = near_x | near_y, near_x & near_y
        lo, hi = self.speed_range
        u = rng.random((N, 8))
        z = rng.standard_normal((N, 5))
        vx, vy = self._vx, self._vy
        chase = (interest > 0.3) & (dist < 1.5)
        # caught: off in a random direction
        a = 2 * math.pi * u[:, 0]
        s = lo + (hi - lo) * u[:, 1]
        caught_vx, caught_vy = np.cos(a) * s, np.sin(a) * s
        # steer at the dot, with noise, off the walls
        rx = (np.where(x - r < 0.25, 1.0 - (x - r) / 0.25, 0.0)
              - np.where(W - x - r < 0.25, 1.0 - (W - x - r) / 0.25, 0.0))
        ry = (np.where(y - r < 0.25, 1.0 - (y - r) / 0.25, 0.0)
              - np.where(H - y - r < 0.25, 1.0 - (H - y - r) / 0.25, 0.0))
        rf = np.where(interest > 0.7, 0.7 + 0.3 * u[:, 2], 0.3 + 0.4 * u[:, 2])
        wr = np.where(corner, 1.5, np.where(near, 1.0, 0.0))
        wd = np.where(corner, 0.5, np.where(near, 0.7, rf))
        wn = np.where(corner, 0.5, np.where(near, 0.3, 1 - rf))
        rn = np.hypot(rx, ry)
        rs = np.where(rn > 0, rn, 1.0)
        ddx = ux * wd + 0.3 * z[:, 0] * wn + rx / rs * wr
        ddy = uy * wd + 0.3 * z[:, 1] * wn + ry / rs * wr
        dn = np.hypot(ddx, ddy)
        dn = np.where(dn > 0, dn, 1.0)
        s = (lo + (hi - lo) * u[:, 3]) * interest * np.where(corner, 0.7, np.where(near, 0.8, 1.0))
        steer_vx, steer_vy = ddx / dn * s, ddy / dn * s
        # wander: now and then a slow move (toward the centre near a wall), else slow down
        move = u[:, 4] < 0.1
        a = np.where(near, np.arctan2(H / 2 - y, W / 2 - x) + (math.pi / 4) * z[:, 2], 2 * math.pi * u[:, 5])
        s = lo * u[:, 6]
        wander_vx = np.where(move, np.cos(a) * s, vx * 0.9)
        wander_vy = np.where(move, np.sin(a) * s, vy * 0.9)
        caught = dist < 0.1
        vx = np.where(chase, np.where(caught, caught_vx, steer_vx), wander_vx)
        vy = np.where(chase, np.where(caught, caught_vy, steer_vy), wander_vy)
        kick = (u[:, 7] < 0.01) & ~near
        vx = np.where(kick, vx + 0.5 * z[:, 3] / self.step_seconds, vx)
        vy = np.where(kick, vy + 0.5 * z[:, 4] / self.step_seconds, vy)
        n = np.hypot(vx, vy)
        cap = n > self.v_max
        n = np.where(cap, n, 1.0)
        vx, vy = np.where(cap, vx * self.v_max / n, vx), np.where(cap, vy * self.v_max / n, vy)
        self._vx, self._vy = vx, vy
        return vx, vy


_SCALAR_FIELDS = tuple(f.name for f in fields(StalkingParams) if f.name != "prey_speed")
"""The rows of a per-world parameter table (``prey_speed`` adds two: its min and max)."""


def param_table(params) -> np.ndarray:
    """(F, N) float64: each field of the N :class:`StalkingParams` a row (the :data:`_SCALAR_FIELDS`,
    then ``prey_speed``'s min and max)."""
    rows = [[getattr(q, name) for q in params] for name in _SCALAR_FIELDS]
    rows += [[q.prey_speed[0] for q in params], [q.prey_speed[1] for q in params]]
    return np.array(rows, dtype=np.float64)


class WorldParams:
    """The fields of :class:`StalkingParams`, each an (N,) array (views of the rows of a
    :func:`param_table`); ``prey_speed`` a pair of arrays."""

    def __init__(self, table: np.ndarray):
        for j, name in enumerate(_SCALAR_FIELDS):
            setattr(self, name, table[j])
        self.prey_speed = (table[-2], table[-1])


def motifs_of(speed, turn_rate, still_below) -> np.ndarray:
    """:func:`catmouse.behaviours.stalking.motif_of` for arrays: (N,) int64 indices in :data:`MOTIFS`."""
    k = np.where(speed < MOTIF_SPEEDS[0], 1, np.where(speed < MOTIF_SPEEDS[1], 3, 5))
    k = k + (np.abs(turn_rate) >= MOTIF_TURN)
    return np.where(speed < still_below, 0, k).astype(np.int64)


def rebound(hab: np.ndarray, seconds: float) -> np.ndarray:
    """:meth:`Habituation.rebound` of a rest of `seconds` for every world: `hab` (6, N), the rows of
    ``Habituation.PARAMS`` (rate, boredom, short, tau_short, tau_fade, tau_long)."""
    _, _, short, tau_short, tau_fade, tau_long = hab
    r = short * (1 - np.exp(-seconds / tau_short)) * np.exp(-seconds / tau_fade)
    return np.minimum(1.0, r + (1 - np.exp(-seconds / tau_long)))


class BatchStalkingCat(_PlanningCat):
    """:class:`catmouse.behaviours.stalking.StalkingCat` on arrays: the same phases (``phase``, (N,)
    indices into :data:`PHASES`), perception (``reaction_time`` late, only while no furniture
    stands between cat and toy), interest rules and both predictors of predictability, for every
    world at once. Per-world histories live in ring buffers indexed by the act count (all worlds
    step together; a world's entries older than its reset are masked by its step count).

    Args:
        params: a :class:`StalkingParams` for every world, or a sequence of ``n_worlds`` of them (a
            cat per world; or its fields as keyword arguments).
        habituation: None, a :class:`~catmouse.behaviours.stalking.Habituation` (its parameters and
            ``per_motif`` for every world, each world starting from its levels for its toy), or a
            sequence of ``n_worlds`` of them (the same ``per_motif`` in all).
        rest_s: seconds of rest between two sessions (episodes) of a world: each reset but a
            world's first multiplies its levels by ``1 − rebound(rest_s)`` (0: back to back).

    ``pounces`` counts pounces this episode; with habituation, ``habit`` (N, 1 or 7) holds the
    levels (per motif: in :data:`MOTIFS` order) and ``motif`` (N,) the toy's motif at the last step.
    """

    def __init__(self, config, n_worlds, layouts, agent="cat_0", params: StalkingParams | None = None,
                 habituation=None, rest_s: float = 0.0, **param_fields):
        super().__init__(config, n_worlds, layouts, agent)
        N = self.n_worlds
        if params is None:
            known = {f.name for f in fields(StalkingParams)}
            for k in param_fields:
                if k not in known:
                    raise ValueError(f"BatchStalkingCat: {k}={param_fields[k]!r} is not a "
                                     "StalkingParams field")
            params = StalkingParams(**param_fields)
        elif param_fields:
            raise ValueError("BatchStalkingCat: give either params or its fields, not both")
        self._ptable = None
        if isinstance(params, (list, tuple)):
            if len(params) != N or not all(isinstance(q, StalkingParams) for q in params):
                raise ValueError(f"BatchStalkingCat.params: a sequence must hold {N} StalkingParams (one a "
                                 f"world), got {len(params)} items")
            self._params = params[0]
            self._ptable = param_table(params)
        elif not isinstance(params, StalkingParams):
            raise ValueError(f"BatchStalkingCat.params={params!r}: must be a StalkingParams or a sequence "
                             "of them")
        else:
            self._params = params
        self.sight = Sight(self.layouts)
        dt = self.dt
        self.horizon_steps = max(1, int(round(self._params.predict_horizon / dt)))
        self._half_window = max(1, int(round(0.5 / dt)))
        self._path_len = int(round(15.0 / dt))
        self._derive()
        self._hist_len = int(np.max(self._hist_lens))
        self.rest_s = float(rest_s)
        if not (math.isfinite(self.rest_s) and self.rest_s >= 0):
            raise ValueError(f"BatchStalkingCat.rest_s={rest_s!r}: must be a non-negative number of seconds")
        self._set_habituation(habituation)
        p = self.params
        self.interest = np.full(N, p.initial_interest, dtype=np.float64)
        self.phase = np.full(N, STALK, dtype=np.int64)
        self.predictable = np.zeros(N, dtype=bool)
        self.pounces = np.zeros(N, dtype=np.int64)
        self.turn_rate = np.zeros(N)                  # rad/s: how fast the toy's heading turned
        self._timer = np.zeros(N)
        self._sprint_for = np.zeros(N)
        self._seen = np.zeros((N, 4))
        self._has_seen = np.zeros(N, dtype=bool)
        self._since_moved = np.full(N, np.inf)
        self._still_for = np.zeros(N)
        self._aim = np.zeros((N, 2))
        self._wobble = np.zeros(N)                    # rad: an erratic cat's heading wobble
        self._step = np.zeros(N, dtype=np.int64)      # acts since each world's reset
        self._err = np.full((N, 2), np.nan)           # smoothed errors of the two predictors
        self._hist = np.zeros((self._hist_len, N, 4))  # the toy's recent states (reaction delay)
        # the toy's path over 15 s (predictability): per act its position, the chord over the last
        # half-window and 0.7 x the chord's length, written twice (slots s and s + P) so that the
        # last P acts in time order are one view, self._path[:, s:s + P]
        self._path = np.zeros((5, 2 * self._path_len, N))
        self._preds = np.full((self.horizon_steps, N, 2, 2), np.nan)  # predictions falling due
        self._clock = 0                               # acts so far, all worlds: the rings' slot
        self._scratch = {}                            # reused work arrays (a dict: no episode state)

    @property
    def params(self):
        """The :class:`StalkingParams` of every world, or (a cat per world) a :class:`WorldParams`
        of (N,) arrays."""
        return self._params if self._ptable is None else WorldParams(self._ptable)

    def _derive(self) -> None:
        """What follows from the parameters: sprint speed, reaction delay (steps) and its ring's length."""
        p = self.params
        if self._ptable is None:
            self.sprint_speed = min(p.sprint_speed, self.v_max)
            self.delay_steps = int(round(p.reaction_time / self.dt))
            self._hist_lens = max(self.delay_steps + 1, 2)
            return
        if np.any(np.rint(p.predict_horizon / self.dt) != self.horizon_steps):
            horizons = sorted(set(p.predict_horizon.tolist()))
            raise ValueError(f"BatchStalkingCat.params: predict_horizon={horizons}: must be the same in "
                             "every world")
        self.sprint_speed = np.minimum(p.sprint_speed, self.v_max)
        self.delay_steps = np.rint(p.reaction_time / self.dt).astype(np.int64)
        self._hist_lens = np.maximum(self.delay_steps + 1, 2)

    def _set_habituation(self, habituation) -> None:
        N = self.n_worlds
        self._hab = None
        if habituation is None:
            return
        habs = list(habituation) if isinstance(habituation, (list, tuple)) else [habituation] * N
        if len(habs) != N or not all(isinstance(h, Habituation) for h in habs):
            raise ValueError(f"BatchStalkingCat.habituation={habituation!r}: must be a Habituation or a "
                             f"sequence of {N} of them")
        if len({h.per_motif for h in habs}) != 1:
            raise ValueError("BatchStalkingCat.habituation: per_motif must be the same in every world")
        self.per_motif = habs[0].per_motif
        self._hab = np.array([[getattr(h, k) for h in habs] for k in Habituation.PARAMS], dtype=np.float64)
        K = len(MOTIFS) if self.per_motif else 1
        self.habit = np.array([[h.levels.get(h._key(k), 0.0) for k in range(K)] for h in habs],
                              dtype=np.float64)
        self.motif = np.zeros(N, dtype=np.int64)
        self._played = np.zeros(N, dtype=bool)        # a world has had a session (the next one rests first)

    @property
    def appetite(self) -> np.ndarray:
        """(N,) ``1 − H`` (per motif: ``1 − max(H)``), what a session starts from; 1 without
        habituation."""
        if self._hab is None:
            return np.ones(self.n_worlds)
        return 1.0 - self.habit.max(axis=1)

    @property
    def phase_names(self) -> list:
        return [PHASES[k] for k in self.phase]

    def _reset(self, mask):
        p = self.params
        init = p.initial_interest if self._ptable is None else p.initial_interest[mask]
        if self._hab is not None:  # the rest since the world's last session, then its appetite
            rest = mask & self._played
            if rest.any():
                self.habit[rest] *= (1.0 - rebound(self._hab[:, rest], self.rest_s))[:, None]
            self._played[mask] = True
            app = self.appetite[mask]
            init = np.where(app < 1, np.minimum(init, 0.2 + (init - 0.2) * app), init)
            self.motif[mask] = 0
        self.interest[mask] = init
        self.phase[mask] = STALK
        self.predictable[mask] = False
        self.pounces[mask] = 0
        self.turn_rate[mask] = 0.0
        for a in (self._timer, self._sprint_for, self._still_for, self._wobble):
            a[mask] = 0.0
        self._since_moved[mask] = np.inf
        self._has_seen[mask] = False
        self._step[mask] = 0
        self._err[mask] = np.nan

    # ------------------------------------------------------------------ perception
    def _perceive(self, layout, cx, cy, toy, rng):
        """The toy as the cat sees it (reaction_time late, off by perception_noise); returns
        whether it is in sight."""
        M, g = self._hist_len, self._clock
        self._hist[g % M] = toy
        count = np.minimum(self._step + 1, self._hist_lens)
        lag = np.where(count > self.delay_steps, count - 1, 0)
        seen = self._hist[(g - lag) % M, np.arange(self.n_worlds)]
        vis = self.sight.visible(layout, cx, cy, seen[:, 0], seen[:, 1])
        first = ~vis & ~self._has_seen
        noise = self.params.perception_noise
        if np.any(noise > 0):
            z = rng.standard_normal((self.n_worlds, 2))
            noisy = seen.copy()
            noisy[:, 0] += noise * z[:, 0]
            noisy[:, 1] += noise * z[:, 1]
            self._seen = np.where(vis[:, None], noisy, self._seen)
        else:
            self._seen = np.where(vis[:, None], seen, self._seen)
        self._seen[first] = np.column_stack([seen[first, :2], np.zeros((int(first.sum()), 2))])
        self._has_seen[:] = True
        return vis

    def _prediction_error(self, x, y):
        """The smoothed error (m) of the better predictor, NaN until one has fallen due."""
        h, m, P = self.horizon_steps, self._half_window, self._path_len
        k, g = self._step, self._clock
        a = min(1.0, self.dt / 2.0)
        made = lambda s: np.minimum(s, P) >= 2 * m  # noqa: E731  (a prediction is made at step s)
        due = (k >= h) & made(k - h)
        pr = self._preds[g % h]                                    # made h acts ago: (N, 2, 2)
        e = np.where(np.isnan(pr[..., 0]), 1.0, np.hypot(x[:, None] - pr[..., 0], y[:, None] - pr[..., 1]))
        old = self._err
        self._err = np.where(due[:, None], np.where(np.isnan(old), e, (1 - a) * old + a * e), old)
        # new predictions, where the path is long enough
        n_path = np.minimum(k, P)
        chrono = self._path[:, g % P:g % P + P]              # (5, P, N): the last P acts, oldest first
        x0, y0 = chrono[0, P - 2 * m], chrono[1, P - 2 * m]
        x1, y1 = chrono[0, P - m], chrono[1, P - m]
        h1, h2 = np.arctan2(y1 - y0, x1 - x0), np.arctan2(y - y1, x - x1)
        cvx, cvy = x - x1, y - y1                             # the last half-window's chord
        cn = np.hypot(cvx, cvy)
        v = cn / m
        w = np.arctan2(np.sin(h2 - h1), np.cos(h2 - h1)) / m
        with np.errstate(invalid="ignore"):
            self.turn_rate = np.where(made(k), w / self.dt, 0.0)
        # h steps at constant speed and turn rate, the sums in the single cat's order (one step at a
        # time, as a cumulative sum would add them; the cosines and sines of all h headings at once)
        hh = np.empty((h, self.n_worlds))
        hh[0] = h2 + w * m / 2 + w
        for j in range(1, h):
            np.add(hh[j - 1], w, out=hh[j])
        ux, uy = np.cos(hh), np.sin(hh)
        ux *= v
        uy *= v
        px, py = x + ux[0], y + uy[0]
        for j in range(1, h):
            px += ux[j]
            py += uy[j]
        preds = np.full((self.n_worlds, 2, 2), np.nan)
        ok = made(k)
        preds[ok, 0, 0], preds[ok, 0, 1] = px[ok], py[ok]
        # the repeated route: the nearest earlier point heading the same way (first in time order),
        # a hit when within 0.1 m: d2 on every candidate, the rest on those within 0.1 m only
        route = ok & (n_path - h - 5 > h + m) & (cn > 0)
        if route.any():
            end = P - h - 5                                   # the single cat's `old`, in the window
            n = end - m
            if self._scratch.get("route", np.empty(0)).shape != (2, n, self.n_worlds):
                self._scratch["route"] = np.empty((2, n, self.n_worlds))
                self._scratch["near"] = np.empty((n, self.n_worlds), dtype=bool)
            d2, a = self._scratch["route"]                    # (candidates, N) scratch, no allocations
            near = self._scratch["near"]
            np.subtract(chrono[0, m:end], x, out=d2)          # d2 = ex * ex + ey * ey, as the single cat
            np.multiply(d2, d2, out=d2)
            np.subtract(chrono[1, m:end], y, out=a)
            np.multiply(a, a, out=a)
            np.add(d2, a, out=d2)
            np.less(d2, 0.1 ** 2, out=near)
            # (time, world) pairs, time-major (flatnonzero: many times faster than a 2-d nonzero)
            r, c = np.divmod(np.flatnonzero(near), self.n_worlds)
            # in a routed world, not from before its episode, and heading the same way
            keep = route[c] & (r >= P - n_path[c])
            r, c = r[keep], c[keep]
            t = m + r
            same = ~(chrono[2, t, c] * cvx[c] + chrono[3, t, c] * cvy[c] <= chrono[4, t, c] * cn[c])
            r, c = r[same], c[same]
            if r.size:
                # per world the least d2, the first in time among equals: sorted by world, d2, time
                order = np.lexsort((r, d2[r, c], c))
                r, c = r[order], c[order]
                first = np.concatenate([[True], c[1:] != c[:-1]])
                cols, cj = c[first], m + r[first]             # the single cat's j (after its += m)
                preds[cols, 1, 0] = x[cols] + chrono[0, cj + h, cols] - chrono[0, cj, cols]
                preds[cols, 1, 1] = y[cols] + chrono[1, cj + h, cols] - chrono[1, cj, cols]
        self._preds[g % h] = preds
        # append: the position, its chord over the last half-window and 0.7 x the chord's length
        sample = np.stack([x, y, cvx, cvy, 0.7 * cn])
        self._path[:, g % P] = sample
        self._path[:, g % P + P] = sample
        return np.fmin(self._err[:, 0], self._err[:, 1])

    def _update_interest(self, layout, cx, cy, x, y, vx, vy, vis, engaged):
        p, dt = self.params, self.dt
        speed = np.hypot(vx, vy)
        err = self._prediction_error(x, y)
        with np.errstate(invalid="ignore"):
            self.predictable = err < p.predict_tolerance            # NaN (no error yet): False
        dx, dy = x - cx, y - cy
        d = np.maximum(np.hypot(dx, dy), 1e-9)
        moving = speed >= p.prey_speed[0]
        toward = moving & (-(vx * dx + vy * dy) / d > 0.5 * speed)
        # hidden
        since_h = self._since_moved + dt
        remembered = since_h <= p.hide_memory
        # in view
        bonus = np.where(moving & (self._still_for >= p.min_pause), p.gain_stop_and_go, 0.0)
        if self.config.toy == "dot":
            out_of_reach = self.sight.inside(layout, x, y)
        else:
            out_of_reach = np.zeros(self.n_worlds, dtype=bool)
        loss_v = np.select([out_of_reach, ~moving, speed > p.prey_speed[1], toward, self.predictable],
                           [p.loss_out_of_reach, p.loss_still, p.loss_too_fast,
                            p.loss_toward, p.loss_predictable],
                           0.0)
        gain_v = np.where(out_of_reach | ~moving | (speed > p.prey_speed[1]) | toward | self.predictable,
                          0.0, p.gain_prey_motion)
        gain = np.where(vis, gain_v, np.where(remembered, p.gain_hiding, 0.0))
        loss = np.where(vis, loss_v, np.where(remembered, 0.0, p.loss_still))
        bonus = np.where(vis, bonus, 0.0)
        self._since_moved = np.where(vis & moving, 0.0, since_h)
        self._still_for = np.where(vis, np.where(moving, 0.0, self._still_for + dt), self._still_for)
        if self._hab is None:
            interest = self.interest + (gain * dt + bonus) * 1.0 - loss * dt
            self.interest = np.minimum(1.0, np.maximum(0.0, interest))
            return
        # habituation: the appetite for the motif the toy shows, then engaged play feeds it
        rows = np.arange(self.n_worlds)
        self.motif = motifs_of(speed, self.turn_rate, p.prey_speed[0])
        col = self.motif if self.per_motif else np.zeros(self.n_worlds, dtype=np.int64)
        app = 1.0 - self.habit[rows, col]
        rate, boredom = self._hab[0], self._hab[1]
        loss = loss + boredom * (1.0 - app)
        interest = self.interest + (gain * dt + bonus) * app - loss * dt
        self.interest = np.minimum(1.0, np.maximum(0.0, interest))
        h = self.habit[rows, col]
        self.habit[rows, col] = np.where(engaged, 1.0 - (1.0 - h) * np.exp(-rate * dt), h)

    # ------------------------------------------------------------------ behaviour
    def desired_velocity(self, st, rng):
        p, dt = self.params, self.dt
        i, t = self.index, self.toy_index
        N = self.n_worlds
        layout = np.asarray(st.layout)
        x, y = st.x[:, i], st.y[:, i]
        toy = np.column_stack([st.x[:, t], st.y[:, t], st.vx[:, t], st.vy[:, t]])
        vis = self._perceive(layout, x, y, toy, rng)
        self._update_interest(layout, x, y, toy[:, 0], toy[:, 1], toy[:, 2], toy[:, 3], vis, st.engaged[:, i])
        self._step += 1
        self._clock += 1
        sx, sy, svx, svy = self._seen.T
        dist = np.hypot(sx - x, sy - y)
        ph = self.phase
        ph = np.where(self.interest < p.walk_away_below, LEAVE, np.where(ph == LEAVE, STALK, ph))
        hunting = self._since_moved <= p.attention_span
        ph = np.where((ph == STALK) | (ph == WATCH), np.where(hunting, STALK, WATCH), ph)
        start = ph.copy()
        timer, sprint_for = self._timer.copy(), self._sprint_for.copy()
        vx, vy = np.zeros(N), np.zeros(N)
        # the head_for requests of this step: goal, speed, arrive
        need = np.zeros(N, dtype=bool)
        gx, gy, speed = np.zeros(N), np.zeros(N), np.zeros(N)
        arrive = np.zeros(N, dtype=bool)

        def head(mask, to_x, to_y, v, stop):
            nonlocal gx, gy, speed, arrive
            need[mask] = True
            gx, gy = np.where(mask, to_x, gx), np.where(mask, to_y, gy)
            speed = np.where(mask, v, speed)
            arrive = np.where(mask, stop, arrive)

        # leave: walk away from the toy
        m = start == LEAVE
        r = self.radius
        far = np.maximum(dist, 1e-9)
        head(m, np.minimum(np.maximum(x + (x - sx) / far, r), self.width - r),
             np.minimum(np.maximum(y + (y - sy) / far, r), self.height - r), p.walk_speed, False)
        # pounce: the leap goes on to its aim, then recover
        m = start == POUNCE
        timer = np.where(m, timer - dt, timer)
        ax, ay = self._aim[:, 0], self._aim[:, 1]
        rest = np.hypot(ax - x, ay - y)
        end = m & ((timer <= 0.0) | (rest < 0.02))
        ph = np.where(end, RECOVER, ph)
        timer = np.where(end, p.recover_time, timer)
        leap = m & ~end
        rs = np.where(leap, rest, 1.0)
        v = np.minimum(self.sprint_speed, rs / dt)
        vx = np.where(leap, v * (ax - x) / rs, vx)
        vy = np.where(leap, v * (ay - y) / rs, vy)
        # recover: a pause
        m = start == RECOVER
        timer = np.where(m, timer - dt, timer)
        ph = np.where(m & (timer <= 0.0), STALK, ph)
        # crouch: tread, then launch (a pounce within reach, else a sprint); the toy gone: stalk
        m = start == CROUCH
        timer = np.where(m, timer - dt, timer)
        broke = m & ((dist > 1.5 * p.crouch_distance) | ~vis)
        ph = np.where(broke, STALK, ph)
        launch = m & ~broke & (timer <= 0.0)
        pounce = launch & (dist <= p.pounce_reach)
        to_sprint = launch & ~pounce
        ph = np.where(to_sprint, SPRINT, ph)
        sprint_for = np.where(to_sprint, 0.0, sprint_for)
        # sprint: at the toy for at most sprint_time, a pounce once within reach
        m = (start == SPRINT) | to_sprint
        sprint_for = np.where(m, sprint_for + dt, sprint_for)
        close = m & (dist <= p.pounce_reach) & vis
        pounce |= close
        timeout = m & ~close & (sprint_for > p.sprint_time)
        ph = np.where(timeout, STALK, ph)
        head(m & ~close & ~timeout, sx + svx * 0.2, sy + svy * 0.2, self.sprint_speed, False)
        # stalk: toward the toy; crouch when close, sprint after a toy getting away
        m = (start == STALK) | broke | timeout
        crouch = m & vis & (dist <= p.crouch_distance)
        ph = np.where(crouch, CROUCH, ph)
        timer = np.where(crouch, p.crouch_time + p.launch_time, timer)
        away = (svx * (sx - x) + svy * (sy - y)) / np.maximum(dist, 1e-9)
        chase = m & ~crouch & vis & (self.interest > 0.5) & (dist <= p.stalk_distance) & (away > 0.3)
        ph = np.where(chase, SPRINT, ph)
        sprint_for = np.where(chase, 0.0, sprint_for)
        head(chase, sx, sy, self.sprint_speed, False)
        head(m & ~crouch & ~chase, sx, sy,
             np.where(dist > p.stalk_distance, p.walk_speed, p.stalk_speed), True)
        # launch the pounces: a leap at the toy's predicted place, give or take pounce_error
        k = np.nonzero(pounce)[0]
        if k.size:
            z = rng.standard_normal((k.size, 2))
            q = p if self._ptable is None else WorldParams(self._ptable[:, k])
            sprint = self.sprint_speed if self._ptable is None else self.sprint_speed[k]
            lead = q.pounce_lead * (dist[k] / np.maximum(sprint, 1e-9) + q.reaction_time)
            aim_x = sx[k] + svx[k] * lead + q.pounce_error * z[:, 0]
            aim_y = sy[k] + svy[k] * lead + q.pounce_error * z[:, 1]
            self._aim[k, 0] = np.minimum(np.maximum(aim_x, r), self.width - r)
            self._aim[k, 1] = np.minimum(np.maximum(aim_y, r), self.height - r)
            self.pounces[k] += 1
            ph[k] = POUNCE
            timer[k] = q.pounce_time
            ex, ey = self._aim[k, 0] - x[k], self._aim[k, 1] - y[k]
            rest = np.hypot(ex, ey)
            ok = rest >= 1e-9
            rs = np.where(ok, rest, 1.0)
            v = np.minimum(sprint, rs / dt)
            vx[k] = np.where(ok, v * ex / rs, 0.0)
            vy[k] = np.where(ok, v * ey / rs, 0.0)
        rows = np.nonzero(need)[0]
        if rows.size:
            vx[rows], vy[rows] = self.head_for(layout[rows], x[rows], y[rows], gx[rows], gy[rows],
                                               speed[rows], arrive[rows])
        self.phase, self._timer, self._sprint_for = ph, timer, sprint_for
        e = p.erratic
        if np.any(e > 0):  # the heading wobble (StalkingCat.desired_velocity), but a leap's
            decay = math.exp(-dt / WOBBLE_TAU)
            self._wobble = decay * self._wobble + e * math.sqrt(1.0 - decay * decay) * rng.standard_normal(N)
            c, s = np.cos(self._wobble), np.sin(self._wobble)
            turn = ph != POUNCE
            vx, vy = np.where(turn, c * vx - s * vy, vx), np.where(turn, s * vx + c * vy, vy)
        return vx, vy


class BatchPopulationCat(BatchStalkingCat):
    """:class:`catmouse.behaviours.population.PopulationCat` on arrays: every world plays days of
    sessions with a cat of its own. At a world's day start it draws a cat of the set with the
    `rng` given to :meth:`reset` (``draw="cycle"``: world w on day d plays cat (w + d) mod
    len(set)) and fresh habituation; between two sessions its habituation rests ``rest_s``.

    ``cat_id`` (N,) indexes ``names``; ``day`` and ``session`` (N,) count from 0; :meth:`episode_columns`
    gives the rows' ``cat``, ``day`` and ``session``.
    """

    def __init__(self, config, n_worlds, layouts, agent="cat_0", cats="train", sessions=5, rest_s=300.0,
                 draw="random", per_motif=True, population="v0"):
        pop = get_population(population)
        self.names = pop.names(cats)
        sessions, rest_s, draw, per_motif = check_day(sessions, rest_s, draw, per_motif)
        members = [pop[n] for n in self.names]
        super().__init__(config, n_worlds, layouts, agent, params=members[0].params,
                         habituation=members[0].new_habituation(per_motif), rest_s=rest_s)
        self.sessions, self.draw = sessions, draw
        self._ptable = param_table([members[0].params] * self.n_worlds)  # a cat per world from here on
        self._set_params = param_table([m.params for m in members])          # (F, cats of the set)
        habs = [m.new_habituation(per_motif) for m in members]
        self._set_hab = np.array([[getattr(h, k) for h in habs] for k in Habituation.PARAMS])
        horizon = self._set_params[_SCALAR_FIELDS.index("predict_horizon")]
        if np.any(np.rint(horizon / self.dt) != self.horizon_steps):
            raise ValueError(f"BatchPopulationCat: cats={cats!r}: their predict_horizon must be the same")
        self._derive()
        delay = int(np.max(np.rint(self._set_params[_SCALAR_FIELDS.index("reaction_time")] / self.dt)))
        self._hist_len = max(self._hist_len, delay + 1)   # room for the slowest cat of the set
        self._hist = np.zeros((self._hist_len, self.n_worlds, 4))
        N = self.n_worlds
        self.cat_id = np.full(N, -1, dtype=np.int64)
        self.day = np.full(N, -1, dtype=np.int64)
        self.session = np.full(N, -1, dtype=np.int64)

    def reset(self, mask, rng: np.random.Generator) -> None:
        mask = self._checked_mask(mask, rng)
        self.session[mask] += 1
        new = np.flatnonzero(mask & ((self.day < 0) | (self.session >= self.sessions)))
        if new.size:
            self.day[new] += 1
            self.session[new] = 0
            C = len(self.names)
            ids = rng.integers(C, size=new.size) if self.draw == "random" else (new + self.day[new]) % C
            self.cat_id[new] = ids
            self._ptable[:, new] = self._set_params[:, ids]
            self._hab[:, new] = self._set_hab[:, ids]
            self.habit[new] = 0.0
            self._played[new] = False
            self._derive()
        super().reset(mask, rng)

    @property
    def cat_names(self) -> list:
        """Each world's cat's name (None before its first reset)."""
        return [self.names[k] if k >= 0 else None for k in self.cat_id.tolist()]

    def episode_columns(self, worlds) -> dict:
        """The columns of the rows of `worlds` (indices): ``cat``, ``day``, ``session``."""
        worlds = np.asarray(worlds, dtype=np.int64)
        return {"cat": [self.names[k] for k in self.cat_id[worlds].tolist()],
                "day": self.day[worlds].tolist(), "session": self.session[worlds].tolist()}


class BatchPredictedCat(_BatchCat):
    """:class:`catmouse.behaviours.predicted.PredictedCat` on arrays: every world keeps its own
    history of the cat's and the toy's positions, and one call of the predictor serves all the
    worlds whose history holds a whole window (the others stand still). The features are
    :func:`catmouse.data.processing.feature_matrix`'s, on all worlds at once."""

    def __init__(self, config, n_worlds, layouts, agent="cat_0", model=None, sha256=None):
        super().__init__(config, n_worlds, layouts, agent)
        from catmouse.behaviours.predicted import PredictedCat

        # the checks, the predictor, the sizes
        single = PredictedCat(config, agent, model=model, sha256=sha256)
        self.predictor = single.predictor
        self.per_sample, self.samples, self.horizon_s = single.per_sample, single.samples, single.horizon_s
        self.history = np.zeros((self.n_worlds, self.samples * self.per_sample, 4))
        self.count = np.zeros(self.n_worlds, dtype=np.int64)

    def _reset(self, mask):
        self.count[mask] = 0

    def desired_velocity(self, st, rng):
        i, t = self.index, self.toy_index
        h = self.history
        h[:, :-1] = h[:, 1:]
        h[:, -1] = np.stack([st.x[:, i], st.y[:, i], st.x[:, t], st.y[:, t]], axis=1)
        self.count = np.minimum(self.count + 1, h.shape[1])
        vx, vy = np.zeros(self.n_worlds), np.zeros(self.n_worlds)
        ready = np.flatnonzero(self.count == h.shape[1])
        if not len(ready):
            return vx, vy
        cfg = self.predictor.config
        samples = h[ready].reshape(len(ready), self.samples, self.per_sample, 4).mean(axis=2)
        cols = {"cat_0_x": samples[:, :, 0], "cat_0_y": samples[:, :, 1]}
        if cfg.toy:
            cols[f"{cfg.toy}_x"], cols[f"{cfg.toy}_y"] = samples[:, :, 2], samples[:, :, 3]
        feats = feature_matrix(Track(cols, cfg.rate_hz, "BatchPredictedCat"), cfg)[:, -cfg.window:]
        gx, gy = self.predictor.predict_m(feats).T
        ux, uy = (gx - st.x[ready, i]) / self.horizon_s, (gy - st.y[ready, i]) / self.horizon_s
        n = np.hypot(ux, uy)
        scale = np.where(n > self.v_max, self.v_max / np.where(n > 0, n, 1.0), 1.0)
        vx[ready], vy[ready] = ux * scale, uy * scale
        return vx, vy



BATCHED_CATS: dict = {"stalker": BatchStalkingCat, "playmeow": BatchPlayMeowCat, "chaser": BatchChaserCat,
                      "predicted": BatchPredictedCat, "external": BatchExternalPolicy,
                      "population": BatchPopulationCat}
"""The batched scripted cats, keyed as :data:`catmouse.behaviours.SCRIPTED_CATS` (``predicted``
needs ``model``, a trained predictor)."""
