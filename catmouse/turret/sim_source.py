"""The ``sim`` cat source: the simulator as the cat's world (hardware-in-the-loop simulation).

This is the seam between the turret runtime and the env. It is the only module of
``catmouse.turret`` that touches ``catmouse.env`` (and through it pymunk), and only inside
:func:`make_sim_source`, so importing the turret package never loads the physics.

:class:`SimCatSource` runs a ``catmouse.env`` episode with the laser-dot toy at the turret's rate
(physics and control both at ``hz``). Each tick the runtime tells it where the dot really is
(``on_dot``: the beam of the simulated servos' actual angles, so servo lag, slew limits and the
safety layer's moves all reach the cat); the env's dot is driven toward that point with its own
speed and acceleration limits, the cat acts through its policy, and the cat's position comes back
as a :class:`~catmouse.turret.safety.CatFix` (with the heading the env knows).

The cat policy is ``cat_policy(env, cat_id) -> action``; by default
``catmouse.behaviours`` (issue 3) is used when it exists, else :func:`greedy_cat`, a stand-in that
runs straight at the dot (to be replaced by the scripted cats once they land).
"""

from __future__ import annotations

import math
from typing import Any, Callable

from catmouse.turret.safety import CatFix

__all__ = ["SimCatSource", "make_sim_source", "greedy_cat"]


def greedy_cat(env: Any, cat_id: str) -> tuple[float, float]:
    """Stand-in cat: full speed straight at the toy (continuous action)."""
    st = env.world
    i = int(cat_id.split("_")[1])
    dx, dy = st.x[-1] - st.x[i], st.y[-1] - st.y[i]
    d = math.hypot(dx, dy)
    return (0.0, 0.0) if d < 1e-9 else (dx / d, dy / d)


class SimCatSource:
    """A ``catmouse.env`` episode as the cat source (see the module docstring)."""

    def __init__(self, env: Any, hz: float, cat_policy: Callable[[Any, str], Any] = greedy_cat, seed: int | None = 0) -> None:
        self.env, self.hz, self.cat_policy = env, float(hz), cat_policy
        self.env.reset(seed=seed)
        self.cat_ids = tuple(a for a in env.possible_agents if a.startswith("cat_"))
        self._dot: tuple[float, float] | None = None
        self._t: float | None = None
        self.finished = False
        self.end_reason: str | None = None
        self._vmax = env.config.toy_body.v_max

    def on_dot(self, now: float, dot: tuple[float, float] | None, laser_on: bool) -> None:
        self._dot = dot if laser_on else None

    def read(self, now: float) -> list[CatFix]:
        env = self.env
        if self._t is None:
            self._t = now
        elif not self.finished and now - self._t >= 0.5 / self.hz:
            self._t = now
            st = env.world
            if self._dot is None:
                toy = (0.0, 0.0)
            else:
                dt = 1.0 / self.hz
                ax = (self._dot[0] - st.x[-1]) / (self._vmax * dt)
                ay = (self._dot[1] - st.y[-1]) / (self._vmax * dt)
                n = math.hypot(ax, ay)
                toy = (ax / n, ay / n) if n > 1 else (ax, ay)
            actions = {c: self.cat_policy(env, c) for c in self.cat_ids}
            actions["mouse_0"] = toy
            _obs, _r, term, trunc, infos = env.step(actions)
            if any(term.values()) or any(trunc.values()):
                self.finished = True
                self.end_reason = infos["mouse_0"].get("end_reason")
        st = env.world
        return [CatFix(c, now, float(st.x[i]), float(st.y[i]), now, float(st.heading[i]))
                for i, c in enumerate(self.cat_ids)]

    def cat_state(self, cat_id: str) -> dict:
        st = self.env.world
        i = self.cat_ids.index(cat_id)
        return {"tiredness": float(st.tiredness[i]), "interest": float(st.interest[i]),
                "engaged": float(bool(st.engaged[i]))}


def make_sim_source(hz: float, *, arena: tuple[float, float], seed: int | None = 0, n_cats: int = 1,
                    layout: str = "empty", max_seconds: float = 3600.0,
                    cat_policy: Callable[[Any, str], Any] | None = None) -> SimCatSource:
    """Build the ``sim`` cat source; imports the env here (never at module import)."""
    try:
        from catmouse.env import parallel_env
    except ImportError as e:
        raise RuntimeError(f"the 'sim' cat source needs catmouse.env and its dependencies (pymunk): {e}") from None
    if cat_policy is None:
        cat_policy = _behaviours_cat() or greedy_cat
    env = parallel_env(toy="dot", action_mode="continuous", control_hz=hz, physics_hz=hz, layout=layout,
                       n_cats=n_cats, max_cycles=max(1, int(max_seconds * hz)))
    w, h = env.config.room.width, env.config.room.height
    if abs(w - arena[0]) > 1e-9 or abs(h - arena[1]) > 1e-9:
        raise ValueError(f"sim: the env's room is {w} x {h} m but the calibration's arena is {arena[0]} x {arena[1]} m")
    return SimCatSource(env, hz, cat_policy, seed)


def _behaviours_cat():
    """The scripted cat of ``catmouse.behaviours`` once it exists (issue 3); ``None`` until then."""
    try:
        import catmouse.behaviours  # noqa: F401
    except ImportError:
        return None
    return None  # wiring lands with the behaviours module: see docs/turret.md
