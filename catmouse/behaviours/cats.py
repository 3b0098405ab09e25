"""Scripted cats: the cat in the loop for training and evaluating toys (SPEC §3).

* :class:`ChaserCat`: greedy pursuit of the toy, around furniture (shortest grid path).
* :class:`StalkingCat`: stalk, crouch, sprint, pounce, with an interest model; parameters in
  :class:`StalkingParams`, optional carry-over between sessions in :class:`Habituation`.
* :class:`PlayMeowCat`: the simulated cat of PlayMeow's public simulator
  (1-61Kilometers/PlayMeow, ``playmeow/simulation.py``), moving through this env's physics.
* :class:`ReplayCat`: follows a recorded session (:mod:`catmouse.record`).

Each is ``Cat(config, agent="cat_0", **params)`` with ``reset(rng)`` and ``act(world or obs)``
(see :mod:`catmouse.behaviours.base`); the cats with an interest model expose ``interest``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from catmouse.behaviours.base import ScriptedPolicy
from catmouse.behaviours.control import Planner, inside_furniture, visible

__all__ = ["ChaserCat", "StalkingCat", "StalkingParams", "Habituation", "PlayMeowCat", "ReplayCat"]


class _Cat(ScriptedPolicy):
    role = "cat"

    def __init__(self, config, agent="cat_0"):
        super().__init__(config, agent)
        self._planner = None

    def planner(self, world) -> Planner:
        """Shortest paths for this cat's disc, rebuilt when the layout changes."""
        p = self._planner
        if p is None or (p.shapes is not world.shapes and p.shapes != tuple(world.shapes)):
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


