"""Dot policies for the turret runtime: ``Policy.act(obs) -> (ax, ay)``.

The action is the env's continuous toy action: a normalised movement vector in ``[−1, 1]²``,
scaled by the runtime's ``dot_speed`` (m/s, default 4.0 = the env's laser-dot ``v_max``). The
runtime integrates it into a floor target, which the safety layer then checks. Values outside
``[−1, 1]`` are clipped; a non-finite action is a non-finite input (the safety layer stops).

Every ``--policy`` name is in one namespace (:data:`POLICY_NAMES`, listed by ``--help``):

* ``scripted:NAME``: a scripted toy of ``catmouse.behaviours`` (``still``, ``random_walk``,
  ``circle``, ``figure8``, ``run_away``: the "programmed behaviours" of both papers and the
  benchmark's scripted rows), run on a world state rebuilt from the turret's observation
  (:class:`BehaviourToy`).
* ``builtin:NAME``: one of this module's minimal dots, which need nothing but numpy
  (:class:`ScriptedDot`): ``still``, ``circle``, ``figure8``, ``keep_away`` (keeps about 0.8 m
  from the nearest cat, sliding along a keep-away circle) and ``wander`` (a seeded random walk).
* ``run:PATH``: a toy learned by ``python -m benchmarks.run``; its env observation is rebuilt
  from the turret's (``kinematic`` and ``playmeow`` observations alike) and its action becomes a
  dot velocity. A tabular learner's (``qlearning``, ``mc_control``; :class:`LearnedToy`):
  ``PATH`` is its run directory, its ``tables.npz`` (the self-describing Q-table file of
  :mod:`catmouse.learning.qtable`) or a ``checkpoints/step_*.npz``. A deep learner's (``ppo``, ``bc``,
  ``bc_ppo``, ``dqn``; :class:`NetworkToy`): ``PATH`` is its run directory (``policy.pt``,
  ``policy.json``, ``config.json``); ``run:PATH#mean`` plays the policy's mean action,
  ``run:PATH#sample`` samples it, and plain ``run:PATH`` acts as the run's own evaluation did.
* ``PATH.py``: the file's ``make_policy(**kw)``; ``pkg.module:factory``: that factory. Factories
  receive ``dot_speed`` and ``rng`` (a ``numpy.random.Generator``) keyword arguments when they
  accept them.

The old spellings ``builtin:runaway``, ``scripted:runaway`` (now ``builtin:keep_away``) and
``scripted:wander`` (now ``builtin:wander``) still load, with a logged deprecation warning
(:data:`DEPRECATED_NAMES`).

Nothing here imports the env, pymunk, the learners or the runner: :class:`BehaviourToy`,
:class:`LearnedToy` and :class:`NetworkToy` import what they need of ``catmouse`` when built (a
tabular toy loads its tables with :mod:`catmouse.learning.qtable`; a deep one imports torch, only then,
and rebuilds its networks from the run's own description; neither imports ``agents``,
``benchmarks``, the env or pymunk; a test checks it).
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable, Protocol

import numpy as np

__all__ = ["TurretObservation", "Policy", "ScriptedDot", "AimPolicy", "BehaviourToy", "LearnedToy",
           "NetworkToy", "SCRIPTED", "POLICY_NAMES", "DEPRECATED_NAMES", "load_policy",
           "policy_help", "unit_action"]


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
        kind = "keep_away" if kind == "runaway" else kind  # the old name
        if kind not in SCRIPTED:
            raise ValueError(f"unknown scripted policy {kind!r}; choose one of {sorted(SCRIPTED)}")
        if kind == "wander" and rng is None:
            raise ValueError("builtin:wander needs an rng (numpy.random.Generator)")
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
        # keep_away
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


SCRIPTED = frozenset({"still", "circle", "figure8", "keep_away", "wander"})
"""The kinds of :class:`ScriptedDot` (``builtin:NAME``; ``"runaway"`` is taken as ``"keep_away"``)."""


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
    """Rebuilds a :class:`catmouse.core.state.WorldState` from turret observations, tick by tick.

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
        from catmouse.core.state import WorldState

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
            level_x=[0] * (n + 1), level_y=[0] * (n + 1), heading=heads, tiredness=[0.0] * n,
            interest=[1.0] * n, engaged=[False] * n, since_engaged=[0.0] * n, shapes=())


