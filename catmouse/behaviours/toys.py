"""Scripted toys — the "programmed behaviours" both papers compare learned toys against.

* :class:`StillToy`: does not move.
* :class:`RandomWalkToy`: a Cheerble-like ball: rolls straight at a set speed, turns to a random
  heading at random times (exponential intervals), pauses now and then, and turns away from a
  wall or piece of furniture it is about to hit (or has hit).
* :class:`CircleToy`: a fixed circle (default: radius 0.6 m around the room's centre, 0.8 m/s).
* :class:`Figure8Toy`: a Lissajous figure-8, ``x = cx + a·sin(ωt)``, ``y = cy + b·sin(2ωt)``.
* :class:`RunAwayToy`: keeps away from the nearest cat along a keep-away circle around it:
  circling the cat (faster the closer it comes), backing off to the circle's radius when the cat
  is inside it and spiralling in when it is far; it reverses its sense of rotation when the way
  ahead is blocked.

All take ``(config, agent="mouse_0", **params)`` and work in both action modes (see
:mod:`catmouse.behaviours.base`). Furniture only stops a ``mouse`` toy; a ``dot`` sees walls only.
"""

from __future__ import annotations

import math

import numpy as np

from catmouse.behaviours.base import ScriptedPolicy
from catmouse.behaviours.control import Planner
from catmouse.core.layouts import same_layout
from catmouse.core.validate import fail, is_real
from catmouse.core.validate import positive_number as _positive

__all__ = ["StillToy", "RandomWalkToy", "CircleToy", "Figure8Toy", "RunAwayToy"]


class _Toy(ScriptedPolicy):
    role = "toy"

    def __init__(self, config, agent="mouse_0"):
        super().__init__(config, agent)
        self._planner = None

    def planner(self, world) -> Planner:
        """Free floor for the toy's disc (walls only for a dot), rebuilt when the layout changes."""
        shapes = () if self.config.toy == "dot" else world.shapes
        p = self._planner
        if p is None or not same_layout(p.shapes, shapes):
            self._planner = p = Planner(shapes, self.config.room.width, self.config.room.height,
                                        self.radius, margin=0.02)
        return p

    def blocked(self, world, ux, uy, look=0.12) -> bool:
        """The way ahead along the unit vector (ux, uy) is blocked within `look` metres."""
        i = self.index
        return self.planner(world).occupied(world.x[i] + ux * look, world.y[i] + uy * look)

    def track(self, world, px, py, vfx, vfy, gain=2.0):
        """Velocity that follows the reference point (px, py) moving at (vfx, vfy)."""
        i = self.index
        vx = vfx + gain * (px - world.x[i])
        vy = vfy + gain * (py - world.y[i])
        n = math.hypot(vx, vy)
        if n > self.v_max:
            vx, vy = vx * self.v_max / n, vy * self.v_max / n
        return vx, vy


class StillToy(_Toy):
    """A toy that does not move (the baseline every cat should catch)."""

    def desired_velocity(self, world):
        return 0.0, 0.0