# --------------------------------------------------------------------------- stalker
@dataclass(frozen=True)
class StalkingParams:
    """What a :class:`StalkingCat` is like. Sources (SPEC §3): walking 0.5–0.9 m/s (BMC Vet Res
    9:129, 2013); sprints of several m/s indoors; a leap after a ~150 ms launch from a crouch
    (Zajac et al. 1981); eye reaction ~125 ms (Baro et al. 1995); the sequence orient, stalk,
    crouch and tread, sprint, pounce (Bradshaw, Casey & Brown 2012); ~13 % of predatory attempts
    succeed (Kays & DeWan 2004), which ``pounce_error`` roughly sets. Speeds above the cat body's
    ``v_max`` are capped at it. Interest rates are per second and add up; interest stays in 0…1.
    """

    # speeds, m/s
    walk_speed: float = 0.7
    """Walking toward a far toy (0.5–0.9 m/s)."""
    stalk_speed: float = 0.3
    """Stalking low toward the toy once within ``stalk_distance``."""
    sprint_speed: float = 3.0
    """Sprint and pounce speed (several m/s indoors; capped at v_max)."""
    # distances, m
    stalk_distance: float = 1.5
    """Within this distance the cat stops walking and stalks."""
    crouch_distance: float = 0.8
    """Within this distance the cat stops, crouches and treads."""
    pounce_reach: float = 0.6
    """A pounce is launched when the toy is within this distance (an indoor leap at a small toy)."""
    pounce_error: float = 0.15
    """Standard deviation (m) of where the pounce is aimed around the predicted toy position."""
    pounce_lead: float = 0.0
    """How far ahead the pounce aims, as a fraction of the toy's travel during the reaction time
    and the leap: 0 aims where the toy was seen (a moving toy is often missed, roughly the 13 %
    success of real hunts), 1 at where it will be."""
    # times, s
    reaction_time: float = 0.125
    """The cat sees the toy this late (eye reaction)."""
    crouch_time: float = 0.6
    """Crouch and tread before the launch."""
    launch_time: float = 0.15
    """From the crouch to full speed: the pounce starts after it."""
    pounce_time: float = 0.4
    """Duration of the leap (it does not steer)."""
    sprint_time: float = 3.0
    """A sprint lasts at most this long (sprints are short)."""
    recover_time: float = 1.0
    """Pause after a pounce that missed."""
    # interest
    initial_interest: float = 0.8
    """Interest at the start of a (fresh) session."""
    gain_prey_motion: float = 0.08
    """Per second while the toy moves like prey: at a prey-like speed, away from or across the
    cat, and not predictably."""
    gain_hiding: float = 0.10
    """Per second while the toy is hidden behind furniture, having been seen moving within the last
    ``hide_memory`` s (it vanished behind cover)."""
    gain_stop_and_go: float = 0.05
    """Once, each time the toy moves off again after a pause of at least ``min_pause`` s."""
    loss_still: float = 0.05
    """Per second while the toy is still (or hidden and not seen moving for ``hide_memory`` s)."""
    loss_predictable: float = 0.08
    """Per second while the toy's motion is predictable (a fixed circle, a repeated route)."""
    loss_too_fast: float = 0.10
    """Per second while the toy is faster than prey (``prey_speed[1]``)."""
    loss_out_of_reach: float = 0.10
    """Per second while the toy is out of reach: a dot over furniture."""
    loss_toward: float = 0.06
    """Per second while the toy comes at the cat (play turns into defence)."""
    prey_speed: tuple = (0.05, 1.6)
    """Speeds (m/s) of prey-like motion: slower is still, faster is too fast."""
    min_pause: float = 0.3
    """A stop of at least this long, then motion, is stop-and-go."""
    hide_memory: float = 3.0
    """Seconds a toy that vanished behind cover keeps raising interest."""
    attention_span: float = 5.0
    """The cat hunts a toy it saw move within this many seconds; otherwise it sits and watches
    (a toy that never moves is never hunted)."""
    predict_horizon: float = 1.0
    """Predictability: the error of a prediction made this many seconds earlier ..."""
    predict_tolerance: float = 0.1
    """... averaged over about two seconds, under this many metres, is predictable."""
    walk_away_below: float = 0.3
    """Under this interest the cat turns away and leaves; the env ends the episode ``abandoned``
    once interest falls under its ``abandon_below`` (0.2)."""

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            for x in vals:
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0:
                    raise ValueError(f"StalkingParams.{f.name}={v!r}: must be a finite non-negative number")
        if not (isinstance(self.prey_speed, tuple) and len(self.prey_speed) == 2
                and self.prey_speed[0] < self.prey_speed[1]):
            raise ValueError(f"StalkingParams.prey_speed={self.prey_speed!r}: must be a (min, max) pair, min < max")
        for name in ("initial_interest", "walk_away_below"):
            if getattr(self, name) > 1.0:
                raise ValueError(f"StalkingParams.{name}={getattr(self, name)!r}: must be in [0, 1]")
        if not self.crouch_distance <= self.stalk_distance:
            raise ValueError(f"StalkingParams.crouch_distance={self.crouch_distance!r}: must not exceed "
                             f"stalk_distance={self.stalk_distance!r}")
        for name in ("crouch_time", "pounce_time", "predict_horizon"):
            if getattr(self, name) <= 0:
                raise ValueError(f"StalkingParams.{name}={getattr(self, name)!r}: must be positive")


