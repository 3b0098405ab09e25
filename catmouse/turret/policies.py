"""Dot policies for the turret runtime: ``Policy.act(obs) -> (ax, ay)``.

The action is the env's continuous toy action: a normalised movement vector in ``[−1, 1]²``,
scaled by the runtime's ``dot_speed`` (m/s, default 4.0 = the env's laser-dot ``v_max``). The
runtime integrates it into a floor target, which the safety layer then checks. Values outside
``[−1, 1]`` are clipped; a non-finite action is a non-finite input (the safety layer stops).

``--policy scripted:NAME`` is a scripted toy of ``catmouse.behaviours`` (``still``,
``random_walk``, ``circle``, ``figure8``, ``run_away``: the "programmed behaviours" of both
papers), run on a world state rebuilt from the turret's observation (:class:`BehaviourToy`).
``--policy builtin:NAME`` (and ``scripted:NAME`` for a name the behaviours do not have) is one of
this module's minimal dots, which need nothing but numpy: ``still``, ``circle``, ``figure8``,
``runaway`` (keeps about 0.8 m from the nearest cat, sliding along a keep-away circle) and
``wander`` (a seeded random walk). ``--policy PATH`` loads ``PATH.py`` and calls its
``make_policy(**kw)``; ``--policy pkg.module:factory`` does the same for an importable factory.
Factories receive ``dot_speed`` and ``rng`` (a ``numpy.random.Generator``) keyword arguments when
they accept them.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np

__all__ = ["TurretObservation", "Policy", "ScriptedDot", "BehaviourToy", "SCRIPTED", "load_policy"]


@dataclass(frozen=True)
class TurretObservation:
    """What a dot policy sees each tick.

    Attributes:
        t: seconds since the session started.
        dt: the control period (s).
        dot: where the dot is (m): the beam of the servos' actual angles when the backend knows
            them, else of the commanded ones.
        target: the floor target the runtime is steering (the safety layer's last allowed point).
        laser_on: whether the laser was on last tick.
        cats: per cat id, ``(x, y, vx, vy)`` (m, m/s) from the tracker, ``None`` while unseen.
        arena: ``(width, height)`` of the room (m).
        dot_speed: m/s of dot motion at action magnitude 1.
    """

    t: float
    dt: float
    dot: tuple[float, float]
    target: tuple[float, float]
    laser_on: bool
    cats: dict[str, tuple[float, float, float, float] | None]
    arena: tuple[float, float]
    dot_speed: float


class Policy(Protocol):
    def act(self, obs: TurretObservation) -> Any: ...


def _toward(obs: TurretObservation, px: float, py: float) -> tuple[float, float]:
    """The action that moves the target onto ``(px, py)`` within one tick (clipped to [−1, 1])."""
    k = 1.0 / (obs.dot_speed * obs.dt)
    ax, ay = (px - obs.target[0]) * k, (py - obs.target[1]) * k
    n = math.hypot(ax, ay)
    return (ax / n, ay / n) if n > 1.0 else (ax, ay)


class ScriptedDot:
    """A scripted dot; ``kind`` is one of :data:`SCRIPTED`."""

    def __init__(self, kind: str, rng: np.random.Generator | None = None, period: float = 12.0,
                 keep_away: float = 0.8) -> None:
        if kind not in SCRIPTED:
            raise ValueError(f"unknown scripted policy {kind!r}; choose one of {sorted(SCRIPTED)}")
        if kind == "wander" and rng is None:
            raise ValueError("scripted:wander needs an rng (numpy.random.Generator)")
        self.kind, self.rng, self.period, self.keep_away = kind, rng, float(period), float(keep_away)
        self._heading = 0.0

    def act(self, obs: TurretObservation) -> tuple[float, float]:
        w, h = obs.arena
        cx, cy = 0.5 * w, 0.5 * h
        om = 2 * math.pi / self.period
        t = obs.t + obs.dt
        if self.kind == "still":
            return 0.0, 0.0
        if self.kind == "circle":
            r = 0.3 * min(w, h)
            return _toward(obs, cx + r * math.cos(om * t), cy + r * math.sin(om * t))
        if self.kind == "figure8":
            return _toward(obs, cx + 0.35 * w * math.sin(om * t), cy + 0.3 * h * math.sin(2 * om * t))
        if self.kind == "wander":
            self._heading += float(self.rng.normal(0.0, 0.6)) * math.sqrt(obs.dt)
            # steer back toward the middle near the walls
            tx, ty = obs.target
            if not (0.3 < tx < w - 0.3 and 0.3 < ty < h - 0.3):
                self._heading = math.atan2(cy - ty, cx - tx)
            s = 0.25
            return s * math.cos(self._heading), s * math.sin(self._heading)
        # runaway
        seen = [c for c in obs.cats.values() if c is not None]
        if not seen:
            return _toward(obs, cx, cy)
        tx, ty = obs.target
        cat = min(seen, key=lambda c: math.hypot(c[0] - tx, c[1] - ty))
        dx, dy = tx - cat[0], ty - cat[1]
        # slide along the keep-away circle around the cat at ~0.6 m/s
        ang = math.atan2(dy, dx) + 0.6 * obs.dt / self.keep_away
        px = cat[0] + self.keep_away * math.cos(ang)
        py = cat[1] + self.keep_away * math.sin(ang)
        return _toward(obs, min(max(px, 0.1), w - 0.1), min(max(py, 0.1), h - 0.1))


SCRIPTED = frozenset({"still", "circle", "figure8", "runaway", "wander"})


def _behaviour_toys() -> dict:
    try:
        from catmouse.behaviours import SCRIPTED_TOYS
    except ImportError:
        return {}
    return SCRIPTED_TOYS


class BehaviourToy:
    """A scripted toy of ``catmouse.behaviours`` driving the dot.

    Each tick it rebuilds a :class:`catmouse.state.WorldState` from the observation (the cats'
    tracked positions and velocities, headings from their motion; the toy at the runtime's floor
    target) for an env config of the turret's room and rate (laser dot, continuous actions), asks
    the toy for its action and rescales it from the env's dot ``v_max`` to the runtime's
    ``dot_speed``. The config is built on the first observation (room size, rate, number of cats).
    """

    def __init__(self, name: str, rng: np.random.Generator, dot_speed: float = 4.0, **params: Any) -> None:
        toys = _behaviour_toys()
        if name not in toys:
            raise ValueError(f"unknown scripted toy {name!r}; catmouse.behaviours has {sorted(toys)}")
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"BehaviourToy needs a numpy Generator, got {rng!r}")
        self.name, self.rng, self.dot_speed, self.params = name, rng, float(dot_speed), params
        self.policy = None
        self._last: dict[str, tuple[float, float, float]] = {}
        self._prev_target: tuple[float, float] | None = None

    def _build(self, obs: TurretObservation) -> None:
        from catmouse.behaviours import SCRIPTED_TOYS
        from catmouse.config import RoomConfig, make_config

        hz = 1.0 / obs.dt
        self.ids = sorted(obs.cats)
        self.config = make_config(toy="dot", action_mode="continuous", control_hz=hz, physics_hz=hz, layout="empty",
                                  n_cats=len(self.ids), room=RoomConfig(width=obs.arena[0], height=obs.arena[1]))
        self.policy = SCRIPTED_TOYS[self.name](self.config, "mouse_0", **self.params)
        self.policy.reset(self.rng)
        self.vmax = self.config.toy_body.v_max

    def act(self, obs: TurretObservation) -> tuple[float, float]:
        from catmouse.state import WorldState

        if self.policy is None:
            self._build(obs)
        n = len(self.ids)
        xs, ys, vxs, vys, heads = [], [], [], [], []
        for cid in self.ids:
            c = obs.cats.get(cid)
            if c is None:  # unseen: where it was last (the laser is off meanwhile anyway)
                x, y, h = self._last.get(cid, (0.5 * obs.arena[0], 0.5 * obs.arena[1], 0.0))
                vx = vy = 0.0
            else:
                x, y, vx, vy = c
                h = math.atan2(vy, vx) if math.hypot(vx, vy) > 0.05 else self._last.get(cid, (0, 0, 0.0))[2]
            self._last[cid] = (x, y, h)
            xs.append(x), ys.append(y), vxs.append(vx), vys.append(vy), heads.append(h)
        tx, ty = obs.target
        px, py = self._prev_target if self._prev_target is not None else (tx, ty)
        self._prev_target = (tx, ty)
        world = WorldState(
            x=xs + [tx], y=ys + [ty], vx=vxs + [(tx - px) / obs.dt], vy=vys + [(ty - py) / obs.dt],
            level_x=[0] * (n + 1), level_y=[0] * (n + 1), heading=heads, tiredness=[0.0] * n, interest=[1.0] * n,
            engaged=[False] * n, since_engaged=[0.0] * n, shapes=())
        a = self.policy.act(world)
        ax, ay = float(a[0]) * self.vmax / self.dot_speed, float(a[1]) * self.vmax / self.dot_speed
        m = math.hypot(ax, ay)
        return (ax / m, ay / m) if m > 1.0 else (ax, ay)


def _call_factory(factory: Callable, where: str, **kw) -> Policy:
    try:
        params = inspect.signature(factory).parameters
        accepts_any = any(p.kind == p.VAR_KEYWORD for p in params.values())
        kw = {k: v for k, v in kw.items() if accepts_any or k in params}
    except (TypeError, ValueError):
        kw = {}
    policy = factory(**kw)
    if not callable(getattr(policy, "act", None)):
        raise ValueError(f"policy {where}: the factory returned {type(policy).__name__}, which has no act(obs) method")
    return policy


def load_policy(spec: str, *, rng: np.random.Generator, dot_speed: float = 4.0) -> Policy:
    """``scripted:NAME`` (built in), a ``.py`` file with ``make_policy()``, or ``module:factory``."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"--policy must be scripted:NAME, a .py file or module:factory, got {spec!r}")
    if spec.startswith("builtin:"):
        return ScriptedDot(spec.split(":", 1)[1], rng=rng)
    if spec.startswith("scripted:"):
        name = spec.split(":", 1)[1]
        toys = _behaviour_toys()
        if name in toys:
            return BehaviourToy(name, rng=rng, dot_speed=dot_speed)
        if name in SCRIPTED:
            return ScriptedDot(name, rng=rng)
        raise ValueError(f"unknown scripted policy {name!r}; choose one of {sorted(set(toys) | SCRIPTED)}")
    p = Path(spec)
    if p.suffix == ".py":
        if not p.exists():
            raise ValueError(f"policy file {p} does not exist")
        modspec = importlib.util.spec_from_file_location(f"catmouse_turret_policy_{p.stem}", p)
        mod = importlib.util.module_from_spec(modspec)
        modspec.loader.exec_module(mod)
        factory = getattr(mod, "make_policy", None)
        if factory is None:
            raise ValueError(f"policy file {p} defines no make_policy()")
        return _call_factory(factory, spec, rng=rng, dot_speed=dot_speed)
    if ":" in spec:
        modname, attr = spec.split(":", 1)
        try:
            mod = importlib.import_module(modname)
        except ImportError as e:
            raise ValueError(f"policy {spec}: cannot import {modname!r}: {e}") from None
        factory = getattr(mod, attr, None)
        if factory is None:
            raise ValueError(f"policy {spec}: {modname} has no {attr!r}")
        return _call_factory(factory, spec, rng=rng, dot_speed=dot_speed)
    raise ValueError(f"--policy must be scripted:NAME, a .py file or module:factory, got {spec!r}")