class RandomWalkToy(_Toy):
    """A Cheerble-like ball.

    Args:
        speed: rolling speed, m/s (capped at the toy's v_max).
        mean_turn_interval: mean seconds between spontaneous turns (exponential intervals).
        pause_probability: chance that a turn is a pause instead.
        pause_time: seconds a pause lasts.
    """

    def __init__(self, config, agent="mouse_0", speed=0.8, mean_turn_interval=1.5, pause_probability=0.15,
                 pause_time=1.0):
        super().__init__(config, agent)
        o = type(self).__name__
        self.speed = min(_positive(o, "speed", speed), self.v_max)
        self.mean_turn_interval = _positive(o, "mean_turn_interval", mean_turn_interval)
        if not is_real(pause_probability, 0.0, 1.0):
            fail(o, "pause_probability", pause_probability, "must be in [0, 1]")
        self.pause_probability = float(pause_probability)
        self.pause_time = _positive(o, "pause_time", pause_time, allow_zero=True)

    def _reset(self):
        self._heading = float(self.rng.uniform(-math.pi, math.pi))
        self._next_turn = float(self.rng.exponential(self.mean_turn_interval))
        self._pause = 0.0

    def desired_velocity(self, world):
        rng = self.rng
        self._next_turn -= self.dt
        if self._pause > 0.0:
            self._pause -= self.dt
            return 0.0, 0.0
        if self._next_turn <= 0.0:
            self._next_turn = float(rng.exponential(self.mean_turn_interval))
            if rng.random() < self.pause_probability:
                self._pause = self.pause_time
                return 0.0, 0.0
            self._heading = float(rng.uniform(-math.pi, math.pi))
        ux, uy = math.cos(self._heading), math.sin(self._heading)
        if world.toy_contact or self.blocked(world, ux, uy):
            # bounce: a random heading among those whose way ahead is free, away from the obstacle
            for _ in range(16):
                h = float(rng.uniform(-math.pi, math.pi))
                if (math.cos(h) * ux + math.sin(h) * uy < 0.3
                        and not self.blocked(world, math.cos(h), math.sin(h))):
                    break
            self._heading = h
            ux, uy = math.cos(h), math.sin(h)
        return self.speed * ux, self.speed * uy


class CircleToy(_Toy):
    """A fixed circle.

    Args:
        radius: circle radius, m.
        speed: speed along the circle, m/s (capped at v_max).
        centre: (x, y) of the centre, m; default the room's centre.
        clockwise: sense of rotation; default counter-clockwise.
    """

    def __init__(self, config, agent="mouse_0", radius=0.6, speed=0.8, centre=None, clockwise=False):
        super().__init__(config, agent)
        o = type(self).__name__
        self.circle_radius = _positive(o, "radius", radius)
        self.speed = min(_positive(o, "speed", speed), self.v_max)
        W, H = config.room.width, config.room.height
        self.centre = (W / 2, H / 2) if centre is None else (float(centre[0]), float(centre[1]))
        if not (0 < self.centre[0] < W and 0 < self.centre[1] < H):
            fail(o, "centre", centre, "must lie inside the room")
        self.sense = -1.0 if clockwise else 1.0

    def desired_velocity(self, world):
        i = self.index
        cx, cy = self.centre
        dx, dy = world.x[i] - cx, world.y[i] - cy
        d = math.hypot(dx, dy)
        R = self.circle_radius
        if d < 1e-6:
            return self.speed, 0.0
        # aim at the circle's point one step of arc ahead, reached along the chord
        th = math.atan2(dy, dx) + self.sense * self.speed * self.dt / R
        vx = (cx + R * math.cos(th) - world.x[i]) / self.dt
        vy = (cy + R * math.sin(th) - world.y[i]) / self.dt
        n = math.hypot(vx, vy)
        lim = min(self.v_max, max(self.speed, 0.5 * self.v_max))
        if n > lim:
            vx, vy = vx * lim / n, vy * lim / n
        return vx, vy


class Figure8Toy(_Toy):
    """A Lissajous figure-8: ``x = cx + a·sin(ωt)``, ``y = cy + b·sin(2ωt)``, ``ω = 2π/period``.

    Args:
        a, b: half-width (x) and half-height (y) of the figure, m.
        period: seconds per figure-8.
        centre: (x, y), m; default the room's centre.

    The figure starts at the phase whose point is nearest to the toy's start, and the toy
    tracks the moving reference point (feed-forward velocity plus a position correction).
    """

    def __init__(self, config, agent="mouse_0", a=1.2, b=0.6, period=10.0, centre=None):
        super().__init__(config, agent)
        o = type(self).__name__
        self.a = _positive(o, "a", a)
        self.b = _positive(o, "b", b)
        self.period = _positive(o, "period", period)
        W, H = config.room.width, config.room.height
        self.centre = (W / 2, H / 2) if centre is None else (float(centre[0]), float(centre[1]))
        cx, cy = self.centre
        if not (self.a <= cx <= W - self.a and self.b <= cy <= H - self.b):
            raise ValueError(f"{o}: the figure (a={a}, b={b}, centre={self.centre}) must fit in the "
                             f"{W} x {H} m room")
        self.omega = 2 * math.pi / self.period
        self._phase = None

    def _reset(self):
        self._phase = None

    def reference(self, phase):
        cx, cy = self.centre
        w = self.omega
        return (cx + self.a * math.sin(phase), cy + self.b * math.sin(2 * phase),
                self.a * w * math.cos(phase), 2 * self.b * w * math.cos(2 * phase))

    def desired_velocity(self, world):
        i = self.index
        if self._phase is None:
            ph = np.linspace(0, 2 * math.pi, 360, endpoint=False)
            cx, cy = self.centre
            d = ((cx + self.a * np.sin(ph) - world.x[i]) ** 2
                 + (cy + self.b * np.sin(2 * ph) - world.y[i]) ** 2)
            self._phase = float(ph[int(np.argmin(d))])
        self._phase += self.omega * self.dt
        px, py, vx, vy = self.reference(self._phase)
        return self.track(world, px, py, vx, vy)


