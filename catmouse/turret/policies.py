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
``wander`` (a seeded random walk). ``--policy run:PATH`` is a toy learned by a tabular learner
(``python -m benchmarks.run --algo qlearning|mc_control``): ``PATH`` is its run directory, its
``tables.npz`` (the self-describing Q-table file of :mod:`catmouse.qtable`) or a
``checkpoints/step_*.npz``; the toy's env observation is rebuilt from the turret's and its greedy
Q-table action becomes a dot velocity (:class:`LearnedToy`, which says how a discrete action
maps to ``(ax, ay)``). ``--policy PATH`` loads ``PATH.py`` and calls its
``make_policy(**kw)``; ``--policy pkg.module:factory`` does the same for an importable factory.
Factories receive ``dot_speed`` and ``rng`` (a ``numpy.random.Generator``) keyword arguments when
they accept them.

Nothing here imports the env, pymunk, the learners or the runner: :class:`BehaviourToy` and
:class:`LearnedToy` import what they need of ``catmouse`` when built (a learned toy loads its
tables with :mod:`catmouse.qtable`, and neither ``agents`` nor ``benchmarks``, nor the env or
pymunk; a test checks it).
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np

__all__ = ["TurretObservation", "Policy", "ScriptedDot", "AimPolicy", "BehaviourToy", "LearnedToy", "SCRIPTED",
           "load_policy", "unit_action"]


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


class AimPolicy:
    """Calibration aiming (the web console): the dot goes to :attr:`point` at full speed and
    stays there; it holds still while :attr:`point` is ``None``. Another thread sets the point."""

    def __init__(self) -> None:
        self.point: tuple[float, float] | None = None

    def act(self, obs: TurretObservation) -> tuple[float, float]:
        p = self.point
        return (0.0, 0.0) if p is None else _toward(obs, *p)


def _behaviour_toys() -> dict:
    try:
        from catmouse.behaviours import SCRIPTED_TOYS
    except ImportError:
        return {}
    return SCRIPTED_TOYS


class _WorldFromObs:
    """Rebuilds a :class:`catmouse.state.WorldState` from turret observations, tick by tick.

    The cats (in ``ids`` order) at their tracked positions and velocities, each heading from its
    motion (kept while it moves slower than 0.05 m/s); an unseen cat where it was last seen (the
    room's centre before that), standing still. The toy is the last agent, at the runtime's floor
    target, with the target's motion over the last tick as its velocity (0 on the first tick).
    Tiredness 0, interest 1, not engaged, no furniture: the turret tracks none of these.
    """

    def __init__(self, ids) -> None:
        self.ids = list(ids)
        self._last: dict[str, tuple[float, float, float]] = {}
        self._prev_target: tuple[float, float] | None = None

    def world(self, obs: TurretObservation):
        from catmouse.state import WorldState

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
        return WorldState(
            x=xs + [tx], y=ys + [ty], vx=vxs + [(tx - px) / obs.dt], vy=vys + [(ty - py) / obs.dt],
            level_x=[0] * (n + 1), level_y=[0] * (n + 1), heading=heads, tiredness=[0.0] * n, interest=[1.0] * n,
            engaged=[False] * n, since_engaged=[0.0] * n, shapes=())


def unit_action(vx: float, vy: float, speed: float) -> tuple[float, float]:
    """A velocity (m/s) as the action of a dot moving at `speed` m/s at magnitude 1, its length
    capped at 1 (so a velocity faster than `speed` keeps its direction at `speed`)."""
    ax, ay = float(vx) / speed, float(vy) / speed
    m = math.hypot(ax, ay)
    return (ax / m, ay / m) if m > 1.0 else (ax, ay)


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

    def _build(self, obs: TurretObservation) -> None:
        from catmouse.behaviours import SCRIPTED_TOYS
        from catmouse.config import RoomConfig, make_config

        hz = 1.0 / obs.dt
        self.ids = sorted(obs.cats)
        self._rebuild = _WorldFromObs(self.ids)
        self.config = make_config(toy="dot", action_mode="continuous", control_hz=hz, physics_hz=hz, layout="empty",
                                  n_cats=len(self.ids), room=RoomConfig(width=obs.arena[0], height=obs.arena[1]))
        self.policy = SCRIPTED_TOYS[self.name](self.config, "mouse_0", **self.params)
        self.policy.reset(self.rng)
        self.vmax = self.config.toy_body.v_max

    def act(self, obs: TurretObservation) -> tuple[float, float]:
        if self.policy is None:
            self._build(obs)
        a = self.policy.act(self._rebuild.world(obs))
        return unit_action(float(a[0]) * self.vmax, float(a[1]) * self.vmax, self.dot_speed)


