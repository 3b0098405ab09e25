"""The stalking cat: orient, stalk, crouch and tread, sprint, pounce, with an interest model (SPEC §3).

* :class:`StalkingParams`: what the cat is like (speeds, distances, times, interest rates, with
  their sources).
* :class:`Habituation`: interest that carries over from one session to the next.
* :class:`StalkingCat`: the cat itself, ``StalkingCat(config, agent="cat_0", params=None,
  habituation=None, **param_fields)`` with ``reset(rng)`` and ``act(world or obs)`` (see
  :mod:`catmouse.behaviours.base`). Its batched twin is
  :class:`catmouse.behaviours.batched.BatchStalkingCat`.

The other scripted cats are in :mod:`catmouse.behaviours.cats` (which re-exports these names).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields

import numpy as np

from catmouse.behaviours.base import _Cat
from catmouse.behaviours.control import inside_furniture, visible
from catmouse.core.validate import check_bool, check_instance, fail, is_real

__all__ = ["StalkingCat", "StalkingParams", "Habituation", "MOTIFS", "motif_of"]

MOTIFS = ("still", "slow", "slow_turning", "brisk", "brisk_turning", "fast", "fast_turning")
"""The toy's motion motifs (``Habituation(per_motif=True)``): still (slower than the cat's
``prey_speed[0]``), else its speed slow (under 0.5 m/s), brisk (under 1.0 m/s) or fast, each
going straight or turning (its heading turning at 0.5 rad/s or more)."""
MOTIF_SPEEDS = (0.5, 1.0)
"""m/s: the slow | brisk | fast bounds of :data:`MOTIFS`."""
MOTIF_TURN = 0.5
"""rad/s: a toy turning at least this fast is ``turning``."""
WOBBLE_TAU = 1.0
"""s: the correlation time of an erratic cat's heading wobble (``StalkingParams.erratic``)."""


def motif_of(speed: float, turn_rate: float, still_below: float) -> int:
    """The index in :data:`MOTIFS` of a toy moving at `speed` (m/s) with its heading turning at
    `turn_rate` (rad/s), for a cat that sees anything slower than `still_below` as still."""
    if speed < still_below:
        return 0
    k = 1 if speed < MOTIF_SPEEDS[0] else (3 if speed < MOTIF_SPEEDS[1] else 5)
    return k + int(abs(turn_rate) >= MOTIF_TURN)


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
    # personality (0 keeps the cat exactly as before: no random draws)
    perception_noise: float = 0.0
    """Standard deviation (m) of the toy's position as the cat sees it, per axis and step: the
    cat stalks, sprints at and pounces on where it believes the toy is. Its interest follows the
    toy's true motion."""
    erratic: float = 0.0
    """Standard deviation (rad) of a slow wobble of the cat's heading (an Ornstein-Uhlenbeck
    angle, correlation time :data:`WOBBLE_TAU` = 1 s) turning every velocity it wants but a leap's:
    0 is a cat that goes straight for its goal, 0.5 one that meanders."""

    def __post_init__(self):
        o = "StalkingParams"
        for f in fields(self):
            v = getattr(self, f.name)
            if not all(is_real(x, lo=0.0) for x in (v if isinstance(v, tuple) else (v,))):
                fail(o, f.name, v, "must be a finite non-negative number")
        if not (isinstance(self.prey_speed, tuple) and len(self.prey_speed) == 2
                and self.prey_speed[0] < self.prey_speed[1]):
            fail(o, "prey_speed", self.prey_speed, "must be a (min, max) pair, min < max")
        for name in ("initial_interest", "walk_away_below"):
            if not is_real(getattr(self, name), hi=1.0):
                fail(o, name, getattr(self, name), "must be in [0, 1]")
        if not self.crouch_distance <= self.stalk_distance:
            fail(o, "crouch_distance", self.crouch_distance,
                 f"must not exceed stalk_distance={self.stalk_distance!r}")
        for name in ("crouch_time", "pounce_time", "predict_horizon"):
            if not is_real(getattr(self, name), lo=0.0, lo_open=True):
                fail(o, name, getattr(self, name), "must be positive")


