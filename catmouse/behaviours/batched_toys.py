"""Scripted toys for the batched env (:class:`catmouse.envs.batched.BatchEnv`), on arrays of worlds.

The batched twins of :mod:`catmouse.behaviours.toys`, with the interface of the batched cats
(:mod:`catmouse.behaviours.batched`): ``Toy(config, n_worlds, layouts, agent="mouse_0",
**params)``, ``reset(mask, rng)``, ``act(st, rng) -> actions``. The same parameters and rules as
the single toys; their random draws come from the batch's generator, so the streams differ and
the behaviour agrees in distribution. They let a scripted toy play a scripted cat on both envs
(the parity test and benchmark of the batched env).

* :class:`BatchStillToy`: does not move.
* :class:`BatchRandomWalkToy`: :class:`catmouse.behaviours.RandomWalkToy`, a Cheerble-like ball.
"""

from __future__ import annotations

import math

import numpy as np

from catmouse.behaviours.batched import velocity_to_action
from catmouse.behaviours.planner import OccupancyGrids
from catmouse.core.config import EnvConfig

__all__ = ["BatchStillToy", "BatchRandomWalkToy", "BATCHED_TOYS"]


class _BatchToy:
    """What the batched toys share: checks, the residuals of discrete actions, the free floor."""

    def __init__(self, config: EnvConfig, n_worlds: int, layouts: tuple, agent: str = "mouse_0"):
        name = type(self).__name__
        if not isinstance(config, EnvConfig):
            raise ValueError(f"{name}: config={config!r} must be the env's EnvConfig")
        if agent != config.agents[-1]:
            raise ValueError(f"{name}: agent={agent!r}: a toy policy acts for {config.agents[-1]!r}")
        self.config, self.agent, self.n_worlds = config, agent, int(n_worlds)
        self.index = config.n_cats
        self.radius, self.v_max = config.toy_body.radius, config.toy_body.v_max
        self.dt = config.dt
        self.discrete = config.action_mode == "discrete"
        self.layouts = tuple(layouts)
        N = self.n_worlds
        self._residual = (np.zeros(N), np.zeros(N))
        self._grids = None

    def occupied(self, layout, x, y) -> np.ndarray:
        """The toy's disc cannot be at (x, y) in the rooms `layout` (indices into the layouts):
        walls, and furniture for a toy mouse (``Planner.occupied`` of the single toys, with their
        0.02 m margin)."""
        if self._grids is None:
            dot = self.config.toy == "dot"
            self._grids = OccupancyGrids([() if dot else lay for lay in self.layouts], self.config.room.width,
                                         self.config.room.height, self.radius + 0.02)
        return self._grids.occupied(layout, x, y)

    def reset(self, mask, rng: np.random.Generator) -> None:
        mask = np.asarray(mask, dtype=bool)
        for r in self._residual:
            r[mask] = 0.0
        self._reset(mask, rng)

    def act(self, st, rng: np.random.Generator) -> np.ndarray:
        vx, vy = self.desired_velocity(st, rng)
        i = self.index
        action, _, self._residual = velocity_to_action(self.discrete, self.v_max, st.level_x[:, i],
                                                       st.level_y[:, i], vx, vy, self._residual)
        return action

    def _reset(self, mask, rng) -> None:
        pass


class BatchStillToy(_BatchToy):
    """A toy that does not move."""

    def desired_velocity(self, st, rng):
        z = np.zeros(self.n_worlds)
        return z, z.copy()


class BatchRandomWalkToy(_BatchToy):
    """:class:`catmouse.behaviours.RandomWalkToy` on arrays: rolls straight at `speed`, turns to
    a random heading after exponential intervals (a turn is a pause with `pause_probability`),
    and bounces off what it touches or sees ahead (among 16 random headings, the first away from
    the obstacle with a free way ahead)."""

    def __init__(self, config, n_worlds, layouts, agent="mouse_0", speed=0.8, mean_turn_interval=1.5,
                 pause_probability=0.15, pause_time=1.0):
        super().__init__(config, n_worlds, layouts, agent)
        from catmouse.behaviours.toys import RandomWalkToy
        one = RandomWalkToy(config, agent, speed=speed, mean_turn_interval=mean_turn_interval,
                            pause_probability=pause_probability, pause_time=pause_time)  # checks the values
        self.speed, self.mean_turn_interval = one.speed, one.mean_turn_interval
        self.pause_probability, self.pause_time = one.pause_probability, one.pause_time
        N = self.n_worlds
        self._heading, self._next_turn, self._pause = np.zeros(N), np.zeros(N), np.zeros(N)

    def _reset(self, mask, rng):
        k = int(mask.sum())
        self._heading[mask] = rng.uniform(-math.pi, math.pi, k)
        self._next_turn[mask] = rng.exponential(self.mean_turn_interval, k)
        self._pause[mask] = 0.0

    def _blocked(self, layout, x, y, ux, uy, look=0.12):
        """The way ahead along (ux, uy) is blocked within `look` metres (``RandomWalkToy.blocked``)."""
        return self.occupied(layout, x + ux * look, y + uy * look)

    def desired_velocity(self, st, rng):
        N = self.n_worlds
        self._next_turn -= self.dt
        paused = self._pause > 0.0
        self._pause[paused] -= self.dt
        turn = ~paused & (self._next_turn <= 0.0)
        k = int(turn.sum())
        self._next_turn[turn] = rng.exponential(self.mean_turn_interval, k)
        pause_now = np.zeros(N, dtype=bool)
        pause_now[turn] = rng.random(k) < self.pause_probability
        self._pause[pause_now] = self.pause_time
        new_heading = turn & ~pause_now
        self._heading[new_heading] = rng.uniform(-math.pi, math.pi, int(new_heading.sum()))
        still = paused | pause_now
        ux, uy = np.cos(self._heading), np.sin(self._heading)
        i = self.index
        bounce = ~still & (st.toy_contact | self._blocked(st.layout, st.x[:, i], st.y[:, i], ux, uy))
        rows = np.flatnonzero(bounce)
        if len(rows):
            h = rng.uniform(-math.pi, math.pi, (len(rows), 16))
            cx, cy = np.cos(h), np.sin(h)
            lay, x, y = st.layout[rows, None], st.x[rows, i, None], st.y[rows, i, None]
            ok = ((cx * ux[rows, None] + cy * uy[rows, None]) < 0.3) & ~self._blocked(lay, x, y, cx, cy)
            first = np.where(ok.any(axis=1), ok.argmax(axis=1), 15)  # none free: the last one tried
            self._heading[rows] = h[np.arange(len(rows)), first]
            ux, uy = np.cos(self._heading), np.sin(self._heading)
        v = np.where(still, 0.0, self.speed)
        return v * ux, v * uy


BATCHED_TOYS = {"still": BatchStillToy, "random_walk": BatchRandomWalkToy}
"""Batched scripted toys by name, keyed like ``catmouse.behaviours.SCRIPTED_TOYS``."""