class LearnedToy:
    """A toy learned by a tabular learner (``python -m benchmarks.run --algo qlearning|mc_control``)
    driving the dot: ``--policy run:PATH``.

    ``PATH`` is a run directory (``runs/<task>/<algo>/seed_<n>``: its ``tables.npz``), a Q-table
    file (``tables.npz``), or one of a run's ``checkpoints/step_*.npz`` (the Q table at that point
    of training). The file is read through :mod:`catmouse.qtable`, the self-describing Q-table
    format: it names its agents, its discretiser and the env config it was learned in, so
    nothing of the learners or the runner is imported. Any problem (no such path, not a Q-table
    file, no table for the toy, a table of the wrong shape, an env the turret cannot observe) is
    a ``ValueError`` that says which.

    **What the toy sees.** At each decision the toy's observation of the task's env is rebuilt
    from the turret's observation: a :class:`catmouse.state.WorldState` (as :class:`BehaviourToy`
    does: the cats' tracked positions and velocities; the toy at the runtime's floor target,
    moving as the target moved over the last tick) passed to the env's own observation function
    (:func:`catmouse.observations.kinematic_all`) and range sensors
    (:func:`catmouse.sensors.ray_distances`), for the task's config with the turret's room size,
    the tracked cats and no furniture (the turret knows none: the range sensors see the walls
    only). The observation is float32, as the env returns it, and the run's own greedy policy
    (:class:`catmouse.qtable.QTablePolicy`, ``eval_epsilon`` forced to 0; ties broken at random
    from ``rng``) picks the action from it. Only ``kinematic`` tasks can be rebuilt
    (``playmeow`` observations need the cats' engagement, which the turret does not track).

    **Rate.** The toy decides at the task's control rate (10 Hz on the committed tasks): every
    ``round(1 / (dt · control_hz))`` ticks (at least every tick), holding its velocity between.

    **Actions.** A discrete-action task's index ``i`` is *not* a direction: as in the env
    (:data:`catmouse.rules.DISCRETE_ACTIONS`) it changes the toy's velocity level per axis by
    ``(i % 3 − 1, i // 3 − 1)``, levels clamped to −2…2 (:func:`catmouse.rules.next_level`), and
    the commanded velocity is ``level · v_max / 2`` with its length capped at ``v_max``
    (:func:`catmouse.rules.target_velocity_discrete`; ``v_max`` of the task's toy body, 1.5 m/s
    for the mouse). The toy keeps its levels (from 0 at the start of the session) exactly as the
    env would. On a continuous-action task index ``i`` is the movement vector
    ``DISCRETE_ACTIONS[i]`` at full speed (:func:`catmouse.rules.target_velocity_continuous`).
    Either way the turret action is that velocity in m/s divided by the runtime's ``dot_speed``
    (length capped at 1): the dot moves at the speeds the toy learned with, never faster than
    ``dot_speed`` — a mouse-trained toy tops out at 1.5 m/s, an action of length 0.375 at the
    default 4 m/s. The dot has no acceleration limit (the mouse's 6 m/s² is not modelled).
    """

    agent = "mouse_0"

    def __init__(self, path: str | os.PathLike, rng: np.random.Generator | None = None,
                 dot_speed: float = 4.0) -> None:
        self.path = Path(path)
        self.dot_speed = float(dot_speed)
        q = _load_q_tables(self.path, self.agent)
        self.table_file, self.table, self.discretize_kwargs = q.path, q.tables[self.agent], q.discretize
        folder = q.path.parent
        self.run_dir = self.path if self.path.is_dir() else (folder.parent if folder.name == "checkpoints" else folder)
        self.task_config = q.env_config
        self.algo, self.task_name, self.seed = q.meta.get("algo"), q.meta.get("task"), q.meta.get("seed")
        self.continuous = self.task_config.action_mode == "continuous"
        self.config = None
        self._rebuild = None
        self.reset(int(rng.integers(2**32)) if isinstance(rng, np.random.Generator) else 0)

    # ------------------------------------------------------------------ setup
    def reset(self, seed: int) -> None:
        """A new session: velocity levels 0, the decision clock at 0, tie-breaking reseeded."""
        self._seed = int(seed)
        self.level = (0, 0)
        self.last_action = None
        self.velocity = (0.0, 0.0)
        self._tick = 0
        self._history = None
        if self.config is not None:
            self.greedy.reset(self._seed)

    def prepare(self, arena: tuple[float, float], n_cats: int, dt: float) -> None:
        """The env config the toy's observation is rebuilt for: the task's, in a room of
        `arena` (m) with `n_cats` cats and no furniture, decided every ``round(1/(dt·control_hz))``
        ticks of `dt` s. :meth:`act` calls it on the first observation."""
        from catmouse.config import RoomConfig, make_config
        from catmouse.params import Params
        from catmouse.qtable import QTablePolicy

        self.config = cfg = make_config(self.task_config, layout="empty", n_cats=int(n_cats),
                                        room=RoomConfig(width=float(arena[0]), height=float(arena[1])))
        self.params = Params.of(cfg)
        self.toy_vmax = cfg.toy_body.v_max
        self.every = max(1, int(round(1.0 / (float(dt) * cfg.control_hz))))
        self.greedy = QTablePolicy(cfg, {self.agent: self.table}, self.discretize_kwargs, eval_epsilon=0.0)
        self.greedy.reset(self._seed)

    # ------------------------------------------------------------------ acting
    def env_observation(self, world) -> np.ndarray:
        """The toy's observation of the env (``obs["mouse_0"]``, float32, window-stacked) in `world`."""
        from catmouse.observations import as_array, kinematic_all, obs_size
        from catmouse.sensors import ray_distances

        cfg, p = self.config, self.params
        rays = [ray_distances(world.x[i], world.y[i], (), (), p.width, p.height) for i in range(cfg.n_cats + 1)]
        flat = kinematic_all(world, rays, p)
        vec = as_array(flat[-obs_size(p, cfg.n_cats):])  # the toy's comes last
        k = cfg.obs.window
        if k == 1:
            return vec
        if self._history is None:
            self._history = [vec] * k
        else:
            self._history = self._history[1:] + [vec]
        return np.concatenate(self._history)

    def decide(self, world) -> tuple[float, float]:
        """One decision in `world`: the greedy action on the rebuilt observation; returns the
        commanded velocity (m/s). ``last_action`` is the table's action (index or vector)."""
        from catmouse.rules import DISCRETE_ACTIONS, next_level, target_velocity_continuous, target_velocity_discrete

        a = self.greedy.act({self.agent: self.env_observation(world)})[self.agent]
        self.last_action = a
        if self.continuous:
            vx, vy = target_velocity_continuous(float(a[0]), float(a[1]), self.toy_vmax)
        else:
            dx, dy = DISCRETE_ACTIONS[int(a)]
            self.level = (int(next_level(self.level[0], dx)), int(next_level(self.level[1], dy)))
            vx, vy = target_velocity_discrete(self.level[0], self.level[1], self.toy_vmax)
        self.velocity = (float(vx), float(vy))
        return self.velocity

    def act_world(self, world) -> tuple[float, float]:
        """The toy's velocity (m/s) this tick: a new decision every ``every`` ticks, else the last."""
        if self._tick % self.every == 0:
            self.decide(world)
        self._tick += 1
        return self.velocity

    def act(self, obs: TurretObservation) -> tuple[float, float]:
        if self.config is None:
            self.prepare(obs.arena, len(obs.cats), obs.dt)
            self._rebuild = _WorldFromObs(sorted(obs.cats))
        world = self._rebuild.world(obs)
        vx, vy = self.act_world(world)
        return unit_action(vx, vy, obs.dot_speed)

    def describe(self) -> dict:
        return {"policy": f"run:{self.path}", "run_dir": str(self.run_dir), "algo": self.algo, "seed": self.seed,
                "task": self.task_name, "table": str(self.table_file)}