@dataclass
class Habituation:
    """Interest that carries over from one session to the next (Hall, Bradshaw & Robinson 2002).

    Share one instance between a cat's sessions (episodes): ``StalkingCat(..., habituation=h)``;
    call :meth:`rest` between sessions (none: back to back) and :meth:`change_toy` for a new toy.
    The cat's appetite for the current toy is ``1 − H``: it scales the interest gains and the
    interest a session starts with (``0.2 + (initial − 0.2)·appetite``), and interest ebbs by a
    further ``boredom·H`` per second, so a saturated cat barely plays. ``H`` grows while the cat is engaged, ``dH/dt = rate·(1 − H)`` (three back-to-back
    sessions of about two minutes of play leave almost none); a rest of ``s`` seconds multiplies
    it by ``1 − rebound(s)``, where::

        rebound(s) = min(1, short·(1 − e^(−s/τ_short))·e^(−s/τ_fade) + (1 − e^(−s/τ_long)))

    With the defaults play rebounds strongly after a 5-minute break (rebound 0.57), less after
    25–45 minutes (0.40–0.37) — the paper's finding — and is back to fresh after a day.
    Habituation is per toy (a dict by toy name), so a changed toy restores play.
    """

    rate: float = 0.0064
    boredom: float = 0.1
    short: float = 0.7
    tau_short: float = 120.0
    tau_fade: float = 1800.0
    tau_long: float = 10800.0
    toy: str = "toy"
    levels: dict = field(default_factory=dict)

    def __post_init__(self):
        for name in ("rate", "boredom", "short", "tau_short", "tau_fade", "tau_long"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"Habituation.{name}={v!r}: must be a positive number")

    @property
    def level(self) -> float:
        """H for the current toy, 0 (fresh) … 1 (fully habituated)."""
        return self.levels.get(self.toy, 0.0)

    @property
    def appetite(self) -> float:
        return 1.0 - self.level

    def play(self, seconds: float) -> None:
        """Account `seconds` of engaged play with the current toy."""
        h = self.level
        self.levels[self.toy] = 1.0 - (1.0 - h) * math.exp(-self.rate * seconds)

    def rebound(self, seconds: float) -> float:
        s = float(seconds)
        if not (math.isfinite(s) and s >= 0):
            raise ValueError(f"Habituation.rest(seconds={seconds!r}): must be a non-negative number")
        r = self.short * (1 - math.exp(-s / self.tau_short)) * math.exp(-s / self.tau_fade)
        return min(1.0, r + (1 - math.exp(-s / self.tau_long)))

    def rest(self, seconds: float) -> None:
        """A break of `seconds` between sessions (for every toy)."""
        r = self.rebound(seconds)
        for k in self.levels:
            self.levels[k] *= 1.0 - r

    def change_toy(self, name: str) -> None:
        self.toy = str(name)


