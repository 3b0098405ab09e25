"""The policy protocol every scripted cat and toy follows, and the action maths they share.

A policy decides a *desired velocity* (m/s, room frame) from the world; :meth:`ScriptedPolicy.act`
turns it into an action of the env's ``action_mode``:

* ``continuous``: ``desired / v_max`` (length capped at 1) as a float32 pair in ``Box(-1, 1, (2,))``
  — the env scales it back by ``v_max``, so the commanded velocity is the desired one.
* ``discrete``: the velocity-level pair ``(l_x, l_y) ∈ {-2..2}²`` whose commanded velocity
  (:func:`catmouse.core.rules.target_velocity_discrete`) is nearest to the desired one plus the error
  the earlier steps left (error diffusion, so slow speeds average out right), approached by one
  level per axis and step (see :data:`catmouse.core.rules.DISCRETE_ACTIONS`).

The policy knows its own velocity level: it reads ``world.level_x/level_y`` when given the
:class:`~catmouse.core.state.WorldState`, and otherwise tracks the levels its own actions produced since
:meth:`reset` (exactly what the env does).

Observations: in ``obs_mode="kinematic"`` a policy may be given its agent's own observation
instead of the world; positions and velocities are read back from it (velocities are clipped at
``v_max`` there), the furniture from the config (a fixed layout; ``"random"`` layouts are unknown to
an observation-driven policy, which then plans as in an empty room). Any other observation — the
wrong length, ``obs_mode="playmeow"``, non-finite values — raises ``ValueError``.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from catmouse.behaviours.control import Planner
from catmouse.core import observations
from catmouse.core import rules
from catmouse.core.config import EnvConfig
from catmouse.core.params import Params
from catmouse.core.layouts import living_room, same_layout
from catmouse.core.state import WorldState

__all__ = ["ScriptedPolicy", "NoisyPolicy", "fixed_shapes", "velocity_to_action"]


def fixed_shapes(config: EnvConfig) -> tuple:
    """The furniture a config fixes: ``()`` for ``empty`` (and ``random``, unknown in advance)."""
    if config.layout == "living_room":
        return living_room(config.room.width, config.room.height)
    if isinstance(config.layout, str):
        return ()
    return tuple(config.layout)


_LEVELS = tuple((lx, ly) for ly in range(-rules.MAX_LEVEL, rules.MAX_LEVEL + 1)
                for lx in range(-rules.MAX_LEVEL, rules.MAX_LEVEL + 1))


@functools.lru_cache(maxsize=64)
def _level_targets(v_max: float) -> tuple:
    """``(level, target velocity)`` of every velocity level, in `_LEVELS` order."""
    return tuple((lv, rules.target_velocity_discrete(lv[0], lv[1], v_max)) for lv in _LEVELS)


def velocity_to_action(discrete: bool, v_max: float, level: tuple, vx: float, vy: float,
                       residual: tuple = (0.0, 0.0)):
    """The action that commands (vx, vy) m/s.

    Returns ``(action, level, residual)``. Continuous: the level and residual come back
    unchanged. Discrete: velocity levels are coarse (``v_max/2`` apart), so the choice is
    error-diffusing (sigma-delta): it aims at ``desired + residual``, the velocity error the
    earlier steps left over, and returns the new residual (at most one level per axis), so that
    over a few steps the commanded velocity averages to the desired one — a cat can walk at
    0.7 m/s on levels 1.5 m/s apart. A desired velocity of exactly zero clears the residual.
    """
    if not (math.isfinite(vx) and math.isfinite(vy)):
        raise ValueError(f"desired velocity ({vx!r}, {vy!r}) is not finite")
    if not discrete:
        ax, ay = vx / v_max, vy / v_max
        n = math.hypot(ax, ay)
        if n > 1.0:
            ax, ay = ax / n, ay / n
        a = np.array([ax, ay], dtype=np.float32)
        np.clip(a, -1.0, 1.0, out=a)
        return a, level, residual
    if vx == 0.0 and vy == 0.0:
        residual = (0.0, 0.0)
    wx, wy = vx + residual[0], vy + residual[1]
    best, best_d = None, math.inf
    for lv, (tx, ty) in _level_targets(v_max):
        d = (tx - wx) ** 2 + (ty - wy) ** 2
        if d < best_d - 1e-12:
            best, best_d = lv, d
    dx = (best[0] > level[0]) - (best[0] < level[0])
    dy = (best[1] > level[1]) - (best[1] < level[1])
    new = (level[0] + dx, level[1] + dy)
    tx, ty = rules.target_velocity_discrete(new[0], new[1], v_max)
    h = v_max / rules.MAX_LEVEL
    rx = min(max(wx - tx, -h), h)
    ry = min(max(wy - ty, -h), h)
    return (dx + 1) + 3 * (dy + 1), new, (rx, ry)


class ScriptedPolicy:
    """Base class: ``Policy(config, agent, **params)``, ``reset(rng)``, ``act(world or obs)``.

    Subclasses set ``role`` (``"cat"``, ``"toy"`` or ``None`` for either) and implement
    :meth:`desired_velocity` (and optionally :meth:`_reset`); they draw every random number from
    ``self.rng``, the generator given to :meth:`reset`.
    """

    role: str | None = None

    def __init__(self, config: EnvConfig, agent: str):
        if not isinstance(config, EnvConfig):
            raise ValueError(f"config={config!r}: must be the env's EnvConfig (env.config)")
        if agent not in config.agents:
            raise ValueError(f"agent={agent!r}: not an agent of this config {config.agents}")
        is_cat = agent in config.cats
        if self.role == "cat" and not is_cat:
            raise ValueError(f"agent={agent!r}: {type(self).__name__} is a cat policy; give it one of "
                             f"{config.cats}")
        if self.role == "toy" and is_cat:
            raise ValueError(f"agent={agent!r}: {type(self).__name__} is a toy policy; give it 'mouse_0'")
        self.config = config
        self.agent = agent
        self.index = config.agents.index(agent)
        self.is_cat = is_cat
        self.toy_index = config.n_cats
        body = config.cat_body if is_cat else config.toy_body
        self.v_max = body.v_max
        self.radius = body.radius
        self.discrete = config.action_mode == "discrete"
        self.dt = config.dt
        self.rng = None
        self._level = (0, 0)
        self._residual = (0.0, 0.0)
        self._params = Params.of(config)
        self._features = observations.features(self._params, self.index)
        self._obs_dim = config.obs.window * len(self._features)
        self._shapes = fixed_shapes(config)

    # ------------------------------------------------------------------ protocol
    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode; every random draw of the episode comes from `rng`."""
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"{type(self).__name__}.reset(rng={rng!r}): rng must be a numpy Generator")
        self.rng = rng
        self._level = (0, 0)
        self._residual = (0.0, 0.0)
        self._reset()

    def act(self, x):
        """The action for the world state (or own kinematic observation) `x`."""
        world = self.world_of(x)
        if self.rng is None:
            raise ValueError(f"{type(self).__name__}: call reset(rng) before act()")
        vx, vy = self.desired_velocity(world)
        return self.to_action(vx, vy)

    def desired_velocity(self, world: WorldState) -> tuple:
        raise NotImplementedError

    def _reset(self) -> None:
        pass

    # ------------------------------------------------------------------ helpers
    def to_action(self, vx: float, vy: float):
        """The action commanding (vx, vy) m/s (and the tracked level updated)."""
        action, self._level, self._residual = velocity_to_action(self.discrete, self.v_max, self._level,
                                                                 vx, vy, self._residual)
        return action

    def world_of(self, x) -> WorldState:
        """`x` itself if it is a WorldState (the level is read from it), else the world rebuilt from
        this agent's kinematic observation."""
        if isinstance(x, WorldState):
            if len(x.x) != self.config.n_cats + 1:
                raise ValueError(f"{type(self).__name__}: the WorldState has {len(x.x)} agents, "
                                 f"the config {self.config.n_cats + 1}")
            self._level = (x.level_x[self.index], x.level_y[self.index])
            return x
        return self._from_observation(x)

    def _from_observation(self, obs) -> WorldState:
        cfg = self.config
        name = type(self).__name__
        try:
            a = np.asarray(obs, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{name}.act: expected a WorldState or an observation of shape "
                             f"({self._obs_dim},), got {type(obs).__name__}") from None
        if cfg.obs.mode != "kinematic":
            raise ValueError(f"{name}.act: acting on an observation needs obs_mode='kinematic' "
                             f"(this config has {cfg.obs.mode!r}); pass the WorldState (env.world)")
        if a.shape != (self._obs_dim,):
            raise ValueError(f"{name}.act: observation for {self.agent!r} has shape {a.shape}, "
                             f"expected ({self._obs_dim},) (window {cfg.obs.window} x "
                             f"{self._obs_dim // cfg.obs.window})")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}.act: observation for {self.agent!r} has non-finite values")
        d = self._obs_dim // cfg.obs.window
        o = a[-d:].tolist()  # the newest vector of the window
        n = cfg.n_cats
        W, H = cfg.room.width, cfg.room.height
        vmax = self._params.v_max
        x = [0.0] * (n + 1)
        y = [0.0] * (n + 1)
        vx = [0.0] * (n + 1)
        vy = [0.0] * (n + 1)
        heading = [0.0] * n
        tired = [0.0] * n
        i = self.index

        at = {name: k for k, name in enumerate(self._features)}

        def put(j, k):
            x[j], y[j] = (o[k] + 1.0) * W / 2, (o[k + 1] + 1.0) * H / 2
            vx[j], vy[j] = o[k + 2] * vmax[j], o[k + 3] * vmax[j]

        put(i, at["x"])
        if i < n:
            heading[i] = math.atan2(o[at["heading_sin"]], o[at["heading_cos"]])
            tired[i] = (o[at["tiredness"]] + 1.0) * cfg.energy.threshold / 2
        for j, other in enumerate(cfg.agents):
            if j != i:
                put(j, at[f"{other}.x"])
                if j < n:  # another cat's heading is not observed: take its direction of motion
                    heading[j] = math.atan2(vy[j], vx[j])
        level_x = [0] * (n + 1)
        level_y = [0] * (n + 1)
        level_x[i], level_y[i] = self._level
        return WorldState(x=x, y=y, vx=vx, vy=vy, level_x=level_x, level_y=level_y, heading=heading,
                          tiredness=tired, interest=[1.0] * n, engaged=[False] * n,
                          since_engaged=[0.0] * n, shapes=self._shapes)