def _load_q_tables(path: Path, agent: str):
    """The Q tables of ``--policy run:PATH`` (a run directory, a Q-table file or a checkpoint),
    checked for the toy and for an env the turret can observe."""
    from catmouse.qtable import read_q_tables

    where = f"--policy run:{path}"
    if not path.exists():
        raise ValueError(f"{where}: {path} does not exist (give a run directory of `python -m benchmarks.run`, "
                         "e.g. results/toy_vs_stalker-v0/qlearning/seed_0, or a .npz inside one)")
    if path.is_dir():
        table_file = path / "tables.npz"
        if not table_file.exists():
            why = ("an unfinished run? give one of its checkpoints/step_*.npz, or a scripted toy's run: use "
                   "--policy scripted:NAME" if (path / "config.json").exists() else "not a run directory")
            raise ValueError(f"{where}: {path} has no tables.npz ({why})")
    elif path.suffix == ".npz":
        table_file = path
    else:
        raise ValueError(f"{where}: {path} is neither a run directory nor a .npz (tables.npz or checkpoints/step_*.npz)")
    try:
        q = read_q_tables(table_file)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    if agent not in q.tables:
        raise ValueError(f"{where}: {table_file} has Q tables for {sorted(q.tables)} but none for the toy {agent}: "
                         "a run of a different agent")
    if q.env_config.obs.mode != "kinematic":
        raise ValueError(f"{where}: the tables were learned with obs_mode={q.env_config.obs.mode!r}; the turret "
                         "rebuilds only kinematic observations (playmeow ones need the cats' engagement, which it "
                         "does not track)")
    return q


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


_SPECS = "scripted:NAME, builtin:NAME, run:DIR (a benchmark runner's run), a .py file or module:factory"


def load_policy(spec: str, *, rng: np.random.Generator, dot_speed: float = 4.0) -> Policy:
    """``scripted:NAME``, ``builtin:NAME``, ``run:DIR`` (:class:`LearnedToy`), a ``.py`` file with
    ``make_policy()``, or ``module:factory``."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"--policy must be {_SPECS}, got {spec!r}")
    if spec.startswith("run:"):
        path = spec.split(":", 1)[1]
        if not path:
            raise ValueError("--policy run:DIR needs a run directory, "
                             "e.g. run:results/toy_vs_stalker-v0/qlearning/seed_0")
        return LearnedToy(path, rng=rng, dot_speed=dot_speed)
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
    raise ValueError(f"--policy must be {_SPECS}, got {spec!r}")