def unit_action(vx: float, vy: float, speed: float) -> tuple[float, float]:
    """A velocity (m/s) as the action of a dot moving at `speed` m/s at magnitude 1, its length
    capped at 1 (so a velocity faster than `speed` keeps its direction at `speed`)."""
    ax, ay = float(vx) / speed, float(vy) / speed
    m = math.hypot(ax, ay)
    return (ax / m, ay / m) if m > 1.0 else (ax, ay)


class BehaviourToy:
    """A scripted toy of ``catmouse.behaviours`` driving the dot.

    Each tick it rebuilds a :class:`catmouse.core.state.WorldState` from the observation (the cats'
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
        from catmouse.core.config import RoomConfig, make_config

        hz = 1.0 / obs.dt
        self.ids = sorted(obs.cats)
        self._rebuild = _WorldFromObs(self.ids)
        self.config = make_config(toy="dot", action_mode="continuous", control_hz=hz, physics_hz=hz,
                                  layout="empty", n_cats=len(self.ids),
                                  room=RoomConfig(width=obs.arena[0], height=obs.arena[1]))
        self.policy = SCRIPTED_TOYS[self.name](self.config, "mouse_0", **self.params)
        self.policy.reset(self.rng)
        self.vmax = self.config.toy_body.v_max

    def act(self, obs: TurretObservation) -> tuple[float, float]:
        if self.policy is None:
            self._build(obs)
        a = self.policy.act(self._rebuild.world(obs))
        return unit_action(float(a[0]) * self.vmax, float(a[1]) * self.vmax, self.dot_speed)


class _CatEngagement:
    """The cats' heading, engagement indicator and time since their last engagement, evolved by
    the env's own rule (:func:`catmouse.core.rules.cat_rules`) from what the turret sees.

    One :meth:`update` a decision (the task's control period ``p.dt``), on a world state whose
    cats are the tracked ones (position, velocity) and whose toy is the dot. The first update
    starts the session as the env's reset does (not engaged, the time since engagement at its
    cap) with each heading where the env's cat would turn to: along its motion when it moves
    faster than ``sedentary_speed``, else at the dot (the env draws the first heading at
    random; the rule turns it at most ``turn_rate`` rad/s, so after at most π / turn_rate s —
    0.5 s on the committed tasks — both point the same way). Interest, which the turret cannot
    observe, is taken as 1, the env's value for a cat without an interest model: an engaged
    indicator differs from the env's only while a cat with an interest model (the stalker) is
    within ``engaged_distance`` of the dot with its interest at or below ``interested_above``.
    """

    def __init__(self, p) -> None:
        self.p = p
        n = p.n_cats
        self.heading = [0.0] * n
        self.engaged = [False] * n
        self.since_engaged = [p.since_engaged_max] * n
        self.started = False

    def update(self, world) -> None:
        from catmouse.core.rules import cat_rules

        p, n = self.p, self.p.n_cats
        tx, ty = world.x[n], world.y[n]
        for c in range(n):
            x, y, vx, vy = world.x[c], world.y[c], world.vx[c], world.vy[c]
            if not self.started:
                moving = math.hypot(vx, vy) > p.sedentary_speed
                self.heading[c] = math.atan2(vy, vx) if moving else math.atan2(ty - y, tx - x)
                continue
            r = cat_rules(p, self.heading[c], 0.0, self.since_engaged[c], 1.0, x, y, vx, vy, False, tx, ty)
            self.heading[c], self.since_engaged[c], self.engaged[c] = r.heading, r.since_engaged, r.engaged
        self.started = True


class _RebuiltToy:
    """What a learned toy driving the dot shares, whatever learned it (:class:`LearnedToy`,
    :class:`NetworkToy`): the env config it is rebuilt for, the env observation rebuilt from the
    turret's (``kinematic`` or ``playmeow``), decisions at the task's rate, and the conversion of
    the task's action to a dot velocity. Subclasses set ``task_config`` and pick the action
    (:meth:`_pick`, after :meth:`_setup` and :meth:`_reseed`)."""

    agent = "mouse_0"
    task_config = None

    def _start(self, rng, dot_speed: float) -> None:
        self.dot_speed = float(dot_speed)
        self.continuous = self.task_config.action_mode == "continuous"
        self.config = None
        self._rebuild = None
        self.reset(int(rng.integers(2**32)) if isinstance(rng, np.random.Generator) else 0)

    # ------------------------------------------------------------------ setup
    def reset(self, seed: int) -> None:
        """A new session: velocity levels 0, the decision clock at 0, the observation window and
        the cats' engagement restarted, the action's random draws reseeded."""
        self._seed = int(seed)
        self.level = (0, 0)
        self.last_action = None
        self.last_obs = None
        self.velocity = (0.0, 0.0)
        self._tick = 0
        self._history = None
        if self.config is not None:
            self._cats = _CatEngagement(self.params)
            self._reseed(self._seed)

    def prepare(self, arena: tuple[float, float], n_cats: int, dt: float) -> None:
        """The env config the toy's observation is rebuilt for: the task's, in a room of
        `arena` (m) with `n_cats` cats and no furniture, decided every ``round(1/(dt·control_hz))``
        ticks of `dt` s. :meth:`act` calls it on the first observation."""
        from catmouse.core.config import RoomConfig, make_config
        from catmouse.core.params import Params

        self.config = cfg = make_config(self.task_config, layout="empty", n_cats=int(n_cats),
                                        room=RoomConfig(width=float(arena[0]), height=float(arena[1])))
        self.params = Params.of(cfg)
        self.toy_vmax = cfg.toy_body.v_max
        self.every = max(1, int(round(1.0 / (float(dt) * cfg.control_hz))))
        self._setup(cfg)
        self._cats = _CatEngagement(self.params)
        self._reseed(self._seed)

    def _setup(self, cfg) -> None:
        """Build what picks the action for the env config `cfg` (the task's, in the turret's room)."""

    def _reseed(self, seed: int) -> None:
        """Reseed the action's random draws."""

    def _pick(self, obs: np.ndarray):
        """The task's action (an index or an ``(ax, ay)`` vector) for the env observation `obs`."""
        raise NotImplementedError

    # ------------------------------------------------------------------ acting
    def env_observation(self, world) -> np.ndarray:
        """The toy's observation of the env (``obs["mouse_0"]``, float32, window-stacked) in
        `world`, the next one of the session: it pushes the window on and (``playmeow``) updates
        the cats' engagement (:class:`_CatEngagement`; the world's own heading, engagement and
        tiredness are not read)."""
        from catmouse.core.observations import as_array, kinematic_all, obs_size, playmeow_all
        from catmouse.core.sensors import ray_distances

        cfg, p = self.config, self.params
        if p.kinematic:
            rays = [ray_distances(world.x[i], world.y[i], (), (), p.width, p.height)
                    for i in range(cfg.n_cats + 1)]
            flat = kinematic_all(world, rays, p)
        else:
            cats = self._cats
            cats.update(world)
            flat = playmeow_all(SimpleNamespace(x=world.x, y=world.y, vx=world.vx, vy=world.vy,
                                                engaged=cats.engaged, since_engaged=cats.since_engaged,
                                                tiredness=[0.0] * cfg.n_cats), p)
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
        """One decision in `world`: the action on the rebuilt observation (kept as ``last_obs``);
        returns the commanded velocity (m/s). ``last_action`` is the task's action (index or vector)."""
        from catmouse.core.rules import (DISCRETE_ACTIONS, next_level, target_velocity_continuous,
                                         target_velocity_discrete)

        self.last_obs = self.env_observation(world)
        a = self._pick(self.last_obs)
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