class RunAwayToy(_Toy):
    """Runs away from the nearest cat along a keep-away circle around it.

    Args:
        keep_away: radius of the keep-away circle, m.
        alert_distance: inside this distance the toy flees at full speed; farther out it circles
            at ``cruise`` of its speed, m.
        cruise: the fraction of the speed it circles at when the cat is far.
        speed: top speed, m/s (default the toy's v_max).

    The toy moves along the circle of radius ``keep_away`` around the cat (tangentially), faster
    the closer the cat comes, and corrects its distance toward the circle: outward as fast as it
    must, inward (a far cat) by spiralling in with at most 0.4 of its tangential speed, so it
    moves across the cat, never at it. It reverses its sense of rotation (at most once a second)
    when the way ahead is blocked.
    """

    def __init__(self, config, agent="mouse_0", keep_away=0.8, alert_distance=1.6, cruise=0.4, speed=None):
        super().__init__(config, agent)
        o = type(self).__name__
        self.keep_away = _positive(o, "keep_away", keep_away)
        self.alert_distance = _positive(o, "alert_distance", alert_distance)
        if self.alert_distance <= self.keep_away:
            fail(o, "alert_distance", alert_distance, f"must exceed keep_away={keep_away!r}")
        if not is_real(cruise, 0.0, 1.0, lo_open=True):
            fail(o, "cruise", cruise, "must be in (0, 1]")
        self.cruise = float(cruise)
        self.speed = self.v_max if speed is None else min(_positive(o, "speed", speed), self.v_max)

    def _reset(self):
        self._sense = 1.0 if self.rng.random() < 0.5 else -1.0
        self._cooldown = 0.0

    def desired_velocity(self, world):
        i = self.index
        best = None
        for c in range(self.config.n_cats):
            d = math.hypot(world.x[i] - world.x[c], world.y[i] - world.y[c])
            if best is None or d < best[0]:
                best = (d, c)
        d, c = best
        self._cooldown = max(0.0, self._cooldown - self.dt)
        if d < 1e-6:
            ux, uy = 1.0, 0.0
        else:
            ux, uy = (world.x[i] - world.x[c]) / d, (world.y[i] - world.y[c]) / d
        threat = min(1.0,
                     max(self.cruise, (self.alert_distance - d) / (self.alert_distance - self.keep_away)))
        st = self.speed * threat
        radial = min(max(3.0 * (self.keep_away - d), -0.4 * st), self.speed)
        for _ in range(2):
            tx, ty = -uy * self._sense, ux * self._sense
            vx, vy = st * tx + radial * ux, st * ty + radial * uy
            m = math.hypot(vx, vy)
            if m < 1e-9 or self._cooldown > 0.0 or not self.blocked(world, vx / m, vy / m):
                break
            self._sense = -self._sense
            self._cooldown = 1.0
        m = math.hypot(vx, vy)
        if m > self.speed:
            vx, vy = vx * self.speed / m, vy * self.speed / m
        return vx, vy
