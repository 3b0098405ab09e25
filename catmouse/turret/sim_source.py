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

The cats are the scripted cats of ``catmouse.behaviours`` (``stalker`` by default, ``chaser``,
``playmeow``), driven by its ``ScriptedDriver`` (which also feeds their interest to the env), or
:func:`greedy_cat`, a stand-in that runs straight at the dot.
"""

from __future__ import annotations

import math
from typing import Any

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
    """A ``catmouse.env`` episode as the cat source (see the module docstring).

    Args:
        env: a ``catmouse.env`` parallel env with the laser-dot toy and continuous actions, at the
            turret's rate.
        hz: the turret's loop rate.
        cat_policies: ``{cat_id: policy}`` with ``reset(rng)`` and ``act(world)`` (the scripted
            cats of ``catmouse.behaviours``), driven by ``catmouse.behaviours.ScriptedDriver``; or
            ``None`` for :func:`greedy_cat`.
        seed: the episode's seed (env and cats).
    """

    def __init__(self, env: Any, hz: float, cat_policies: dict | None = None, seed: int | None = 0) -> None:
        self.env, self.hz = env, float(hz)
        self.cat_ids = tuple(a for a in env.possible_agents if a.startswith("cat_"))
        self.driver = None
        if cat_policies:
            from catmouse.behaviours import ScriptedDriver

            self.driver = ScriptedDriver(env, cat_policies)
            self.driver.reset(seed=seed)
        else:
            env.reset(seed=seed)
        self._dot: tuple[float, float] | None = None
        self._t: float | None = None
        self.finished = False
        self.end_reason: str | None = None
        self.steps = 0
        self._vmax = env.config.toy_body.v_max

    @property
    def toy_start(self) -> tuple[float, float]:
        """Where the env's dot starts (the runtime pre-positions the beam there)."""
        st = self.env.world
        return float(st.x[-1]), float(st.y[-1])

    def on_dot(self, now: float, dot: tuple[float, float] | None, laser_on: bool) -> None:
        self._dot = dot if laser_on else None

    def _toy_action(self) -> tuple[float, float]:
        st = self.env.world
        if self._dot is None:  # laser off: the dot stays where it was
            return (0.0, 0.0)
        dt = 1.0 / self.hz
        ax = (self._dot[0] - st.x[-1]) / (self._vmax * dt)
        ay = (self._dot[1] - st.y[-1]) / (self._vmax * dt)
        n = math.hypot(ax, ay)
        return (ax / n, ay / n) if n > 1 else (ax, ay)

    def read(self, now: float) -> list[CatFix]:
        env = self.env
        if self._t is None:
            self._t = now
        elif not self.finished and now - self._t >= 0.5 / self.hz:
            self._t = now
            toy = self._toy_action()
            if self.driver is not None:
                _obs, _r, term, trunc, infos = self.driver.step({"mouse_0": toy})
            else:
                actions = {c: greedy_cat(env, c) for c in self.cat_ids}
                actions["mouse_0"] = toy
                _obs, _r, term, trunc, infos = env.step(actions)
            self.steps += 1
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


def make_sim_source(hz: float, *, arena: tuple[float, float], prohibited: tuple = (), seed: int | None = 0,
                    n_cats: int = 1, cat: str = "stalker", layout: str = "empty",
                    max_seconds: float = 3600.0, **env_overrides: Any) -> SimCatSource:
    """Build the ``sim`` cat source; imports the env (and pymunk) here, never at module import.

    ``cat`` names a scripted cat of ``catmouse.behaviours.SCRIPTED_CATS`` (``chaser``, ``stalker``,
    ``playmeow``), or ``greedy`` for :func:`greedy_cat`. ``prohibited`` polygons become the env's
    keep-out zones, so its prohibited-zone events match the turret's.
    """
    try:
        from catmouse.core.config import RoomConfig
        from catmouse.envs.single import parallel_env
    except ImportError as e:
        raise RuntimeError("the 'sim' cat source needs catmouse.env and its dependencies "
                           f"(pymunk): {e}") from None
    env = parallel_env(toy="dot", action_mode="continuous", control_hz=hz, physics_hz=hz, layout=layout,
                       n_cats=n_cats, max_cycles=max(1, int(round(max_seconds * hz))),
                       room=RoomConfig(width=arena[0], height=arena[1], keep_out=tuple(prohibited)),
                       **env_overrides)
    if cat == "greedy":
        return SimCatSource(env, hz, None, seed)
    try:
        from catmouse.behaviours import SCRIPTED_CATS
    except ImportError as e:
        raise RuntimeError(f"sim cat {cat!r} needs catmouse.behaviours ({e}); use cat='greedy'") from None
    if cat not in SCRIPTED_CATS:
        raise ValueError(f"sim cat {cat!r}: choose one of {sorted(SCRIPTED_CATS)} or 'greedy'")
    cats = {c: SCRIPTED_CATS[cat](env.config, c) for c in env.possible_agents if c.startswith("cat_")}
    return SimCatSource(env, hz, cats, seed)