class LearnedToy(_RebuiltToy):
    """A toy learned by a tabular learner (``python -m benchmarks.run --algo qlearning|mc_control``)
    driving the dot: ``--policy run:PATH``.

    ``PATH`` is a run directory (``runs/<task>/<algo>/seed_<n>``: its ``tables.npz``), a Q-table
    file (``tables.npz``), or one of a run's ``checkpoints/step_*.npz`` (the Q table at that point
    of training). The file is read through :mod:`catmouse.learning.qtable`, the self-describing Q-table
    format: it names its agents, its discretiser and the env config it was learned in, so
    nothing of the learners or the runner is imported. Any problem (no such path, not a Q-table
    file, no table for the toy, a table of the wrong shape) is a ``ValueError`` that says which.

    **What the toy sees.** At each decision the toy's observation of the task's env is rebuilt
    from the turret's observation: a :class:`catmouse.core.state.WorldState` (as :class:`BehaviourToy`
    does: the cats' tracked positions and velocities; the toy at the runtime's floor target,
    moving as the target moved over the last tick) passed to the env's own observation functions
    for the task's config with the turret's room size, the tracked cats and no furniture (the
    turret knows none). ``kinematic``: :func:`catmouse.core.observations.kinematic_all` and the range
    sensors (:func:`catmouse.core.sensors.ray_distances`, which see the walls only); the cats' headings
    from their motion and tiredness 0. ``playmeow``: :func:`catmouse.core.observations.playmeow_all`,
    with each cat's engagement indicator and time since engagement evolved by the env's rule from
    the tracked cat and the dot (:class:`_CatEngagement`, which says where it can differ from the
    env's). The observation is float32, as the env returns it, and the run's own greedy policy
    (:class:`catmouse.learning.qtable.QTablePolicy`, ``eval_epsilon`` forced to 0; ties broken at random
    from ``rng``) picks the action from it.

    **Rate.** The toy decides at the task's control rate (10 Hz on the committed tasks): every
    ``round(1 / (dt · control_hz))`` ticks (at least every tick), holding its velocity between.

    **Actions.** A discrete-action task's index ``i`` is *not* a direction: as in the env
    (:data:`catmouse.core.rules.DISCRETE_ACTIONS`) it changes the toy's velocity level per axis by
    ``(i % 3 − 1, i // 3 − 1)``, levels clamped to −2…2 (:func:`catmouse.core.rules.next_level`), and
    the commanded velocity is ``level · v_max / 2`` with its length capped at ``v_max``
    (:func:`catmouse.core.rules.target_velocity_discrete`; ``v_max`` of the task's toy body, 1.5 m/s
    for the mouse). The toy keeps its levels (from 0 at the start of the session) exactly as the
    env would. On a continuous-action task index ``i`` is the movement vector
    ``DISCRETE_ACTIONS[i]`` at full speed (:func:`catmouse.core.rules.target_velocity_continuous`).
    Either way the turret action is that velocity in m/s divided by the runtime's ``dot_speed``
    (length capped at 1): the dot moves at the speeds the toy learned with, never faster than
    ``dot_speed`` — a mouse-trained toy tops out at 1.5 m/s, an action of length 0.375 at the
    default 4 m/s. The dot has no acceleration limit (the mouse's 6 m/s² is not modelled).
    """

    def __init__(self, path: str | os.PathLike, rng: np.random.Generator | None = None,
                 dot_speed: float = 4.0) -> None:
        self.path = Path(path)
        q = _load_q_tables(self.path, self.agent)
        self.table_file, self.table, self.discretize_kwargs = q.path, q.tables[self.agent], q.discretize
        folder = q.path.parent
        self.run_dir = self.path if self.path.is_dir() else (
            folder.parent if folder.name == "checkpoints" else folder)
        self.task_config = q.env_config
        self.algo, self.task_name, self.seed = q.meta.get("algo"), q.meta.get("task"), q.meta.get("seed")
        self._start(rng, dot_speed)

    def _setup(self, cfg) -> None:
        from catmouse.learning.qtable import QTablePolicy

        self.greedy = QTablePolicy(cfg, {self.agent: self.table}, self.discretize_kwargs, eval_epsilon=0.0)

    def _reseed(self, seed: int) -> None:
        self.greedy.reset(seed)

    def _pick(self, obs: np.ndarray):
        return self.greedy.act({self.agent: obs})[self.agent]

    def describe(self) -> dict:
        return {"policy": f"run:{self.path}", "run_dir": str(self.run_dir), "algo": self.algo,
                "seed": self.seed, "task": self.task_name, "table": str(self.table_file)}


