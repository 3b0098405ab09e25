"""Scripted cats: the cat in the loop for training and evaluating toys (SPEC §3).

* :class:`ChaserCat`: greedy pursuit of the toy, around furniture (shortest grid path).
* :class:`StalkingCat`: stalk, crouch, sprint, pounce, with an interest model; parameters in
  :class:`StalkingParams`, optional carry-over between sessions in :class:`Habituation` (all
  three in :mod:`catmouse.behaviours.stalking`, re-exported here).
* :class:`PlayMeowCat`: the simulated cat of PlayMeow's public simulator
  (1-61Kilometers/PlayMeow, ``playmeow/simulation.py``), moving through this env's physics.
* :class:`ReplayCat`: follows a recorded session (:mod:`catmouse.record`).

Each is ``Cat(config, agent="cat_0", **params)`` with ``reset(rng)`` and ``act(world or obs)``
(see :mod:`catmouse.behaviours.base`); the cats with an interest model expose ``interest``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from catmouse.behaviours.base import _Cat
from catmouse.behaviours.stalking import Habituation, StalkingCat, StalkingParams

__all__ = ["ChaserCat", "StalkingCat", "StalkingParams", "Habituation", "PlayMeowCat", "ReplayCat"]


# --------------------------------------------------------------------------- chaser
class ChaserCat(_Cat):
    """Greedy pursuit: runs at `speed` (default the cat's v_max) toward where the toy will be in
    `lead` seconds, along the shortest path around the furniture. No interest model (interest 1).
    """

    def __init__(self, config, agent="cat_0", speed=None, lead=0.1):
        super().__init__(config, agent)
        self.speed = self.v_max if speed is None else float(speed)
        if not (math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"ChaserCat.speed={speed!r}: must be a positive number")
        self.lead = float(lead)
        if not (math.isfinite(self.lead) and self.lead >= 0):
            raise ValueError(f"ChaserCat.lead={lead!r}: must be a non-negative number of seconds")

    def desired_velocity(self, world):
        t = self.toy_index
        gx = world.x[t] + self.lead * world.vx[t]
        gy = world.y[t] + self.lead * world.vy[t]
        W, H = self.config.room.width, self.config.room.height
        gx, gy = min(max(gx, 0.0), W), min(max(gy, 0.0), H)
        return self.head_for(world, gx, gy, self.speed)


# --------------------------------------------------------------------------- PlayMeow's cat
class PlayMeowCat(_Cat):
    """The simulated cat of PlayMeow's public simulator (``playmeow/simulation.py``), its moves
    going through this env's physics (so furniture and walls stop it).

    Interest starts at 1 and changes once a step: +0.05 while engaged, −0.01 otherwise, where
    engaged is the simulator's test (the dot within ``engagement_threshold`` = 0.3 m while interest
    is above 0.3). While interest is above 0.3 and the dot within 1.5 m the cat heads for it with
    noise: direction = the unit vector to the dot × w + N(0, 0.3²) noise × (1 − w), ``w`` uniform
    in 0.7–1 when interest is above 0.7 (else 0.3–0.7), blended with a repulsion from walls
    closer than 0.25 m (weights as in the simulator, near a wall or in a corner); speed = uniform in
    ``speed_range`` × interest (× 0.8 near a wall, × 0.7 in a corner). Within 0.1 m of the dot it
    "caught" it and moves off in a random direction. Otherwise it wanders: with probability 0.1 a
    slow random move (toward the room's centre near a wall), else it slows by × 0.9. With
    probability 0.01 (away from walls) it adds an N(0, 0.5²) impulse.

    The simulator moves the cat by its velocity each step (metres per step); ``speed_range`` is
    that simulator's (0.1, 0.8) m per step taken at ``step_seconds`` = 0.2 s (PlayMeow trains at
    5 Hz), i.e. 0.5–4 m/s, capped at the cat's ``v_max``. The env's own engagement indicator and
    episode ends apply as for any cat (interest under 0.2 ends it ``abandoned``).
    """

    def __init__(self, config, agent="cat_0", speed_range=(0.1, 0.8), step_seconds=0.2,
                 engagement_threshold=0.3):
        super().__init__(config, agent)
        lo, hi = (float(v) for v in speed_range)
        if not (0 <= lo <= hi and math.isfinite(hi)):
            raise ValueError(f"PlayMeowCat.speed_range={speed_range!r}: must be (min, max) with 0 "
                             "<= min <= max")
        step_seconds = float(step_seconds)
        if not (math.isfinite(step_seconds) and step_seconds > 0):
            raise ValueError(f"PlayMeowCat.step_seconds={step_seconds!r}: must be a positive "
                             "number of seconds")
        self.step_seconds = step_seconds
        self.speed_range = (lo / step_seconds, hi / step_seconds)
        self.engagement_threshold = float(engagement_threshold)
        self.interest = 1.0
        self._v = (0.0, 0.0)

    def _reset(self):
        self.interest = 1.0
        self._v = (0.0, 0.0)
        self.engaged = False

    def desired_velocity(self, world):
        rng = self.rng
        i, t = self.index, self.toy_index
        x, y = world.x[i], world.y[i]
        W, H = self.config.room.width, self.config.room.height
        dx, dy = world.x[t] - x, world.y[t] - y
        dist = math.hypot(dx, dy)
        # interest (the simulator's order: it moves, then tests engagement; here the test uses the
        # state the env reports, before this step's move)
        self.engaged = dist < self.engagement_threshold and self.interest > 0.3
        self.interest = min(1.0, self.interest + 0.05) if self.engaged else max(0.0, self.interest - 0.01)
        ux, uy = (dx / dist, dy / dist) if dist > 0 else (0.0, 0.0)
        m = 0.25 + self.radius  # the simulator's boundary margin, measured from the cat's edge
        near_x = x < m or x > W - m
        near_y = y < m or y > H - m
        near, corner = near_x or near_y, near_x and near_y
        lo, hi = self.speed_range
        vx, vy = self._v
        if self.interest > 0.3 and dist < 1.5:
            if dist < 0.1:
                a = rng.uniform(0, 2 * math.pi)
                s = rng.uniform(lo, hi)
                vx, vy = math.cos(a) * s, math.sin(a) * s
            else:
                rx = ry = 0.0
                if near:
                    if x - self.radius < 0.25:
                        rx += 1.0 - (x - self.radius) / 0.25
                    if W - x - self.radius < 0.25:
                        rx -= 1.0 - (W - x - self.radius) / 0.25
                    if y - self.radius < 0.25:
                        ry += 1.0 - (y - self.radius) / 0.25
                    if H - y - self.radius < 0.25:
                        ry -= 1.0 - (H - y - self.radius) / 0.25
                rf = rng.uniform(0.7, 1.0) if self.interest > 0.7 else rng.uniform(0.3, 0.7)
                nx, ny = rng.normal(0, 0.3, 2)
                if corner:
                    wr, wd, wn = 1.5, 0.5, 0.5
                elif near:
                    wr, wd, wn = 1.0, 0.7, 0.3
                else:
                    wr, wd, wn = 0.0, rf, 1 - rf
                rn = math.hypot(rx, ry)
                if rn > 0:
                    rx, ry = rx / rn, ry / rn
                ddx = ux * wd + nx * wn + rx * wr
                ddy = uy * wd + ny * wn + ry * wr
                dn = math.hypot(ddx, ddy)
                if dn > 0:
                    ddx, ddy = ddx / dn, ddy / dn
                s = rng.uniform(lo, hi) * self.interest * (0.7 if corner else 0.8 if near else 1.0)
                vx, vy = ddx * s, ddy * s
        else:
            if rng.random() < 0.1:
                if near:
                    a = math.atan2(H / 2 - y, W / 2 - x) + rng.normal(0, math.pi / 4)
                else:
                    a = rng.uniform(0, 2 * math.pi)
                s = rng.uniform(0, lo)
                vx, vy = math.cos(a) * s, math.sin(a) * s
            else:
                vx, vy = vx * 0.9, vy * 0.9
        if rng.random() < 0.01 and not near:
            ix, iy = rng.normal(0, 0.5, 2)
            vx, vy = vx + ix / self.step_seconds, vy + iy / self.step_seconds
        n = math.hypot(vx, vy)
        if n > self.v_max:
            vx, vy = vx * self.v_max / n, vy * self.v_max / n
        self._v = (vx, vy)
        return vx, vy


# --------------------------------------------------------------------------- replay
class ReplayCat(_Cat):
    """Follows a recorded session (a :class:`catmouse.data.SessionLog` or its path).

    Two ways, chosen per log (``mode="auto"``):

    * ``"actions"``: the log has this agent's action columns (``<agent>_action`` in discrete
      mode, ``<agent>_ax``/``<agent>_ay`` in continuous; :mod:`catmouse.record` writes them) and
      its action mode is the config's: the recorded actions are replayed as they were. Against
      the same toy actions, layout and start, the env is deterministic, so the cat's path is
      reproduced exactly.
    * ``"track"``: a tracking controller: at every step it commands the velocity that takes the
      cat to the recorded position (and velocity) at the end of the step. In continuous mode it inverts the
      env's controller (a force held over the period's ticks; chipmunk moves each tick by the
      velocity before that tick's acceleration), so on
      free floor the path is reproduced to floating-point precision while the needed
      acceleration stays within ``a_max``; contacts (a recorded cat pushing against a wall or
      furniture) leave its velocity off the record and make it approximate, as does discrete
      mode (the nearest velocity level). For logs without actions (a real cat's, PlayMeow's
      imports).

    ``interest`` follows the log's ``<agent>_interest`` column (1 without it). Past the end of
    the log the cat stands still. The log's rates must be the config's (``ValueError`` otherwise).
    ``start_row`` (default 0) picks the row the replay starts from.
    """

    def __init__(self, config, agent="cat_0", log=None, mode="auto", start_row=0):
        super().__init__(config, agent)
        from catmouse.data.sessionlog import SessionLog, read_session
        if log is None:
            raise ValueError("ReplayCat: needs log= (a SessionLog or the path of a session log)")
        if isinstance(log, (str, Path)):
            log = read_session(log)
        if not isinstance(log, SessionLog):
            raise ValueError(f"ReplayCat.log={log!r}: must be a SessionLog or a path")
        where = str(log.path)
        for c in (f"{agent}_x", f"{agent}_y", f"{agent}_vx", f"{agent}_vy"):
            if c not in log.columns:
                raise ValueError(f"{where}: ReplayCat needs column {c!r} for agent {agent!r}")
        rates = log.meta["rates"]
        if (abs(float(rates["physics_hz"]) - config.physics_hz) > 1e-9
                or abs(float(rates["control_hz"]) - config.control_hz) > 1e-9):
            raise ValueError(f"{where}: recorded at physics_hz={rates['physics_hz']}, control_hz="
                             f"{rates['control_hz']}; this config has {config.physics_hz}, "
                             f"{config.control_hz}")
        if mode not in ("auto", "actions", "track"):
            raise ValueError(f"ReplayCat.mode={mode!r}: must be 'auto', 'actions' or 'track'")
        cols = log.columns
        act_cols = (f"{agent}_action",) if self.discrete else (f"{agent}_ax", f"{agent}_ay")
        has_actions = all(c in cols for c in act_cols) and log.meta.get("action_mode") == config.action_mode
        if mode == "actions" and not has_actions:
            raise ValueError(f"{where}: mode='actions' needs columns {act_cols} recorded in "
                             f"action_mode={config.action_mode!r}")
        self.mode = "actions" if (mode != "track" and has_actions) else "track"
        if not (isinstance(start_row, int) and 0 <= start_row < log.n_rows):
            raise ValueError(f"ReplayCat.start_row={start_row!r}: must be a row of the log "
                             f"(0..{log.n_rows - 1})")
        self.log = log
        self.start_row = start_row
        self.m = config.substeps * (2 if config.turn_taking else 1)
        self._x, self._y = cols[f"{agent}_x"], cols[f"{agent}_y"]
        self._vx, self._vy = cols[f"{agent}_vx"], cols[f"{agent}_vy"]
        self._interest = cols.get(f"{agent}_interest")
        self._actions = [cols[c] for c in act_cols] if self.mode == "actions" else None
        self.interest = 1.0 if self._interest is None else float(self._interest[start_row])
        self._k = 0

    def _reset(self):
        self._k = 0
        self.interest = 1.0 if self._interest is None else float(self._interest[self.start_row])

    @property
    def finished(self) -> bool:
        return self.start_row + (self._k + 1) * self.m >= self.log.n_rows

    def act(self, x):
        world = self.world_of(x)
        if self.rng is None:
            raise ValueError("ReplayCat: call reset(rng) before act()")
        first = self.start_row + self._k * self.m + 1   # the first tick of this step
        end = self.start_row + (self._k + 1) * self.m   # the tick that ends it
        self._k += 1
        n = self.log.n_rows
        if self._interest is not None:
            self.interest = float(self._interest[min(first, n - 1)])
        if end >= n:
            return self.to_action(0.0, 0.0)
        if self.mode == "actions":
            if self.discrete:
                a = int(self._actions[0][first])
                # keep the tracked level in step with the env
                from catmouse.core import rules
                ax, ay = rules.DISCRETE_ACTIONS[a]
                self._level = (rules.next_level(self._level[0], ax), rules.next_level(self._level[1], ay))
                return a
            a = np.array([self._actions[0][first], self._actions[1][first]], dtype=np.float64)
            a32 = a.astype(np.float32)
            return a32 if np.array_equal(a32, a) else a  # float32 (the Box's dtype) whenever that is exact
        i = self.index
        gx, gy = float(self._x[end]), float(self._y[end])
        if not self.discrete:
            cfg = self.config
            h = cfg.dt_physics
            k = cfg.substeps
            c = h * h * k * (k - 1) / 2.0  # chipmunk moves by the old velocity, then accelerates
            vx, vy = world.vx[i], world.vy[i]
            gvx, gvy = float(self._vx[end]), float(self._vy[end])
            T = cfg.dt
            # the mean of the accelerations that would land on the recorded position and on the
            # recorded velocity: exact when both are reachable, and it damps any error (matching
            # the position alone makes velocity errors grow 1.5x a step)
            ax = 0.5 * ((gx - world.x[i] - k * h * vx) / c + (gvx - vx) / T)
            ay = 0.5 * ((gy - world.y[i] - k * h * vy) / c + (gvy - vy) / T)
            return self.to_action(vx + ax * T, vy + ay * T)
        return self.to_action((gx - world.x[i]) / self.dt, (gy - world.y[i]) / self.dt)