class NoisyPolicy:
    """`policy` with noise injected into the actions it plays (DART, Laskey et al. 2017: the
    demonstrator is pushed off its own path, so its demonstrations show how it recovers).

    :meth:`act` returns the played action: in ``continuous`` mode the policy's action plus
    Gaussian noise of standard deviation `noise` per axis, clipped to [-1, 1]; in ``discrete``
    mode, with probability `noise`, a uniformly drawn action instead of the policy's.
    ``intended`` is the action the policy itself chose on that step (what a clone should learn;
    :class:`catmouse.record.SessionRecorder` logs it with ``labels=``). :meth:`reset` splits the
    episode's generator in two, one for the policy and one for the noise, so the policy draws
    what it would draw without noise and the same seed gives the same session.
    """

    def __init__(self, policy: ScriptedPolicy, noise: float):
        discrete = policy.config.action_mode == "discrete"
        self.policy, self.noise, self.discrete = policy, self.check_noise(noise, discrete), discrete
        self.agent, self.config = policy.agent, policy.config
        self.intended = None
        self._rng = None

    @staticmethod
    def check_noise(noise, discrete: bool) -> float:
        """`noise` as a float, or ``ValueError`` naming it: a number >= 0, at most 1 in discrete mode."""
        what = "a probability, at most 1, in discrete mode" if discrete else "a standard deviation"
        try:
            n = float(noise)
        except (TypeError, ValueError):
            n = math.nan
        if isinstance(noise, bool) or not (math.isfinite(n) and n >= 0 and (n <= 1 or not discrete)):
            raise ValueError(f"noise={noise!r}: must be a number >= 0 ({what})")
        return n

    def __getattr__(self, name):  # interest, role, ... of the wrapped policy
        if name == "policy":
            raise AttributeError(name)
        return getattr(self.policy, name)

    def reset(self, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"NoisyPolicy.reset(rng={rng!r}): rng must be a numpy Generator")
        own, self._rng = rng.spawn(2)
        self.policy.reset(own)
        self.intended = None

    def act(self, x):
        if self._rng is None:
            raise ValueError("NoisyPolicy: call reset(rng) before act()")
        a = self.policy.act(x)
        self.intended = a
        if self.discrete:
            if self._rng.random() < self.noise:
                return int(self._rng.integers(rules.N_ACTIONS))
            return a
        noisy = np.asarray(a, dtype=np.float64) + self._rng.normal(0.0, self.noise, 2)
        return np.clip(noisy, -1.0, 1.0).astype(np.float32)


