"""Record any episode of the env to a session log at the physics rate (SPEC §6).

The log is the one of :mod:`catmouse.data.sessionlog` (CSV + JSON sidecar, crash-safe): one row
at ``t = 0`` (the state after ``reset``), then one row after every physics tick (50 Hz by
default; with ``turn_taking`` a step has two phases of ticks). Columns are
:func:`~catmouse.data.sessionlog.standard_columns` — ``t``; every agent's ``x, y, vx, vy``; each
cat's ``tiredness``, ``interest``, ``engaged``; ``events`` — followed by the actions: per agent
``<agent>_action`` (discrete index) or ``<agent>_ax``, ``<agent>_ay`` (continuous, normalised).
With ``labels=`` (a demonstrator played with injected noise, :class:`~catmouse.behaviours.base.NoisyPolicy`)
the actions it meant to play follow, in the same form: ``<agent>_intended_action`` or
``<agent>_intended_ax``, ``<agent>_intended_ay``; behavioural cloning learns those.

* Positions and velocities are the physics bodies' after that tick (full float64 precision); the
  last tick of a step carries the state the step ends in, after the env's wall clamp (a disc sunk
  more than ``PENETRATION`` into a wall is put back inside), which is the state the next step
  starts from and the one a replay compares against.
* Cat tiredness, interest and engagement, and the events, change once per control step: a tick's
  row carries the values at the end of the step it belongs to.
* A row's actions are those of the step its tick belongs to (row 0: the first step's).
* ``events`` (``;``-joined, on the last tick of a step): ``bump`` for each new toy contact,
  ``prohibited`` for each prohibited-zone event, ``<cat>_engaged`` / ``<cat>_disengaged`` when a
  cat's engagement starts or stops, and ``end_<reason>`` on the episode's last step.

The sidecar carries, besides the required keys (rates, room with furniture, seed): the
``action_mode``, ``toy``, ``agents``, the cats' initial ``headings``, the ``end_reason``, the number
of ``steps`` and the whole ``env_config``. :func:`replay_reset` turns it back into the
``reset(seed, options)`` that rebuilds the same start.

Use :class:`SessionRecorder` in place of the env (it forwards everything else to it, so a
:class:`~catmouse.behaviours.ScriptedDriver` can drive it), or :func:`record_session`.
"""

from __future__ import annotations

from pathlib import Path

from catmouse.core.config import jsonable
from catmouse.data.sessionlog import SessionLogWriter, default_units, read_session, standard_columns
from catmouse.core.layouts import Box
from catmouse.core.rules import N_ACTIONS

__all__ = ["SessionRecorder", "record_session", "replay_reset", "action_columns", "intended_columns",
           "furniture_json"]


def action_columns(agents, action_mode: str) -> list:
    """The action columns the recorder appends, in agent order."""
    if action_mode == "discrete":
        return [f"{a}_action" for a in agents]
    return [c for a in agents for c in (f"{a}_ax", f"{a}_ay")]


def intended_columns(agents, action_mode: str) -> list:
    """The columns of the actions `agents` meant to play (``labels=`` of :class:`SessionRecorder`)."""
    return action_columns([f"{a}_intended" for a in agents], action_mode)


def furniture_json(shapes) -> list:
    """Furniture as JSON objects: ``{"type": "box", "x", "y", "w", "h"}`` or ``{"type": "circle",
    "x", "y", "r"}`` (metres, centres)."""
    out = []
    for s in shapes:
        if isinstance(s, Box):
            out.append({"type": "box", "x": s.x, "y": s.y, "w": s.w, "h": s.h})
        else:
            out.append({"type": "circle", "x": s.x, "y": s.y, "r": s.r})
    return out