@dataclass
class Habituation:
    """Interest that carries over from one session to the next (Hall, Bradshaw & Robinson 2002).

    Share one instance between a cat's sessions (episodes): ``StalkingCat(..., habituation=h)``;
    call :meth:`rest` between sessions (none: back to back) and :meth:`change_toy` for a new toy.
    The cat's appetite for the current toy is ``1 − H``: it scales the interest gains and the
    interest a session starts with (``0.2 + (initial − 0.2)·appetite``), and interest ebbs by a
    further ``boredom·H`` per second, so a saturated cat barely plays. ``H`` grows while the cat is engaged,
    ``dH/dt = rate·(1 − H)`` (three back-to-back sessions of about two minutes of play leave almost none); a
    rest of ``s`` seconds multiplies it by ``1 − rebound(s)``, where::

        rebound(s) = min(1, short·(1 − e^(−s/τ_short))·e^(−s/τ_fade) + (1 − e^(−s/τ_long)))

    With the defaults play rebounds strongly after a 5-minute break (rebound 0.57), less after
    25–45 minutes (0.40–0.37) — the paper's finding — and is back to fresh after a day.
    Habituation is per toy (a dict by toy name), so a changed toy restores play.

    With ``per_motif=True`` it is per toy *and* motion motif (:data:`MOTIFS`: still, or slow,
    brisk or fast, straight or turning; keys ``"<toy>/<motif>"``): the cat tires of a trick, not
    of the toy. While it plays, its appetite is ``1 − H`` of the motif the toy shows at that step,
    and only that motif's ``H`` grows; a session starts at the appetite ``1 − max(H)`` over the
    motifs (the stalest trick sets the mood). So a toy that repeats one motion (a fixed circle)
    fades faster over a day's sessions than one that varies its play. The default
    (``per_motif=False``) is the per-toy model above.
    """

    rate: float = 0.0064
    boredom: float = 0.1
    short: float = 0.7
    tau_short: float = 120.0
    tau_fade: float = 1800.0
    tau_long: float = 10800.0
    toy: str = "toy"
    levels: dict = field(default_factory=dict)
    per_motif: bool = False

    PARAMS = ("rate", "boredom", "short", "tau_short", "tau_fade", "tau_long")
    """The fields that make a cat's habituation (the batched cat holds them per world)."""

    def __post_init__(self):
        for name in self.PARAMS:
            if not is_real(getattr(self, name), lo=0.0, lo_open=True):
                fail("Habituation", name, getattr(self, name), "must be a positive number")
        check_bool("Habituation", "per_motif", self.per_motif)

    def _key(self, motif: int) -> str:
        return f"{self.toy}/{MOTIFS[motif]}" if self.per_motif else self.toy

    @property
    def level(self) -> float:
        """H for the current toy, 0 (fresh) … 1 (fully habituated); per motif, the largest."""
        if self.per_motif:
            return max(self.levels.get(self._key(k), 0.0) for k in range(len(MOTIFS)))
        return self.levels.get(self.toy, 0.0)

    @property
    def appetite(self) -> float:
        """``1 − level``: what a session starts from."""
        return 1.0 - self.level

    def appetite_for(self, motif: int) -> float:
        """The appetite while the toy shows `motif` (an index in :data:`MOTIFS`; per toy: any)."""
        return 1.0 - self.levels.get(self._key(motif), 0.0)

    def play(self, seconds: float, motif: int = 0) -> None:
        """Account `seconds` of engaged play with the current toy (showing `motif`, per motif)."""
        key = self._key(motif)
        h = self.levels.get(key, 0.0)
        self.levels[key] = 1.0 - (1.0 - h) * math.exp(-self.rate * seconds)

    def rebound(self, seconds: float) -> float:
        if not is_real(seconds, lo=0.0):
            raise ValueError(f"Habituation.rest(seconds={seconds!r}): must be a non-negative number")
        s = float(seconds)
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
    appetite and engaged time feeds it (per motif: ``motif`` is the toy's :data:`MOTIFS` index
    at the last step, from its speed and ``turn_rate``).

    Personality: with ``perception_noise`` > 0 the toy's position as seen is off by that much
    (two normal draws a step); with ``erratic`` > 0 a heading wobble turns the cat's velocity
    (one draw a step). At 0 (the defaults) neither draws, and the cat is exactly the plain one.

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
        check_instance("StalkingCat", "params", params, StalkingParams)
        if habituation is not None:
            check_instance("StalkingCat", "habituation", habituation, Habituation)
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
        self.interest = (min(p.initial_interest, floor + (p.initial_interest - floor) * app) if app < 1
                         else p.initial_interest)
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
        # the toy's path over the last 15 s (predictability): per step its position, its chord over
        # the half-window before it and 0.7 x the chord's length, a ring of n columns each written
        # twice (slots s and s + n), so that the window in time order is one view
        self._ring = np.zeros((5, 2 * n))
        self._ring_len = n
        self._count = 0               # positions appended this episode
        self._pending = deque()       # (due step, predicted x, y)
        self._err = [None, None]   # smoothed errors of the two predictors
        self.predictable = False    # the toy's motion was predictable at the last step
        self.turn_rate = 0.0        # rad/s: how fast the toy's heading turned (0.5 s chords)
        self.motif = 0              # the toy's motion motif at the last step (an index in MOTIFS)
        self._wobble = 0.0          # rad: an erratic cat's heading wobble
        self._step = 0

    # ------------------------------------------------------------------ perception
    def _perceive(self, world):
        t, i = self.toy_index, self.index
        self._toy_hist.append((world.x[t], world.y[t], world.vx[t], world.vy[t]))
        tx, ty, tvx, tvy = self._toy_hist[0] if len(self._toy_hist) > self.delay_steps else self._toy_hist[-1]
        noise = self.params.perception_noise
        if noise > 0:
            zx, zy = self.rng.standard_normal(2)
        if visible(world.shapes, world.x[i], world.y[i], tx, ty):
            if noise > 0:
                tx, ty = tx + noise * float(zx), ty + noise * float(zy)
            self._seen = (tx, ty, tvx, tvy)
            return True
        if self._seen is None:
            self._seen = (tx, ty, 0.0, 0.0)
        return False

    @property
    def _path(self) -> list:
        """The toy's positions for predictability, oldest first: (x, y) pairs (at most 15 s)."""
        return [(float(a), float(b)) for a, b in zip(*self._window()[:2])]

    def _window(self) -> np.ndarray:
        """(5, steps) view of the ring in time order (x, y, chord x, chord y, 0.7 x its length)."""
        n, c = self._ring_len, self._count
        return self._ring[:, :c] if c < n else self._ring[:, c % n:c % n + n]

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
        path = self._window()
        n_path = path.shape[1]
        preds = [None, None]
        m = self._half_window
        if n_path >= 2 * m:
            # constant speed and turn rate, from the chords of the last two half-windows (robust to
            # the jitter of discrete velocity levels)
            x0, y0 = float(path[0, n_path - 2 * m]), float(path[1, n_path - 2 * m])
            x1, y1 = float(path[0, n_path - m]), float(path[1, n_path - m])
            h1, h2 = math.atan2(y1 - y0, x1 - x0), math.atan2(y - y1, x - x1)
            v = math.hypot(x - x1, y - y1) / m
            w = math.atan2(math.sin(h2 - h1), math.cos(h2 - h1)) / m
            self.turn_rate = w / self.dt
            px, py, hh = x, y, h2 + w * m / 2
            for _ in range(h):
                hh += w
                px += v * math.cos(hh)
                py += v * math.sin(hh)
            preds[0] = (px, py)
            # the toy's own earlier motion from the nearest earlier point of its path heading the
            # same way (a repeated route: a figure-8, a circle driven on coarse levels)
            old = n_path - h - 5
            cvx, cvy = x - x1, y - y1  # the last half-window's chord
            cn = math.hypot(cvx, cvy)
            # (rows x and y, or the chord's x and y, in one operation: the same numbers, elementwise)
            e = path[:2, m:old] - np.array(((x,), (y,))) if old > h + m and cn > 0 else None
            # a hit needs a point within 0.1 m: with no |ex| < 0.11 every d2 >= 0.11 ** 2, no hit
            if e is not None and (np.abs(e[0]) < 0.11).any():
                e *= e
                d2 = e[0] + e[1]
                c = path[2:4, m:old] * np.array(((cvx,), (cvy,)))
                same = c[0] + c[1] > path[4, m:old] * cn
                j = int(np.argmin(np.where(same, d2, np.inf)))
                if same[j] and d2[j] < 0.1 ** 2:
                    j += m
                    preds[1] = (x + path[0, j + h] - path[0, j], y + path[1, j + h] - path[1, j])
            self._pending.append((step + h, preds))
        n, s = self._ring_len, self._count % self._ring_len
        if n_path >= m:  # the chord from the point a half-window earlier
            cx, cy = x - path[0, n_path - m], y - path[1, n_path - m]
            self._ring[:, s] = self._ring[:, s + n] = x, y, cx, cy, 0.7 * np.hypot(cx, cy)
        else:
            self._ring[:, s] = self._ring[:, s + n] = x, y, 0.0, 0.0, 0.0
        self._count += 1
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
        hab = self.habituation
        if hab is not None:
            self.motif = motif_of(speed, self.turn_rate, p.prey_speed[0])
        app = 1.0 if hab is None else hab.appetite_for(self.motif)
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
        if hab is not None:
            loss += hab.boredom * (1.0 - app)
        self.interest = min(1.0, max(0.0, self.interest + (gain * dt + bonus) * app - loss * dt))
        if hab is not None and world.engaged[i]:
            hab.play(dt, self.motif)

    # ------------------------------------------------------------------ behaviour
    def desired_velocity(self, world):
        vx, vy = self._hunt(world)
        e = self.params.erratic
        if e > 0:  # the heading wobble, an Ornstein-Uhlenbeck angle of standard deviation e
            decay = math.exp(-self.dt / WOBBLE_TAU)
            z = float(self.rng.standard_normal())
            self._wobble = decay * self._wobble + e * math.sqrt(1.0 - decay * decay) * z
            if self.phase != "pounce":
                c, s = math.cos(self._wobble), math.sin(self._wobble)
                vx, vy = c * vx - s * vy, s * vx + c * vy
        return vx, vy

    def _hunt(self, world):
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