class _Cat(ScriptedPolicy):
    """What every single-world cat shares (:mod:`catmouse.behaviours.cats`,
    :mod:`~catmouse.behaviours.stalking`, :mod:`~catmouse.behaviours.predicted`): a :class:`Planner`
    for its disc and :meth:`head_for`, a velocity toward a goal around the furniture."""

    role = "cat"

    def __init__(self, config, agent="cat_0"):
        super().__init__(config, agent)
        self._planner = None

    def planner(self, world) -> Planner:
        """Shortest paths for this cat's disc, rebuilt when the layout changes."""
        p = self._planner
        if p is None or not same_layout(p.shapes, world.shapes):
            self._planner = p = Planner(world.shapes, self.config.room.width, self.config.room.height,
                                        self.radius)
        return p

    def head_for(self, world, gx, gy, speed, arrive=True):
        """Velocity toward (gx, gy) around the furniture at `speed` (slowing to stop on the goal
        when `arrive`)."""
        i = self.index
        x, y = world.x[i], world.y[i]
        planner = self.planner(world)
        if planner.occupied(gx, gy):  # the goal is where the cat cannot be: go as near as it can
            gx, gy = planner.nearest_free(gx, gy)
        wx, wy = planner.waypoint(x, y, gx, gy)
        dx, dy = wx - x, wy - y
        d = math.hypot(dx, dy)
        if d < 1e-9:
            return 0.0, 0.0
        if arrive:
            goal = math.hypot(gx - x, gy - y)
            speed = min(speed, goal / self.dt)
        return speed * dx / d, speed * dy / d