class SessionRecorder:
    """Wraps `env` for one episode and writes it to the session log at `path`.

    Call :meth:`reset` (opens the log), then :meth:`step` until the episode ends (the log is
    closed then), or leave early with :meth:`close`. Every other attribute is the env's.
    `meta` adds keys to the sidecar. `labels` maps agents to a function of no arguments that
    gives the action the agent meant to play on the step being taken (its ``intended`` columns).
    """

    def __init__(self, env, path, *, meta: dict | None = None, overwrite: bool = False, flush_every: int = 50,
                 labels: dict | None = None):
        self.env = env
        self.path = Path(path)
        self._extra = dict(meta or {})
        self._overwrite = overwrite
        self._flush_every = flush_every
        cfg = env.config
        self._agents = list(env.possible_agents)
        self._cats = list(cfg.cats)
        self._labels = dict(labels or {})
        unknown = [a for a in self._labels if a not in self._agents]
        if unknown:
            raise ValueError(f"labels: {unknown[0]!r} is not an agent of the env {self._agents}")
        self._label_agents = [a for a in self._agents if a in self._labels]
        self._act_cols = action_columns(self._agents, cfg.action_mode)
        self._label_cols = intended_columns(self._label_agents, cfg.action_mode)
        self.columns = standard_columns(self._agents) + self._act_cols + self._label_cols
        self._discrete = cfg.action_mode == "discrete"
        self.writer = None
        self._ticks = []
        self._pending0 = None
        self._cat0 = []
        self._tick = 0
        self._engaged = [False] * cfg.n_cats
        self._steps = 0
        self._chained = None

    def __getattr__(self, name):
        if name == "env":  # not yet set (during unpickling)
            raise AttributeError(name)
        return getattr(self.env, name)

    # ------------------------------------------------------------------ episode
    def reset(self, seed=None, options=None):
        if self.writer is not None:
            raise ValueError(f"{self.path}: a SessionRecorder records one episode; make a new one")
        env = self.env
        obs, infos = env.reset(seed=seed, options=options)
        w = env.world
        cfg = env.config
        meta = {
            "rates": {"physics_hz": cfg.physics_hz, "control_hz": cfg.control_hz},
            "room": {"width": cfg.room.width, "height": cfg.room.height,
                     "furniture": furniture_json(w.shapes),
                     "keep_out": [list(map(list, p)) for p in cfg.room.keep_out]},
            "seed": None if seed is None else int(seed),
            "action_mode": cfg.action_mode, "toy": cfg.toy, "agents": self._agents,
            "headings": {c: w.heading[i] for i, c in enumerate(self._cats)},
            "turn_taking": cfg.turn_taking,
            "env_config": jsonable(cfg),
        }
        meta.update(self._extra)
        units = default_units(self.columns)
        for c in self._act_cols + self._label_cols:
            units[c] = f"index (Discrete({N_ACTIONS}))" if self._discrete else "1 (normalised, x v_max)"
        meta["units"] = units
        self.writer = SessionLogWriter(self.path, self.columns, meta, overwrite=self._overwrite,
                                       flush_every=self._flush_every)
        self._pending0 = [(w.x[i], w.y[i], w.vx[i], w.vy[i]) for i in range(len(self._agents))]
        self._cat0 = [v for c in range(cfg.n_cats)
                      for v in (w.tiredness[c], w.interest[c], bool(w.engaged[c]))]
        self._tick = 0
        self._engaged = list(w.engaged)
        self._steps = 0
        self._chained = env.on_substep
        env.on_substep = self._on_substep
        return obs, infos

    def _on_substep(self, env, bodies):
        self._tick += 1
        self._ticks.append((self._tick, bodies))
        if self._chained is not None:
            self._chained(env, bodies)

    def step(self, actions):
        if self.writer is None or self.writer.closed:
            raise ValueError(f"{self.path}: step() before reset() or after the episode ended")
        env = self.env
        self._ticks = []
        acts = self._action_values(actions) + self._action_values(
            {a: self._labels[a]() for a in self._label_agents}, self._label_agents)
        try:
            out = env.step(actions)
        except BaseException:
            self._ticks = []
            raise
        _, _, _, _, infos = out
        self._steps += 1
        w = env.world
        cat_vals = []
        events = []
        t_info = infos["mouse_0"]
        events += ["bump"] * int(t_info["bumps"]) + ["prohibited"] * int(t_info["prohibited"])
        for c, cat in enumerate(self._cats):
            cat_vals += [w.tiredness[c], w.interest[c], bool(w.engaged[c])]
            if w.engaged[c] != self._engaged[c]:
                events.append(f"{cat}_engaged" if w.engaged[c] else f"{cat}_disengaged")
        self._engaged = list(w.engaged)
        end = t_info["end_reason"]
        if end is not None:
            events.append(f"end_{end}")
        dtp = env.config.dt_physics
        if self._pending0 is not None:
            self._write(0.0, self._pending0, self._cat0, "", acts)
            self._pending0 = None
        last = len(self._ticks) - 1
        if self._ticks:  # the step's end state, after the wall clamp (the module docstring)
            self._ticks[last] = (self._ticks[last][0], list(zip(w.x, w.y, w.vx, w.vy)))
        for j, (k, bodies) in enumerate(self._ticks):
            self._write(k * dtp, bodies, cat_vals, ";".join(events) if j == last else "", acts)
        self._ticks = []
        if end is not None:
            self.writer.meta["end_reason"] = end
            self.writer.meta["steps"] = self._steps
            self.close()
        return out

    def _write(self, t, bodies, cat_vals, events, acts):
        row = [t]
        for b in bodies:
            row += list(b)
        row += cat_vals
        row.append(events)
        row += acts
        self.writer.write(row)

    def _action_values(self, actions, agents=None):
        vals = []
        for a in (self._agents if agents is None else agents):
            act = actions[a]
            if self._discrete:
                vals.append(int(act))
            else:
                vals += [float(act[0]), float(act[1])]
        return vals

    def close(self):
        """Finish the log (also when the episode has not ended) and restore the env's hook."""
        if self.writer is None or self.writer.closed:
            return
        if self._pending0 is not None:  # reset, but no step: row 0 alone, with neutral actions
            n = len(self._agents) + len(self._label_agents)
            neutral = [4] * n if self._discrete else [0.0] * (2 * n)
            self._write(0.0, self._pending0, self._cat0, "", neutral)
            self._pending0 = None
        self.writer.meta.setdefault("steps", self._steps)
        self.writer.close()
        self.env.on_substep = self._chained

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def record_session(env, policies: dict, path, seed=None, options=None, free_policy=None, meta=None,
                   overwrite: bool = False) -> dict:
    """Play one episode with scripted `policies` (and `free_policy(obs) -> actions` for the other
    agents), record it to `path` (its folder is made if missing), and return its metrics
    (:func:`catmouse.behaviours.rollout`)."""
    from catmouse.behaviours.driver import ScriptedDriver, rollout
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    rec = SessionRecorder(env, path, meta=meta, overwrite=overwrite)
    try:
        return rollout(ScriptedDriver(rec, policies), seed=seed, options=options, free_policy=free_policy)
    finally:
        rec.close()


def replay_reset(log) -> dict:
    """``{"seed": ..., "options": {"positions": ..., "headings": ...}}`` that resets an env with the
    log's config to the recorded start (same seed, so the same random layout and reward draws)."""
    if not hasattr(log, "meta"):
        log = read_session(log)
    agents = log.meta.get("agents")
    if not agents:
        raise ValueError(f"{log.path}: the sidecar has no 'agents' (not written by catmouse.record)")
    pos = {a: (float(log.columns[f"{a}_x"][0]), float(log.columns[f"{a}_y"][0])) for a in agents}
    return {"seed": log.meta["seed"], "options": {"positions": pos,
                                                  "headings": dict(log.meta.get("headings", {}))}}