class NetworkToy(_RebuiltToy):
    """A toy learned by a deep learner of the benchmark (``python -m benchmarks.run --algo
    ppo|bc|bc_ppo|dqn|ippo|mappo``: the toy's network) driving the dot: ``--policy
    run:DIR`` for a run directory with ``policy.pt``.

    **Loading.** ``policy.json`` describes the saved networks (``agents.nets.write_policy``): the
    algorithm, the toy's group and agent, the observation size, whether actions are continuous,
    the hidden layers and activation, and for behavioural cloning the number of fold clones
    (``ensemble``); ``policy.pt`` holds their state dicts (``torch.load(weights_only=True)``); the
    run's ``config.json`` gives the env config it was trained in (``run.task.env_config``). Each
    network is rebuilt as the learners build their actor — ``Linear`` layers with the activation
    between, then, for continuous actions, ``tensordict.nn.NormalParamExtractor`` (the first two
    outputs are the mean, the last two the scale) — and loaded strictly, so nothing of ``agents``
    or ``benchmarks`` is imported; torch is imported only here, when such a run is loaded (the
    safety layer never needs it). Any problem (a missing or malformed file, no network for the
    toy ``mouse_0``, layers that do not match the description, an observation size that does not
    match the env config) is a ``ValueError`` that says which.

    **Observation, rate, velocity** as :class:`LearnedToy` (``playmeow`` observations rebuilt with
    the cats' engagement from the turret's tracking); the network's input must have the size it
    was trained with, so the turret must track as many cats as the task had.

    **Which action** (`action`):

    * ``"eval"`` (the default): as the run's own evaluation (``benchmarks.evaluate``, the figures
      in its ``eval.json``): PPO and BC→PPO *sample* their policy — ``tanh(loc + scale · z)``,
      ``z`` from a ``torch.Generator`` seeded from `rng` at :meth:`reset`, as
      ``agents.nets.ActorPolicy`` draws it — unless the run was trained with
      ``eval_deterministic``; BC plays the mean of its fold clones' ``tanh(loc)`` (the vote of
      most clones on a discrete task); DQN and other actors their most likely action.
    * ``"mean"``: deterministic: ``tanh(loc)`` (the argmax on a discrete task), the clones' mean
      for BC: the same observation always gives the same dot velocity.
    * ``"sample"``: sample even a run evaluated deterministically (not for BC, whose clones
      learned no scale).

    In a run where the cat learned too (IPPO, MAPPO on ``cat_and_mouse-v0``) the evaluation draws
    the cat's sample first from the same generator, so a sampled toy action comes from the same
    distribution as the evaluation's, not from the same numbers; ``#mean`` is its most likely
    action exactly.
    """

    ACTIONS = ("eval", "mean", "sample")

    def __init__(self, path: str | os.PathLike, rng: np.random.Generator | None = None,
                 dot_speed: float = 4.0, action: str = "eval") -> None:
        if action not in self.ACTIONS:
            raise ValueError(f"NetworkToy action={action!r}: must be one of {list(self.ACTIONS)}")
        self.path = Path(path)
        loaded = _load_networks(self.path, self.agent)
        self.run_dir, self.policy_file = loaded["run_dir"], loaded["policy_file"]
        self.nets, self.ensemble, self.task_config = loaded["nets"], loaded["ensemble"], loaded["env_config"]
        d = loaded["description"]
        self.algo, self.task_name, self.seed = d.get("algo"), d.get("task"), d.get("seed")
        self.obs_dim = loaded["obs_dim"]
        if action == "sample" and self.ensemble:
            raise ValueError(f"--policy run:{self.path}: a behavioural-cloning run ({self.algo}) "
                             "has no learned action scale to sample from; use #mean (what its "
                             "evaluation plays)")
        evaluated_sampled = (not self.ensemble and "eval_deterministic" in d.get("config", {})
                             and not d["config"]["eval_deterministic"])
        self.action = action
        self.stochastic = action == "sample" or (action == "eval" and evaluated_sampled)
        import torch

        self._torch = torch
        self.gen = torch.Generator().manual_seed(0)
        self._start(rng, dot_speed)

    def _setup(self, cfg) -> None:
        from catmouse.core.observations import obs_size
        from catmouse.core.params import Params

        size = obs_size(self.params, cfg.n_cats) * cfg.obs.window
        if size != self.obs_dim:
            trained = (obs_size(Params.of(self.task_config), self.task_config.n_cats)
                       * self.task_config.obs.window)
            raise ValueError(f"--policy run:{self.path}: the network takes observations of "
                             f"{self.obs_dim} values ({self.task_config.n_cats} cat(s), "
                             f"{self.task_config.obs.mode}, window {self.task_config.obs.window}); with "
                             f"{cfg.n_cats} tracked cat(s) the rebuilt one has {size}"
                             + ("" if trained == self.obs_dim else f" (and its env config gives {trained})"))

    def _reseed(self, seed: int) -> None:
        self.gen.manual_seed(int(seed))

    def _pick(self, obs: np.ndarray):
        torch = self._torch
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(1, -1)
            if self.ensemble:  # BC's fold clones (agents.bc.BCPolicy)
                if self.continuous:
                    p = np.stack([torch.tanh(net(x)[0][0]).numpy() for net in self.nets])
                    return p.mean(axis=0).astype(np.float32)
                votes = np.bincount([int(net(x)[0].argmax()) for net in self.nets], minlength=9)
                return int(votes.argmax())
            net = self.nets[0]  # one actor (agents.nets.ActorPolicy)
            if self.continuous:
                loc, scale = net(x)
                z = loc[0] + scale[0] * torch.randn(2, generator=self.gen) if self.stochastic else loc[0]
                return torch.tanh(z).numpy().astype(np.float32)
            if self.stochastic:
                probs = torch.softmax(net(x)[0], dim=-1)
                return int(torch.multinomial(probs, 1, generator=self.gen))
            return int(net(x)[0].argmax())

    def describe(self) -> dict:
        return {"policy": f"run:{self.path}", "run_dir": str(self.run_dir), "algo": self.algo,
                "seed": self.seed, "task": self.task_name, "policy_file": str(self.policy_file),
                "action": "sampled" if self.stochastic else "mean"}