class StalkingCat(_Cat):
    """A cat that hunts like a cat: orient, stalk, crouch and tread, sprint, pounce.

    Phases (``phase``):

    * ``watch``: the cat has not seen the toy move within ``attention_span``: it sits and watches
      (a toy that never moves is never hunted, and interest ebbs away).
    * ``stalk``: toward the toy around the furniture — walking while farther than
      ``stalk_distance``, stalking low inside it; when a toy within sprinting range is getting away
      at prey speed and interest is high (> 0.5), it sprints.
    * ``crouch``: within ``crouch_distance`` it stops and treads for ``crouch_time``, then launches
      (``launch_time``) into a pounce if the toy is within ``pounce_reach``, else a sprint.
    * ``sprint``: full speed at the toy for at most ``sprint_time``; a pounce once within reach.
    * ``pounce``: a leap of ``pounce_time`` at sprint speed toward where the toy is predicted to be,
      aimed with error ``pounce_error``; it does not steer. Then ``recover`` (a pause), and stalk.
    * ``leave``: interest under ``walk_away_below``: it walks away from the toy; the env ends the
      episode ``abandoned`` when interest falls below its ``abandon_below``.

    The cat sees the toy ``reaction_time`` late, only while no furniture stands between them
    (else it goes to where it saw the toy last).

    Interest (``interest``, 0…1), per step of ``dt`` seconds: rises with prey-like motion (a speed in
    ``prey_speed``, away from or across the cat, not predictable), while the toy has just vanished
    behind furniture, and once at each stop-and-go; falls while the toy is still (or hidden too
    long), predictable, too fast, out of reach (a dot over furniture) or coming at the cat.
    Predictable: a prediction of the toy's position ``predict_horizon`` s ahead, made that long ago,
    was right within ``predict_tolerance`` (smoothed over ~2 s); the prediction is the better of
    a constant speed-and-turn-rate extrapolation (a fixed circle, a straight line) and the
    toy's own earlier motion from the nearest earlier point of its path heading the same way (a
    repeated route such as a figure-8). With a :class:`Habituation`, gains are scaled by its
    appetite and engaged time feeds it.

    Args:
        params: a :class:`StalkingParams` (or its fields as keyword arguments).
        habituation: an optional :class:`Habituation` shared across sessions.
    """

    def __init__(self, config, agent="cat_0", params: StalkingParams | None = None,
                 habituation: Habituation | None = None, **param_fields):
        super().__init__(config, agent)
        if params is None:
            params = StalkingParams(**param_fields)
        elif param_fields:
            raise ValueError("StalkingCat: give either params or its fields, not both")
        if not isinstance(params, StalkingParams):
            raise ValueError(f"StalkingCat.params={params!r}: must be a StalkingParams")
        if habituation is not None and not isinstance(habituation, Habituation):
            raise ValueError(f"StalkingCat.habituation={habituation!r}: must be a Habituation")
        self.params = params
        self.habituation = habituation
        self.sprint_speed = min(params.sprint_speed, self.v_max)
        self.delay_steps = int(round(params.reaction_time / self.dt))
        self.horizon_steps = max(1, int(round(params.predict_horizon / self.dt)))
        self._half_window = max(1, int(round(0.5 / self.dt)))  # 0.5 s chords for the turn-rate fit
        self.interest = params.initial_interest
        self.phase = "stalk"
        self.predictable = False
        self.pounces = 0

    # ------------------------------------------------------------------ episode
    def _reset(self):
        p = self.params
        app = 1.0 if self.habituation is None else self.habituation.appetite
        floor = 0.2
        self.interest = min(p.initial_interest, floor + (p.initial_interest - floor) * app) if app < 1 else p.initial_interest
        self.phase = "stalk"
        self._timer = 0.0
        self._seen = None            # (x, y, vx, vy) of the toy as last seen
        self._since_moved = math.inf  # seconds since the toy was last seen moving
        self._still_for = 0.0
        self.pounces = 0              # pounces launched this episode
        self._sprint_for = 0.0
        self._aim = None
        self._toy_hist = deque(maxlen=max(self.delay_steps + 1, 2))
        n = int(round(15.0 / self.dt))
        self._path = deque(maxlen=n)  # toy positions, for predictability
        self._pending = deque()       # (due step, predicted x, y)
        self._err = [None, None]   # smoothed errors of the two predictors
        self.predictable = False    # the toy's motion was predictable at the last step
        self._step = 0

    # ------------------------------------------------------------------ perception
    def _perceive(self, world):
        t, i = self.toy_index, self.index
        self._toy_hist.append((world.x[t], world.y[t], world.vx[t], world.vy[t]))
        tx, ty, tvx, tvy = self._toy_hist[0] if len(self._toy_hist) > self.delay_steps else self._toy_hist[-1]
        if visible(world.shapes, world.x[i], world.y[i], tx, ty):
            self._seen = (tx, ty, tvx, tvy)
            return True
        if self._seen is None:
            self._seen = (tx, ty, 0.0, 0.0)
        return False

    def _prediction_error(self, x, y):
        """Feed the toy's position (x, y); returns the smoothed error (m) of the better of the two
        predictors (None until a prediction has fallen due)."""
        h = self.horizon_steps
        step = self._step
        a = min(1.0, self.dt / 2.0)
        while self._pending and self._pending[0][0] <= step:
            _, preds = self._pending.popleft()
            for k, pr in enumerate(preds):
                e = 1.0 if pr is None else math.hypot(x - pr[0], y - pr[1])  # no prediction: a miss
                old = self._err[k]
                self._err[k] = e if old is None else (1 - a) * old + a * e
        path = self._path
        preds = [None, None]
        m = self._half_window
        if len(path) >= 2 * m:
            # constant speed and turn rate, from the chords of the last two half-windows (robust to
            # the jitter of discrete velocity levels)
            (x0, y0), (x1, y1) = path[-2 * m], path[-m]
            h1, h2 = math.atan2(y1 - y0, x1 - x0), math.atan2(y - y1, x - x1)
            v = math.hypot(x - x1, y - y1) / m
            w = math.atan2(math.sin(h2 - h1), math.cos(h2 - h1)) / m
            px, py, hh = x, y, h2 + w * m / 2
            for _ in range(h):
                hh += w
                px += v * math.cos(hh)
                py += v * math.sin(hh)
            preds[0] = (px, py)
            # the toy's own earlier motion from the nearest earlier point of its path heading the
            # same way (a repeated route: a figure-8, a circle driven on coarse levels)
            old = len(path) - h - 5
            if old > h + m:
                arr = np.asarray(path)
                cvx, cvy = x - x1, y - y1  # the last half-window's chord
                cn = math.hypot(cvx, cvy)
                pts = arr[m:old]
                dis = arr[m:old] - arr[:old - m]
                d2 = (pts[:, 0] - x) ** 2 + (pts[:, 1] - y) ** 2
                same = dis[:, 0] * cvx + dis[:, 1] * cvy > 0.7 * np.hypot(dis[:, 0], dis[:, 1]) * cn
                d2[~same] = np.inf
                j = int(np.argmin(d2))
                if cn > 0 and d2[j] < 0.1 ** 2:
                    j += m
                    preds[1] = (x + arr[j + h, 0] - arr[j, 0], y + arr[j + h, 1] - arr[j, 1])
            self._pending.append((step + h, preds))
        path.append((x, y))
        errs = [e for e in self._err if e is not None]
        return min(errs) if errs else None

    def _update_interest(self, world, visible_now):
        p = self.params
        t, i = self.toy_index, self.index
        dt = self.dt
        x, y, vx, vy = world.x[t], world.y[t], world.vx[t], world.vy[t]
        speed = math.hypot(vx, vy)
        err = self._prediction_error(x, y)
        self.predictable = err is not None and err < p.predict_tolerance
        app = 1.0 if self.habituation is None else self.habituation.appetite
        dx, dy = x - world.x[i], y - world.y[i]
        d = max(math.hypot(dx, dy), 1e-9)
        moving = speed >= p.prey_speed[0]
        toward = moving and -(vx * dx + vy * dy) / d > 0.5 * speed
        gain = loss = bonus = 0.0
        if not visible_now:
            self._since_moved += dt
            if self._since_moved <= p.hide_memory:
                gain = p.gain_hiding
            else:
                loss = p.loss_still
        else:
            if moving:
                if self._still_for >= p.min_pause:
                    bonus = p.gain_stop_and_go
                self._still_for = 0.0
                self._since_moved = 0.0
            else:
                self._still_for += dt
                self._since_moved += dt
            if self.config.toy == "dot" and inside_furniture(world.shapes, x, y):
                loss = p.loss_out_of_reach
            elif not moving:
                loss = p.loss_still
            elif speed > p.prey_speed[1]:
                loss = p.loss_too_fast
            elif toward:
                loss = p.loss_toward
            elif self.predictable:
                loss = p.loss_predictable
            else:
                gain = p.gain_prey_motion
        if self.habituation is not None:
            loss += self.habituation.boredom * (1.0 - app)
        self.interest = min(1.0, max(0.0, self.interest + (gain * dt + bonus) * app - loss * dt))
        if self.habituation is not None and world.engaged[i]:
            self.habituation.play(dt)

    # ------------------------------------------------------------------ behaviour
    def desired_velocity(self, world):
        p = self.params
        i = self.index
        vis = self._perceive(world)
        self._update_interest(world, vis)
        self._step += 1
        x, y = world.x[i], world.y[i]
        sx, sy, svx, svy = self._seen
        dist = math.hypot(sx - x, sy - y)
        dt = self.dt
        if self.interest < p.walk_away_below:
            self.phase = "leave"
        elif self.phase == "leave":
            self.phase = "stalk"
        hunting = self._since_moved <= p.attention_span
        if self.phase in ("stalk", "watch"):
            self.phase = "stalk" if hunting else "watch"
        ph = self.phase
        if ph == "watch":
            return 0.0, 0.0
        if ph == "leave":
            ux, uy = (x - sx) / max(dist, 1e-9), (y - sy) / max(dist, 1e-9)
            W, H = self.config.room.width, self.config.room.height
            r = self.radius
            gx, gy = min(max(x + ux, r), W - r), min(max(y + uy, r), H - r)
            return self.head_for(world, gx, gy, p.walk_speed, arrive=False)
        if ph == "pounce":
            self._timer -= dt
            gx, gy = self._aim
            rest = math.hypot(gx - x, gy - y)
            if self._timer <= 0.0 or rest < 0.02:
                self.phase, self._timer = "recover", p.recover_time
                return 0.0, 0.0
            v = min(self.sprint_speed, rest / dt)
            return v * (gx - x) / rest, v * (gy - y) / rest
        if ph == "recover":
            self._timer -= dt
            if self._timer <= 0.0:
                self.phase = "stalk"
            return 0.0, 0.0
        if ph == "crouch":
            self._timer -= dt
            if dist > 1.5 * p.crouch_distance or not vis:
                self.phase = "stalk"
            elif self._timer <= 0.0:
                if dist <= p.pounce_reach:
                    return self._pounce(x, y)
                self.phase, self._sprint_for = "sprint", 0.0
            else:
                return 0.0, 0.0
        if self.phase == "sprint":
            self._sprint_for += dt
            if dist <= p.pounce_reach and vis:
                return self._pounce(x, y)
            if self._sprint_for > p.sprint_time:
                self.phase = "stalk"
            else:
                return self.head_for(world, sx + svx * 0.2, sy + svy * 0.2, self.sprint_speed, arrive=False)
        # stalk
        if vis and dist <= p.crouch_distance:
            self.phase, self._timer = "crouch", p.crouch_time + p.launch_time
            return 0.0, 0.0
        away = (svx * (sx - x) + svy * (sy - y)) / max(dist, 1e-9)
        if vis and self.interest > 0.5 and dist <= p.stalk_distance and away > 0.3:
            self.phase, self._sprint_for = "sprint", 0.0
            return self.head_for(world, sx, sy, self.sprint_speed, arrive=False)
        speed = p.walk_speed if dist > p.stalk_distance else p.stalk_speed
        return self.head_for(world, sx, sy, speed)

    def _pounce(self, x, y):
        """Launch a leap that lands where the toy is predicted to be, give or take ``pounce_error``."""
        p = self.params
        sx, sy, svx, svy = self._seen
        d = math.hypot(sx - x, sy - y)
        lead = p.pounce_lead * (d / max(self.sprint_speed, 1e-9) + p.reaction_time)
        gx = sx + svx * lead + p.pounce_error * float(self.rng.standard_normal())
        gy = sy + svy * lead + p.pounce_error * float(self.rng.standard_normal())
        W, H = self.config.room.width, self.config.room.height
        r = self.radius
        self._aim = (min(max(gx, r), W - r), min(max(gy, r), H - r))
        self.phase, self._timer = "pounce", p.pounce_time
        self.pounces += 1
        return self.desired_velocity_pounce(x, y)

    def desired_velocity_pounce(self, x, y):
        gx, gy = self._aim
        rest = math.hypot(gx - x, gy - y)
        if rest < 1e-9:
            return 0.0, 0.0
        v = min(self.sprint_speed, rest / self.dt)
        return v * (gx - x) / rest, v * (gy - y) / rest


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
            raise ValueError(f"PlayMeowCat.speed_range={speed_range!r}: must be (min, max) with 0 <= min <= max")
        step_seconds = float(step_seconds)
        if not (math.isfinite(step_seconds) and step_seconds > 0):
            raise ValueError(f"PlayMeowCat.step_seconds={step_seconds!r}: must be a positive number of seconds")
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
                             f"{rates['control_hz']}; this config has {config.physics_hz}, {config.control_hz}")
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
            raise ValueError(f"ReplayCat.start_row={start_row!r}: must be a row of the log (0..{log.n_rows - 1})")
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
                from catmouse.core import rules as R
                ax, ay = R.DISCRETE_ACTIONS[a]
                self._level = (R.next_level(self._level[0], ax), R.next_level(self._level[1], ay))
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