def _load_networks(path: Path, agent: str) -> dict:
    """The toy's networks of a deep learner's run (``--policy run:DIR``, see :class:`NetworkToy`)."""
    import json

    from catmouse.core.config import config_from_jsonable

    where = f"--policy run:{path}"
    run_dir = path.parent if path.is_file() else path
    pt, desc_file, cfg_file = run_dir / "policy.pt", run_dir / "policy.json", run_dir / "config.json"
    for f, what in ((pt, "the networks' weights"), (desc_file, "how to rebuild the networks"),
                    (cfg_file, "the env config it was trained in")):
        if not f.exists():
            raise ValueError(f"{where}: {f} is missing ({what})")
    try:
        d = json.loads(desc_file.read_text())
        group = agent.rsplit("_", 1)[0]
        if d["agents"].get(group) != agent:
            raise ValueError(f"it has networks for {sorted(d['agents'].values())} but none for the "
                             f"toy {agent}: a run of a different agent")
        obs_dim, continuous = int(d["obs_dim"][group]), bool(d["continuous"])
        hidden, activation = [int(h) for h in d["hidden"]], d["activation"]
        ensemble = int(d.get("ensemble", 0))
    except ValueError as e:
        raise ValueError(f"{where}: {desc_file}: {e}") from None
    except (KeyError, TypeError, AttributeError) as e:
        raise ValueError(f"{where}: {desc_file} is not a policy description of benchmarks.run (needs agents, "
                         f"obs_dim, continuous, hidden, activation): {type(e).__name__}: {e}") from None
    try:
        env_config = config_from_jsonable(json.loads(cfg_file.read_text())["run"]["task"]["env_config"])
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{where}: {cfg_file} gives no env config (run.task.env_config): "
                         f"{type(e).__name__}: {e}") from None
    try:
        import torch
        from tensordict.nn import NormalParamExtractor
        from torch import nn
    except ImportError as e:
        raise ValueError(f"{where}: a deep learner's policy needs torch and tensordict: {e}") from None
    acts = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}
    if activation not in acts:
        raise ValueError(f"{where}: {desc_file}: activation {activation!r} is not one of {sorted(acts)}")
    try:
        states = torch.load(pt, map_location="cpu", weights_only=True)
    except Exception as e:  # a truncated or foreign file: torch raises many kinds
        raise ValueError(f"{where}: {pt} is not a policy file torch can read: "
                         f"{type(e).__name__}: {e}") from None
    keys = [f"{group}.{k}" for k in range(ensemble)] if ensemble else [group]
    nets = []
    for key in keys:
        if not isinstance(states, dict) or key not in states:
            have = sorted(states) if isinstance(states, dict) else type(states).__name__
            raise ValueError(f"{where}: {pt} has no network {key!r} (it has {have})")
        layers, last = [], obs_dim
        for h in hidden:
            layers += [nn.Linear(last, h), acts[activation]()]
            last = h
        layers.append(nn.Linear(last, 4 if continuous else 9))
        net = (nn.Sequential(nn.Sequential(*layers), NormalParamExtractor()) if continuous
               else nn.Sequential(*layers))
        try:
            net.load_state_dict(states[key])
        except (RuntimeError, TypeError, AttributeError) as e:
            raise ValueError(f"{where}: {pt}: network {key!r} does not match {desc_file} (obs_dim {obs_dim}, "
                             f"hidden {hidden}, {'continuous' if continuous else 'discrete'}): {e}") from None
        nets.append(net.eval())
    return {"run_dir": run_dir, "policy_file": pt, "nets": nets, "ensemble": ensemble,
            "env_config": env_config, "description": d, "obs_dim": obs_dim}


def _load_q_tables(path: Path, agent: str):
    """The Q tables of ``--policy run:PATH`` (a run directory, a Q-table file or a checkpoint),
    checked for the toy."""
    from catmouse.learning.qtable import read_q_tables

    where = f"--policy run:{path}"
    if path.is_dir():
        table_file = path / "tables.npz"
    elif path.suffix == ".npz":
        table_file = path
    else:
        raise ValueError(f"{where}: {path} is neither a run directory nor a .npz (tables.npz or "
                         "checkpoints/step_*.npz)")
    try:
        q = read_q_tables(table_file)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    if agent not in q.tables:
        raise ValueError(f"{where}: {table_file} has Q tables for {sorted(q.tables)} but none for the "
                         f"toy {agent}: a run of a different agent")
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
        raise ValueError(f"policy {where}: the factory returned {type(policy).__name__}, which has no "
                         "act(obs) method")
    return policy


SCRIPTED_TOY_NAMES = ("still", "random_walk", "circle", "figure8", "run_away")
"""``scripted:NAME``: the scripted toys of ``catmouse.behaviours`` (:class:`BehaviourToy`)."""
BUILTIN_NAMES = ("still", "circle", "figure8", "keep_away", "wander")
"""``builtin:NAME``: this module's numpy-only dots (:class:`ScriptedDot`)."""
DEPRECATED_NAMES = {"builtin:runaway": "builtin:keep_away", "scripted:runaway": "builtin:keep_away",
                    "scripted:wander": "builtin:wander"}
"""Old spellings, still accepted (with a logged warning), and the name each now has."""

POLICY_NAMES = {
    "scripted:still": "the dot stands still",
    "scripted:random_walk": "a seeded random walk (catmouse.behaviours)",
    "scripted:circle": "a circle around the room's centre (catmouse.behaviours)",
    "scripted:figure8": "a figure eight (catmouse.behaviours)",
    "scripted:run_away": "flees the nearest cat, as the benchmark's scripted toy (catmouse.behaviours)",
    "builtin:still": "stands still (numpy only, as every builtin)",
    "builtin:circle": "a circle, 0.3 x the room's shorter side, every 12 s",
    "builtin:figure8": "a figure eight every 12 s",
    "builtin:keep_away": "keeps about 0.8 m from the nearest cat, sliding along that circle",
    "builtin:wander": "a slow seeded random walk, turning back near the walls",
    "run:DIR": "a toy learned by `python -m benchmarks.run`: tabular (qlearning, mc_control: DIR "
               "with tables.npz, or a .npz) or deep (ppo, bc, bc_ppo, dqn: DIR with policy.pt); DIR#mean "
               "plays a deep policy's mean action, DIR#sample samples it (default: as the run's evaluation)",
    "FILE.py": "a file defining make_policy(**kw)",
    "module:factory": "an importable factory",
}
"""Every ``--policy`` name of ``run`` and ``console``, one namespace: each means one policy."""

_SPECS = "scripted:NAME, builtin:NAME, run:DIR (a benchmark runner's run), a .py file or module:factory"


def policy_help() -> str:
    """The ``--policy`` help of the command line: every name, then the deprecated spellings."""
    names = "; ".join(f"{k}: {v}" for k, v in POLICY_NAMES.items())
    old = ", ".join(f"{k} (now {v})" for k, v in DEPRECATED_NAMES.items())
    return f"the dot policy. {names}. Deprecated, still accepted: {old}"


def canonical_policy(spec: str) -> str:
    """`spec` with a deprecated name replaced by its new one (logging a warning that names it)."""
    new = DEPRECATED_NAMES.get(spec)
    if new is None:
        return spec
    logging.getLogger(__name__).warning("--policy %s is deprecated: use --policy %s", spec, new)
    return new


def _load_run(rest: str, rng: np.random.Generator, dot_speed: float) -> Policy:
    """``run:PATH[#mean|#sample]``: a tabular run (:class:`LearnedToy`) or a deep one
    (:class:`NetworkToy`)."""
    head, sep, tail = rest.rpartition("#")
    path, action = (head, tail) if sep and tail in NetworkToy.ACTIONS else (rest, None)
    where = f"--policy run:{rest}"
    if not path:
        raise ValueError("--policy run:DIR needs a run directory, "
                         "e.g. run:results/toy_vs_stalker-v0/qlearning/seed_0 or "
                         "run:results/playmeow_dot-v1/ppo/seed_0")
    p = Path(path)
    if not p.exists():
        raise ValueError(f"{where}: {p} does not exist (give a run directory of `python -m benchmarks.run`, "
                         "e.g. results/toy_vs_stalker-v0/qlearning/seed_0, or a .npz inside one)")
    if p.is_dir():
        if (p / "tables.npz").exists():
            deep = False
        elif (p / "policy.pt").exists():
            deep = True
        else:
            why = "not a run directory"
            if (p / "config.json").exists():
                why = ("an unfinished run? a tabular learner's checkpoints/step_*.npz can be given instead")
                try:
                    import json
                    algo = str(json.loads((p / "config.json").read_text())["run"]["algo"])
                except (ValueError, KeyError, TypeError):
                    algo = ""
                if algo.startswith("scripted"):
                    why = f"a scripted toy's run ({algo}): use --policy scripted:NAME"
            raise ValueError(f"{where}: {p} has no tables.npz or policy.pt ({why})")
    elif p.suffix == ".npz":
        deep = False
    elif p.name in ("policy.pt", "policy.json"):
        deep = True
    else:
        raise ValueError(f"{where}: {p} is neither a run directory nor a .npz (tables.npz or "
                         "checkpoints/step_*.npz) nor a policy.pt")
    if deep:
        return NetworkToy(p, rng=rng, dot_speed=dot_speed, action=action or "eval")
    if action is not None:
        raise ValueError(f"{where}: #{action} is for a deep learner's policy; a Q table's toy plays its "
                         "greedy action")
    return LearnedToy(p, rng=rng, dot_speed=dot_speed)


def load_policy(spec: str, *, rng: np.random.Generator, dot_speed: float = 4.0) -> Policy:
    """The policy named `spec` (:data:`POLICY_NAMES`; a name of :data:`DEPRECATED_NAMES` is
    taken as its new one)."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"--policy must be {_SPECS}, got {spec!r}")
    spec = canonical_policy(spec)
    if spec.startswith("run:"):
        return _load_run(spec.split(":", 1)[1], rng, dot_speed)
    if spec.startswith("builtin:"):
        name = spec.split(":", 1)[1]
        if name not in BUILTIN_NAMES:
            raise ValueError(f"unknown builtin policy {name!r}; choose one of {list(BUILTIN_NAMES)}")
        return ScriptedDot(name, rng=rng)
    if spec.startswith("scripted:"):
        name = spec.split(":", 1)[1]
        if name not in SCRIPTED_TOY_NAMES:
            builtin = f" (builtin:{name} is a builtin dot)" if name in BUILTIN_NAMES else ""
            raise ValueError(f"unknown scripted policy {name!r}; choose one of "
                             f"{list(SCRIPTED_TOY_NAMES)}{builtin}")
        if name not in _behaviour_toys():
            raise ValueError(f"--policy {spec} needs catmouse.behaviours, which does not import here; "
                             f"use a builtin:NAME dot ({', '.join(BUILTIN_NAMES)})")
        return BehaviourToy(name, rng=rng, dot_speed=dot_speed)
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
