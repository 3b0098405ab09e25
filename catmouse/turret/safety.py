"""The safety layer: below the policy, and no policy, argument or exception can bypass it.

:class:`SafetyLayer` turns whatever the policy wants (a floor target, laser on or off) and whatever
the tracker says (cat fixes) into servo angles and a laser state that are safe, once per tick::

    decision = safety.step(now, target=(x, y), fixes=cat_fixes, laser=True, current=servo_angles)
    backend.set_angles(decision.pan, decision.tilt); backend.laser(decision.laser_on)

What it enforces, in order (each intervention is named in ``decision.reasons`` and recorded, on
its rising edge, in :attr:`SafetyLayer.interventions` and the ``catmouse.turret.safety`` logger):

* **Latched stops** (laser off, servos home, until :meth:`SafetyLayer.reset`): an emergency stop
  (:meth:`SafetyLayer.estop`, from the API, a signal or a key) and the anomalies: a non-finite input
  (``non_finite_input``), a tracker jump faster than a cat can move (``tracker_jump``, default
  15 m/s), a cat not seen for more than 5 s (``cat_lost``).
* **Laser off for this tick**: any invalid input — an unparseable or out-of-room fix
  (``invalid_fix``), a fix whose timestamp does not advance (``stale_fix``), a cat without a fresh
  fix (``cat_unseen``: its head cannot be protected), a target beyond ``max_abs_coord``
  (``invalid_target``), no target (``no_target``), a clock that does not advance (``invalid_clock``);
  the watchdog (``watchdog``: the command is older than 500 ms → laser off and servos home); the
  session budget (``session_limit``: 20 min, then ``resting`` for 10 min, laser off and home).
* **Target moved to the nearest allowed point**: outside the arena (``outside_arena``), inside or
  near a prohibited polygon (``prohibited_zone``), within the keep-out radius of a cat's head
  (``keepout``), a beam that would cross the sphere around a head (``beam_over_head``: the beam
  passes over the cat when the cat is between the turret and the target), beyond the turret's reach
  (``out_of_range``; inside ``min_range`` the pan is held: ``hold_pan``). If no allowed point is
  found: ``no_safe_point``, laser off.
* **Aiming is continuous**: of the two pan/tilt solutions for a floor point
  (:func:`~catmouse.turret.geometry.aim_solutions`), the one within the servos' travel nearest the
  last command is taken, so a target near the nadir does not flip the pan by a half-turn.
* **Large moves dark** (``large_move``): while the servos are more than
  :attr:`SafetyConfig.large_move_deg` (default 20°, either axis) from the angles aimed at, the
  laser is off: a move across the room, or to the other solution of the aim, is never made lit.
* **Servo limits**: the slew-rate limit (``slew_limit``) and the travel limits (always applied).
  Then the beam of the angles actually commanded, and its sweep from where the servos are, is checked
  again; if it crosses anything not allowed, the laser is off while it moves (``beam_blocked``).

Threads: :meth:`SafetyLayer.step`, :meth:`~SafetyLayer.ingest`, :meth:`~SafetyLayer.estop`,
:meth:`~SafetyLayer.reset` and :meth:`~SafetyLayer.refuse_input` hold one reentrant lock, so a reset
or an emergency stop from another thread falls between two ticks, never inside one. The laser
itself is gated again at the backend (:meth:`~catmouse.turret.backends.ServoBackend.laser`), where
the runtime checks :attr:`SafetyLayer.latched` under the backend's lock before every laser-on write.

:meth:`SafetyLayer.step` runs these as named stages, in this order: :meth:`~SafetyLayer._advance_clock`,
:meth:`~SafetyLayer._track_cats`, :meth:`~SafetyLayer._check_target`, :meth:`~SafetyLayer._check_command_age`,
:meth:`~SafetyLayer._check_feedback`, :meth:`~SafetyLayer._check_stops`, :meth:`~SafetyLayer._place_target`,
:meth:`~SafetyLayer._check_large_move`, :meth:`~SafetyLayer._limit_slew`, :meth:`~SafetyLayer._decide_laser`,
:meth:`~SafetyLayer._check_sweep`, :meth:`~SafetyLayer._record_reasons`; each says which reasons it adds.

Nothing here imports hardware libraries, pymunk or the env. Every function is pure except
:class:`SafetyLayer`, whose state is explicit and whose time is passed in. The session budget is
:class:`~catmouse.turret.budget.SessionBudget` (re-exported here).
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from catmouse.core.config import HEAD_KEEP_OUT
from catmouse.core.polygons import closest_on_edge, edge_distance, edge_distance_many, in_polygon_many
from catmouse.core.polygons import in_polygon as point_in_polygon
from catmouse.turret.budget import SessionBudget
from catmouse.turret.calibration import Calibration
from catmouse.turret.geometry import Unreachable, aim_solutions, beam, beam_origin_many

__all__ = [
    "CatFix",
    "SafetyConfig",
    "SafetyDecision",
    "Intervention",
    "SessionBudget",
    "SafetyLayer",
    "point_in_polygon",
    "segment_sphere_distance",
    "action_pair",
    "LATCHING",
]

log = logging.getLogger("catmouse.turret.safety")

LATCHING = frozenset({"non_finite_input", "tracker_jump", "cat_lost"})
"""Anomalies that latch the stop until an explicit reset."""


def _isfinite_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _not_a_number(v) -> bool:
    """A string, bytes, a bool, or a numpy value of a bool/string/object dtype: values ``float()``
    would turn into a number (``float("0.5")``, ``float(True)``) but that are not one."""
    if isinstance(v, (str, bytes, bool, np.bool_)):
        return True
    kind = getattr(getattr(v, "dtype", None), "kind", None)
    return isinstance(kind, str) and kind in "bOSUV"


def action_pair(action) -> tuple[float, float, str]:
    """A policy's action ``(ax, ay)`` as two floats and ``""``; ``(nan, nan, why)`` when a component
    is not a number (a string, a bool: ``why`` names the value), which the runtime treats as a
    non-finite action. An action that is not a pair, or a component ``float()`` refuses, raises
    ``TypeError`` / ``ValueError`` (a policy error)."""
    ax, ay = action
    bad = [v for v in (ax, ay) if _not_a_number(v)]
    if bad:
        why = ", ".join(f"{v!r} is a {type(v).__name__}, not a number" for v in bad)
        return math.nan, math.nan, f"action {action!r}: {why}"[:200]
    return float(ax), float(ay), ""


@dataclass(frozen=True)
class CatFix:
    """One position report of one cat, as a cat source delivers it.

    Attributes:
        id: the cat (``"cat_0"`` …).
        t: the source's timestamp (s); must increase from one fix of a cat to the next.
        x, y: room-frame floor position (m) of the tracked point (harness).
        received: the runtime clock (s) when the report arrived.
        heading: where the cat's head points (rad, room frame), ``None`` when unknown; with it the
            keep-out is centred ``head_offset`` ahead of the tracked point, without it the keep-out
            grows by ``head_offset`` all around.
        problem: non-empty when the source could not turn its input into a position (the text
            says why); the safety layer treats it as an invalid input.
    """

    id: str
    t: float
    x: float
    y: float
    received: float
    heading: float | None = None
    problem: str = ""


@dataclass(frozen=True)
class SafetyConfig:
    """The safety layer's numbers (SI units, degrees for angles).

    The floor distances (``keepout_radius``, ``arena_margin``, ``zone_margin``) are what the dot
    keeps on the floor; :class:`SafetyLayer` adds the calibration's promised worst floor error
    (``calibration.fit.floor_error_m``) to each, since the dot lands up to that far from its aim.

    Attributes:
        keepout_radius: the dot stays this far (m, on the floor) from the centre of a cat's head
            (``catmouse.core.config.HEAD_KEEP_OUT``, the simulator's ``head_keep_out`` too).
        head_offset: distance (m) from the tracked point to the head centre; added to the radii
            when the heading is unknown.
        head_height: height (m) of the head-sphere centre above the floor.
        head_radius: radius (m) of the sphere around the head that the beam must not cross.
        arena_margin: the dot stays this far (m) inside the room's walls.
        zone_margin: the dot stays this far (m) outside every prohibited polygon.
        max_slew_dps: the servo command changes at most this fast (deg/s, each axis).
        max_dt: longest tick (s) the slew limit accounts for (a stalled loop does not buy a jump).
        watchdog_s: a command older than this → laser off and servos home.
        fix_fresh_s: a cat whose last fix is older than this is unseen → laser off.
        cat_lost_s: a cat unseen for longer than this → latched ``cat_lost``.
        max_cat_speed: a fix implying a faster move (m/s) → latched ``tracker_jump``.
        jump_min_dt: the speed check divides by at least this (s), so tracker noise between two
            fixes a millisecond apart is not a jump.
        cat_room_margin: a fix further than this (m) outside the room is invalid.
        max_abs_coord: a target coordinate beyond this (m) is invalid, not clamped.
        session_limit_s: longest session (s), PlayMeow §IV-F: 20 min.
        rest_s: rest after a session (s): 10 min.
        sweep_step_deg: the commanded beam's sweep is checked every this many degrees.
        large_move_deg: while the servos are further than this (deg, either axis) from the angles
            the layer aims at, the laser is off (``large_move``): no move larger than this, such as
            a jump across the room or a flip to the other solution of the aim near the nadir, is
            made with the beam on. Above the largest step one tick of tracking needs (the slew
            limit allows 7.2° a tick at 50 Hz).
        late_periods: the runtime's watchdog turns the laser off when the loop has not ticked for
            this many periods, until a tick runs on time again (the 500 ms ``watchdog_s`` trip,
            which also homes the servos and latches the stop, is separate).
    """

    keepout_radius: float = HEAD_KEEP_OUT
    head_offset: float = 0.15
    head_height: float = 0.22
    head_radius: float = 0.12
    arena_margin: float = 0.05
    zone_margin: float = 0.05
    max_slew_dps: float = 360.0
    max_dt: float = 0.1
    watchdog_s: float = 0.5
    fix_fresh_s: float = 0.25
    cat_lost_s: float = 5.0
    max_cat_speed: float = 15.0
    jump_min_dt: float = 0.02
    cat_room_margin: float = 0.5
    max_abs_coord: float = 100.0
    session_limit_s: float = 1200.0
    rest_s: float = 600.0
    sweep_step_deg: float = 1.0
    large_move_deg: float = 20.0
    late_periods: float = 3.0

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if not _isfinite_num(v):
                raise ValueError(f"SafetyConfig.{name} must be a finite number, got {v!r}")
            if v < 0 or (v == 0 and name not in ("head_offset", "arena_margin", "zone_margin")):
                raise ValueError(f"SafetyConfig.{name} must be > 0, got {v!r}")
        if self.head_radius >= self.head_height + self.keepout_radius:
            raise ValueError(
                f"SafetyConfig.head_radius ({self.head_radius!r}) must be < head_height + keepout_radius")

    @classmethod
    def from_dict(cls, d: dict) -> "SafetyConfig":
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"SafetyConfig: unknown field {sorted(unknown)[0]!r}")
        return cls(**d)


@dataclass(frozen=True)
class SafetyDecision:
    """What the backend must do this tick.

    Attributes:
        pan, tilt: servo angles to command (deg), always within the travel limits.
        laser_on: whether the laser may be on.
        target: the floor point the safety layer aims at (the policy's, or the nearest allowed
            one), ``None`` when there is none (homing, holding).
        dot: where the beam of ``(pan, tilt)`` lands, ``None`` when it does not hit the floor in range.
        reasons: names of the interventions in force this tick (empty: none).
        home: the servos are being sent home.
    """

    pan: float
    tilt: float
    laser_on: bool
    target: tuple[float, float] | None
    dot: tuple[float, float] | None
    reasons: tuple[str, ...]
    home: bool

    @property
    def safety_text(self) -> str:
        return ";".join(self.reasons)


@dataclass(frozen=True)
class Intervention:
    t: float
    reason: str
    detail: str = ""


# ------------------------------------------------------------------------------------------------
# Pure helpers
# ------------------------------------------------------------------------------------------------


def segment_sphere_distance(o: Sequence[float], p: Sequence[float], c: Sequence[float]) -> float:
    """Distance from point ``c`` to the segment ``o``–``p`` (3D)."""
    dx, dy, dz = p[0] - o[0], p[1] - o[1], p[2] - o[2]
    wx, wy, wz = c[0] - o[0], c[1] - o[1], c[2] - o[2]
    l2 = dx * dx + dy * dy + dz * dz
    s = 0.0 if l2 == 0 else max(0.0, min(1.0, (wx * dx + wy * dy + wz * dz) / l2))
    return math.sqrt((wx - s * dx) ** 2 + (wy - s * dy) ** 2 + (wz - s * dz) ** 2)


@dataclass(frozen=True)
class _Head:
    """Keep-out geometry of one cat this tick: floor disc and beam sphere."""

    x: float
    y: float
    r_floor: float
    z: float
    r_sphere: float


# ------------------------------------------------------------------------------------------------
# The layer
# ------------------------------------------------------------------------------------------------


@dataclass
class _Track:
    t: float
    x: float
    y: float
    received: float
    heading: float | None
    speed: float = 0.0


class SafetyLayer:
    """The stateful safety layer for one turret (see the module docstring).

    Args:
        calibration: the installation (pose, servo limits, ranges, arena and prohibited zones).
        config: the safety numbers.
        cat_ids: the cats that must be tracked; a fix for another id is invalid input.
        budget: the session budget (default: in-memory, with the config's limit and rest).
    """

    def __init__(self, calibration: Calibration, config: SafetyConfig | None = None,
                 cat_ids: Iterable[str] = ("cat_0",), budget: SessionBudget | None = None) -> None:
        self.cal = calibration
        self.cfg = config or SafetyConfig()
        self.cat_ids = tuple(cat_ids)
        if not self.cat_ids or len(set(self.cat_ids)) != len(self.cat_ids):
            raise ValueError(f"cat_ids must be distinct and not empty, got {self.cat_ids!r}")
        self.budget = budget or SessionBudget(self.cfg.session_limit_s, self.cfg.rest_s)
        self.interventions: list[Intervention] = []
        self._latched: str | None = None
        self._tracks: dict[str, _Track] = {}
        self._pending_why: dict[str, str] = {}
        self._first_seen_deadline: float | None = None
        self._last_now: float | None = None
        s = self.cal.servos
        self._cmd = (s.home_pan, s.home_tilt)
        self._active: frozenset[str] = frozenset()
        # The dot lands up to the fit's promised floor error from where the layer aims it: every
        # floor margin (walls, zones, head keep-outs) grows by that much.
        self.floor_error_m = float((calibration.fit.floor_error_m if calibration.fit else None) or 0.0)
        self.zone_margin = self.cfg.zone_margin + self.floor_error_m
        self.keepout_radius = self.cfg.keepout_radius + self.floor_error_m
        a = self.cal.arena
        m = self.cfg.arena_margin + self.floor_error_m
        self._box = (m, m, a.width - m, a.height - m)
        self._zones = a.prohibited
        self._lock = threading.RLock()

    # -- latched stop --------------------------------------------------------------------------
    @property
    def latched(self) -> str | None:
        """The reason of the latched stop in force, ``None`` when not stopped."""
        return self._latched

    def estop(self, reason: str = "api", now: float | None = None) -> None:
        """Latch an emergency stop: laser off and servos home until :meth:`reset`. From another
        thread it waits for a tick in progress to finish (its decision is still gated at the
        backend, see the module docstring)."""
        with self._lock:
            if self._latched is None:
                self._latched = f"estop:{reason}"
                self._record(now, self._latched, "")

    def reset(self, now: float | None = None) -> None:
        """Clear a latched stop (emergency stop or anomaly). The only way to clear it. Takes effect
        between two ticks: the next :meth:`step` is the first to see it."""
        with self._lock:
            if self._latched is not None:
                self._record(now, "reset", self._latched)
            self._latched = None

    def refuse_input(self, now: float | None, detail: str) -> None:
        """Latch ``non_finite_input`` for an input that is not a number (``detail`` says which),
        as a non-finite one would."""
        with self._lock:
            self._latch(now, "non_finite_input", detail)

    def _latch(self, now: float | None, reason: str, detail: str) -> None:
        if self._latched is None:
            self._latched = reason
            self._record(now, reason, detail)

    def _record(self, now: float | None, reason: str, detail: str) -> None:
        t = self._last_now if now is None else now
        t = float("nan") if t is None else t
        self.interventions.append(Intervention(t, reason, detail))
        log.warning("turret safety at t=%.3f: %s %s", t, reason, detail)

    # -- cats ----------------------------------------------------------------------------------
    def fresh_cats(self, now: float) -> dict[str, tuple[float, float]]:
        """Positions of the cats whose last accepted fix is fresh (``fix_fresh_s``) at ``now``."""
        out = {}
        for cid, tr in self._tracks.items():
            if 0.0 <= now - tr.received <= self.cfg.fix_fresh_s:
                out[cid] = (tr.x, tr.y)
        return out

    def keepout_circles(self) -> tuple[tuple[float, float, float], ...]:
        """The head keep-out circles ``(x, y, radius)`` of the tracked cats, as :meth:`step` places
        them at the time of each cat's last fix (the head ahead of the body along its heading; a
        cat without a heading gets the circle around the body, widened by the head offset)."""
        cfg = self.cfg
        out = []
        for cid in self.cat_ids:
            tr = self._tracks.get(cid)
            if tr is None:
                continue
            if tr.heading is None:
                out.append((tr.x, tr.y, self.keepout_radius + cfg.head_offset))
            else:
                out.append((tr.x + cfg.head_offset * math.cos(tr.heading),
                            tr.y + cfg.head_offset * math.sin(tr.heading), self.keepout_radius))
        return tuple(out)

    def ingest(self, now: float, fixes: Sequence[CatFix]) -> None:
        """Take in cat fixes before the next :meth:`step` (which also accepts them directly); the
        problems found are reported by that step. Lets the runtime show the policy this tick's fixes."""
        with self._lock:
            self._ingest_now(now, fixes)

    def _ingest_now(self, now: float, fixes: Sequence[CatFix]) -> None:
        try:
            fixes = tuple(fixes)
        except TypeError:
            self._pending_why.setdefault("invalid_fix", f"fixes is not a sequence: {fixes!r}"[:120])
            return
        if not _isfinite_num(now):
            now = self._last_now if self._last_now is not None else 0.0
        self._ingest(fixes, now, self._pending_why)

    def _ingest(self, fixes: Sequence[CatFix], now: float, why: dict[str, str]) -> None:
        cfg, a = self.cfg, self.cal.arena
        for f in fixes:
            if not isinstance(f, CatFix):
                why.setdefault("invalid_fix", f"not a CatFix: {f!r}"[:120])
                continue
            if f.problem:
                why.setdefault("invalid_fix", f"{f.id}: {f.problem}"[:200])
                continue
            vals = (f.t, f.x, f.y, f.received) + (() if f.heading is None else (f.heading,))
            if not all(_isfinite_num(v) for v in vals):
                if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
                    self._latch(now, "non_finite_input", f"fix {f!r}")
                    why.setdefault("non_finite_input", "")
                else:
                    why.setdefault("invalid_fix", f"non-numeric fix {f!r}"[:200])
                continue
            if f.id not in self.cat_ids:
                why.setdefault("invalid_fix", f"unknown cat id {f.id!r}")
                continue
            mg = cfg.cat_room_margin
            if not (-mg <= f.x <= a.width + mg and -mg <= f.y <= a.height + mg) or abs(f.t) > 1e12:
                why.setdefault("invalid_fix", f"{f.id} at ({f.x:.3g}, {f.y:.3g}) t={f.t:.3g} is "
                               "outside the room")
                continue
            if f.received > now + 1e-6 or now - f.received > cfg.fix_fresh_s:
                why.setdefault("stale_fix", f"{f.id} received at {f.received:.3f}, now {now:.3f}")
                continue
            tr = self._tracks.get(f.id)
            if tr is not None:
                dt = f.t - tr.t
                if dt <= 0:
                    why.setdefault("stale_fix", f"{f.id} timestamp {f.t!r} does not advance past {tr.t!r}")
                    continue
                dist = math.hypot(f.x - tr.x, f.y - tr.y)
                speed = dist / max(dt, cfg.jump_min_dt)
                if speed > cfg.max_cat_speed:
                    self._latch(now, "tracker_jump", f"{f.id} moved {dist:.2f} m in {dt:.3f} s")
                    why.setdefault("tracker_jump", "")
                tr.t, tr.x, tr.y, tr.received, tr.heading = f.t, f.x, f.y, f.received, f.heading
                tr.speed = min(dist / max(dt, cfg.jump_min_dt), cfg.max_cat_speed)
            else:
                self._tracks[f.id] = _Track(f.t, f.x, f.y, f.received, f.heading)

    def _heads(self, now: float, why: dict[str, str]) -> list[_Head]:
        cfg = self.cfg
        heads = []
        for cid in self.cat_ids:
            tr = self._tracks.get(cid)
            if tr is None:
                if self._first_seen_deadline is not None and now > self._first_seen_deadline:
                    self._latch(now, "cat_lost", f"{cid} never seen")
                why.setdefault("cat_unseen", f"{cid} not seen yet")
                continue
            age = now - tr.received
            if age > cfg.fix_fresh_s:
                why.setdefault("cat_unseen", f"{cid} last seen {age:.2f} s ago")
                if age > cfg.cat_lost_s:
                    self._latch(now, "cat_lost", f"{cid} not seen for {age:.1f} s")
            grow = tr.speed * max(age, 0.0)  # where the cat may have gone since the fix
            if tr.heading is None:
                hx, hy, extra = tr.x, tr.y, cfg.head_offset
            else:
                hx = tr.x + cfg.head_offset * math.cos(tr.heading)
                hy = tr.y + cfg.head_offset * math.sin(tr.heading)
                extra = 0.0
            heads.append(_Head(hx, hy, self.keepout_radius + extra + grow, cfg.head_height,
                               cfg.head_radius + extra + grow))
        return heads

    # -- allowed points ------------------------------------------------------------------------
    def violation(self, x: float, y: float, heads: Sequence[_Head], angles: tuple[float, float] | None = None,
                  check_reach: bool = True, margins: bool = True) -> str | None:
        """The first rule the floor point ``(x, y)`` breaks, or ``None`` when the dot may go there.

        ``angles`` (servo degrees), when given, are the angles the beam is at (else computed).
        ``margins=False`` (the sweep check between ticks) drops the arena and zone margins — the
        walls and the polygons themselves stay forbidden, widened by the calibration's promised
        floor error, as do the keep-outs with their full radii."""
        e = self.floor_error_m  # without margins, still the fit's promised error
        x0, y0, x1, y1 = self._box if margins else (e, e, self.cal.arena.width - e, self.cal.arena.height - e)
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            return "outside_arena"
        zm = self.zone_margin if margins else e
        for poly in self._zones:
            if point_in_polygon(x, y, poly) or (zm > 0 and edge_distance(x, y, poly) < zm):
                return "prohibited_zone"
        for h in heads:
            if (x - h.x) ** 2 + (y - h.y) ** 2 < h.r_floor * h.r_floor:
                return "keepout"
        cal = self.cal
        if angles is None:
            if not check_reach:
                raise ValueError("violation(): need angles when check_reach is False")
            angles = cal.angles_for(x, y)
            if angles is None:
                return "out_of_range"
        elif check_reach:
            rho = math.hypot(x - cal.pose.x, y - cal.pose.y)
            if not (cal.min_range <= rho <= cal.max_range and cal.servos.within(*angles)):
                return "out_of_range"
        if heads:
            bp, bd = cal.servos.to_beam(*angles)
            origin, _ = beam(cal.pose, bp, bd)
            for h in heads:
                if segment_sphere_distance(origin, (x, y, 0.0), (h.x, h.y, h.z)) < h.r_sphere:
                    return "beam_over_head"
        return None

    def _allowed_many(self, xy: np.ndarray, heads: Sequence[_Head]) -> np.ndarray:
        x0, y0, x1, y1 = self._box
        x, y = xy[:, 0], xy[:, 1]
        ok = np.isfinite(x) & np.isfinite(y) & (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        zm = self.zone_margin
        for poly in self._zones:
            with np.errstate(divide="ignore", invalid="ignore"):
                inside = in_polygon_many(x, y, poly)
            ok &= ~inside & ~(edge_distance_many(x, y, poly) < zm)
        for h in heads:
            ok &= (x - h.x) ** 2 + (y - h.y) ** 2 >= h.r_floor * h.r_floor
        sp, st, reach = self.cal.reachable_many(xy)
        ok &= reach
        if heads and ok.any():
            idx = np.flatnonzero(ok)
            s = self.cal.servos
            bp = (sp[idx] - s.pan_zero) * s.pan_sign
            bd = (st[idx] - s.tilt_zero) * s.tilt_sign
            o = beam_origin_many(self.cal.pose, bp, bd)
            p = np.column_stack([xy[idx], np.zeros(len(idx))])
            d = p - o
            l2 = np.maximum((d * d).sum(1), 1e-300)
            for h in heads:
                c = np.array([h.x, h.y, h.z])
                w = c - o
                s_ = np.clip((w * d).sum(1) / l2, 0.0, 1.0)
                dist = np.linalg.norm(w - s_[:, None] * d, axis=1)
                bad = dist < h.r_sphere
                ok[idx[bad]] = False
        return ok

    def nearest_allowed(self, x: float, y: float, heads: Sequence[_Head]) -> tuple[float, float] | None:
        """An allowed floor point near ``(x, y)`` (the nearest among the candidates: projections
        onto the arena, keep-out circles, zone edges and range circles, rings of samples around
        the target, then a bisection toward the target), or ``None`` when none is allowed."""
        cal = self.cal
        x0, y0, x1, y1 = self._box
        eps = 1e-6  # candidates a hair inside the limits: the beam's round trip moves the dot by ~1e-15 m
        cx, cy = min(max(x, x0 + eps), x1 - eps), min(max(y, y0 + eps), y1 - eps)
        cands = [(cx, cy)]
        for h in heads:
            for (px, py) in ((x, y), (cx, cy)):
                dx, dy = px - h.x, py - h.y
                d = math.hypot(dx, dy)
                if d < h.r_floor:
                    ux, uy = (dx / d, dy / d) if d > 1e-12 else (1.0, 0.0)
                    r = h.r_floor * (1 + 1e-6) + eps
                    cands.append((h.x + ux * r, h.y + uy * r))
        zm = self.zone_margin
        for poly in self._zones:
            n = len(poly)
            for i in range(n):
                ax, ay = poly[i - 1]
                bx, by = poly[i]
                qx, qy = closest_on_edge(cx, cy, ax, ay, bx, by)
                ex, ey = bx - ax, by - ay
                nx, ny = ey, -ex  # a normal; try both sides
                nl = math.hypot(nx, ny)
                for sgn in (1.0, -1.0):
                    cands.append((qx + sgn * nx / nl * (zm + 1e-4), qy + sgn * ny / nl * (zm + 1e-4)))
        px, py = cal.pose.x, cal.pose.y
        dx, dy = cx - px, cy - py
        rho = math.hypot(dx, dy)
        if rho > 1e-12:
            for r in (cal.min_range + 1e-4, cal.max_range - 1e-4):
                cands.append((px + dx / rho * r, py + dy / rho * r))
        diag = math.hypot(x1 - x0, y1 - y0)
        radii = np.geomspace(0.005, diag, 28)
        ang = np.linspace(0.0, 2 * math.pi, 36, endpoint=False)
        ring = np.stack([np.cos(ang), np.sin(ang)], 1)
        samples = (radii[:, None, None] * ring[None, :, :]).reshape(-1, 2) + np.array([cx, cy])
        pts = np.vstack([np.array(cands), samples])
        ok = self._allowed_many(pts, heads)
        if not ok.any():
            return None
        good = pts[ok]
        dd = np.hypot(good[:, 0] - x, good[:, 1] - y)
        i = int(np.argmin(dd))
        bx, by = float(good[i, 0]), float(good[i, 1])
        if self.violation(bx, by, heads) is not None:  # the batch and the scalar checks disagree
            return None
        lo, hi = (bx, by), (x, y)
        for _ in range(20):  # move toward the target while allowed
            mx, my = 0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])
            if self.violation(mx, my, heads) is None:
                lo = (mx, my)
            else:
                hi = (mx, my)
        return lo

    # -- the step --------------------------------------------------------------------------------
    def step(self, now: float, target: tuple[float, float] | None, fixes: Sequence[CatFix] = (), *,
             laser: bool = True, command_time: float | None = None,
             current: tuple[float, float] | None = None) -> SafetyDecision:
        """One tick. See the module docstring for what is enforced; each stage below says what it
        decides and which reasons it adds to ``why`` (reason → detail, in the order added, which
        is the order of ``decision.reasons``).

        Args:
            now: the runtime clock (s); must not go backwards.
            target: the policy's floor point (m), or ``None``.
            fixes: the cat fixes received since the last tick, oldest first.
            laser: whether the policy wants the laser on.
            command_time: when the command was produced (s, runtime clock); default ``now``.
            current: where the servos are (servo degrees), if the backend knows; the slew limit and
                the sweep check start there, else at the last command.
        """
        with self._lock:  # an e-stop or reset from another thread falls between two ticks
            why: dict[str, str] = {}
            now, dt = self._advance_clock(now, why)  # from here on, the clock the layer uses
            heads = self._track_cats(now, fixes, why)
            # the command: what the policy asks for, how old it is, where the servos say they are
            tgt = self._check_target(now, target, why)
            home = self._check_command_age(now, command_time, why)
            current = self._check_feedback(current, why)
            home |= self._check_stops(now, why)  # always called: the budget ticks every tick
            # where to aim, and how far the servos go this tick
            aim_pt, desired = self._place_target(tgt, heads, home, why)
            start = current if current is not None else self._cmd
            self._check_large_move(start, desired, aim_pt, why)
            cmd = self._limit_slew(desired, dt, why)
            # the beam we really command, and its sweep from where the servos are
            dot = self.cal.floor_point(*cmd)
            laser_on = self._decide_laser(laser, aim_pt, why) and self._check_sweep(start, cmd, heads, why)
            reasons = self._record_reasons(now, why)
            return SafetyDecision(cmd[0], cmd[1], laser_on, aim_pt, dot, reasons, home)

    # -- the stages of a step, in order ----------------------------------------------------------
    def _advance_clock(self, now, why: dict[str, str]) -> tuple[float, float]:
        """The clock this tick uses and the tick's length ``dt`` (s, at most ``max_dt``; 0 on the
        first tick). A clock that is not a number or goes backwards holds the last one
        (``invalid_clock``; a non-finite number also latches ``non_finite_input``). The first tick
        starts the ``cat_lost_s`` deadline for cats never seen."""
        cfg = self.cfg
        if not _isfinite_num(now):
            if isinstance(now, (int, float)) and not isinstance(now, bool):
                self._latch(None, "non_finite_input", f"now={now!r}")
            why["invalid_clock"] = f"now={now!r}"
            now_eff = self._last_now if self._last_now is not None else 0.0
        elif self._last_now is not None and now < self._last_now:
            why["invalid_clock"] = f"now={now!r} < {self._last_now!r}"
            now_eff = self._last_now
        else:
            now_eff = float(now)
        dt = 0.0 if self._last_now is None else min(max(now_eff - self._last_now, 0.0), cfg.max_dt)
        if self._first_seen_deadline is None:
            self._first_seen_deadline = now_eff + cfg.cat_lost_s
        self._last_now = now_eff
        return now_eff, dt

    def _track_cats(self, now: float, fixes: Sequence[CatFix], why: dict[str, str]) -> list[_Head]:
        """Take in this tick's fixes (and report the problems of those :meth:`ingest` took in
        since the last tick), then the keep-out geometry of every cat (:meth:`_heads`). Reasons:
        ``invalid_fix``, ``stale_fix``, ``cat_unseen`` (laser off this tick); ``non_finite_input``,
        ``tracker_jump``, ``cat_lost`` (latched)."""
        self._ingest_now(now, fixes)
        for k, v in self._pending_why.items():
            why.setdefault(k, v)
        self._pending_why = {}
        return self._heads(now, why)

    def _check_target(self, now: float, target, why: dict[str, str]) -> tuple[float, float] | None:
        """The policy's target as two floats, or ``None`` when there is none (``no_target``), it is
        not a pair of numbers or lies beyond ``max_abs_coord`` (``invalid_target``), or it is not
        finite (latches ``non_finite_input``)."""
        if target is None:
            why["no_target"] = ""
            return None
        try:
            tx, ty = target
        except (TypeError, ValueError):
            why["invalid_target"] = f"target {target!r} is not a pair"[:120]
            return None
        if isinstance(tx, bool) or isinstance(ty, bool) or not isinstance(tx, (int, float, np.floating)) \
                or not isinstance(ty, (int, float, np.floating)):
            why["invalid_target"] = f"target {target!r} is not numeric"[:120]
        elif not (math.isfinite(tx) and math.isfinite(ty)):
            self._latch(now, "non_finite_input", f"target {target!r}")
            why["non_finite_input"] = ""
        elif abs(tx) > self.cfg.max_abs_coord or abs(ty) > self.cfg.max_abs_coord:
            why["invalid_target"] = f"target {target!r} is beyond {self.cfg.max_abs_coord} m"
        else:
            return (float(tx), float(ty))
        return None

    def _check_command_age(self, now: float, command_time, why: dict[str, str]) -> bool:
        """The watchdog: whether the servos go home because the command is older than
        ``watchdog_s`` or from the future (``watchdog``), or its time is not a number
        (``invalid_target``; a non-finite number latches ``non_finite_input``)."""
        ct = now if command_time is None else command_time
        if not _isfinite_num(ct):
            if isinstance(ct, (int, float)) and not isinstance(ct, bool):
                self._latch(now, "non_finite_input", f"command_time={ct!r}")
                why["non_finite_input"] = ""
            else:
                why["invalid_target"] = f"command_time {ct!r} is not a number"
            return True
        if now - ct > self.cfg.watchdog_s or ct > now + 1e-6:
            why["watchdog"] = f"command from t={ct:.3f}, now {now:.3f}"
            return True
        return False

    def _check_feedback(self, current, why: dict[str, str]) -> tuple[float, float] | None:
        """The servos' reported angles as two floats, ``None`` when not reported or not a pair of
        finite numbers (``invalid_feedback``: the slew limit and sweep then start at the last
        command)."""
        if current is None:
            return None
        try:
            c0, c1 = current
            if not (_isfinite_num(c0) and _isfinite_num(c1)):
                raise ValueError
            return (float(c0), float(c1))
        except (TypeError, ValueError):
            why["invalid_feedback"] = f"servo feedback {current!r}"[:120]
            return None

    def _check_stops(self, now: float, why: dict[str, str]) -> bool:
        """Advance the session budget, then whether the servos go home and the laser stays off for
        the budget (``session_limit``, ``resting``) or a latched stop (its reason: an ``estop:…``,
        or an anomaly of :data:`LATCHING`, including one latched earlier in this tick)."""
        stop = False
        budget = self.budget.tick(now)
        if budget is not None:
            why[budget] = ""
            stop = True
        latched = self._latched
        if latched is not None:
            why[latched] = ""
            stop = True
        return stop

    def _place_target(self, tgt: tuple[float, float] | None, heads: Sequence[_Head], home: bool,
                      why: dict[str, str]) -> tuple[tuple[float, float] | None, tuple[float, float]]:
        """The floor point aimed at (``None``: none) and the servo angles wanted for it: home when
        ``home``; the target itself when allowed; else (naming the first rule it breaks:
        ``outside_arena``, ``prohibited_zone``, ``keepout``, ``out_of_range``,
        ``beam_over_head``) below the turret the point on the current pan's line (``hold_pan``),
        or the nearest allowed point; ``no_safe_point`` when there is none. With no point, the
        angles stay at the last command."""
        cal = self.cal
        aim_pt = None
        desired = None
        if home:
            desired = (cal.servos.home_pan, cal.servos.home_tilt)
        elif tgt is not None:
            v = self.violation(tgt[0], tgt[1], heads)
            if v is None:
                aim_pt = tgt
            else:
                why[v] = ""  # the first rule the target breaks
                aim_pt = None
                rho = math.hypot(tgt[0] - cal.pose.x, tgt[1] - cal.pose.y)
                if rho < cal.min_range:
                    held = self._held_pan_point(heads)
                    if held is not None:
                        aim_pt = held
                        why["hold_pan"] = ""
                if aim_pt is None:
                    aim_pt = self.nearest_allowed(tgt[0], tgt[1], heads)
                if aim_pt is None:
                    why["no_safe_point"] = ""
            if aim_pt is not None:
                desired = self._angles_near(aim_pt)
                if desired is None:  # cannot happen for an allowed point; be safe anyway
                    why["no_safe_point"] = ""
                    aim_pt = None
        if desired is None:
            desired = self._cmd
        return aim_pt, desired

    def _check_large_move(self, start: tuple[float, float], desired: tuple[float, float],
                          aim_pt: tuple[float, float] | None, why: dict[str, str]) -> None:
        """``large_move`` (laser off) while there is a point to aim at and the servos, at ``start``,
        are more than ``large_move_deg`` (either axis) from the angles wanted for it."""
        if aim_pt is not None:
            move = max(abs(desired[0] - start[0]), abs(desired[1] - start[1]))
            if move > self.cfg.large_move_deg:
                why["large_move"] = f"{move:.1f} deg to go"

    def _limit_slew(self, desired: tuple[float, float], dt: float,
                    why: dict[str, str]) -> tuple[float, float]:
        """This tick's command: from the last command toward ``desired``, at most ``max_slew_dps``
        · ``dt`` on each axis (``slew_limit``: the laser stays on), clipped to the servos' travel.
        Becomes the last command."""
        step = self.cfg.max_slew_dps * dt
        dp, dtl = desired[0] - self._cmd[0], desired[1] - self._cmd[1]
        if abs(dp) > step or abs(dtl) > step:
            why.setdefault("slew_limit", "")
            dp = max(-step, min(step, dp))
            dtl = max(-step, min(step, dtl))
        cmd = self.cal.servos.clip(self._cmd[0] + dp, self._cmd[1] + dtl)
        self._cmd = cmd
        return cmd

    def _decide_laser(self, laser, aim_pt: tuple[float, float] | None, why: dict[str, str]) -> bool:
        """Whether the laser may be on, before the sweep check: the policy asks for it, there is a
        point aimed at, and no reason so far turns it off (only those of ``_SOFT`` leave it on). A
        request that is not a bool turns it off (``invalid_target``)."""
        forced_off = any(r not in _SOFT for r in why)
        if not isinstance(laser, (bool, np.bool_)):
            why["invalid_target"] = f"laser request {laser!r} is not a bool"[:120]
            forced_off = True
        return (not forced_off) and bool(laser) and aim_pt is not None

    def _check_sweep(self, start: tuple[float, float], cmd: tuple[float, float], heads: Sequence[_Head],
                     why: dict[str, str]) -> bool:
        """Whether the beam may stay on as it moves from ``start`` to the command ``cmd``: every
        point of the sweep and the end point are checked again (:meth:`_sweep_blocked`);
        ``beam_blocked`` (laser off) when one is not allowed."""
        blocked = self._sweep_blocked(start, cmd, heads)
        if blocked:
            why["beam_blocked"] = blocked
            return False
        return True

    def _record_reasons(self, now: float, why: dict[str, str]) -> tuple[str, ...]:
        """The tick's reasons; each one not in force on the last tick is recorded in
        :attr:`interventions` (latches and e-stops were recorded when they latched)."""
        reasons = tuple(why)
        new = frozenset(reasons)
        for r in reasons:
            if r not in self._active and r not in LATCHING and not r.startswith("estop:"):
                self._record(now, r, why[r])
        self._active = new
        return reasons

    def _angles_near(self, pt: tuple[float, float]) -> tuple[float, float] | None:
        """Servo angles for floor point ``pt``: of the aim's solutions (and their pan turns) within
        the servos' travel, the one nearest the last command; ``None`` when the point is out of
        range or no solution is within the travel."""
        cal = self.cal
        rho = math.hypot(pt[0] - cal.pose.x, pt[1] - cal.pose.y)
        if not cal.min_range <= rho <= cal.max_range:
            return None
        try:
            sols = aim_solutions(cal.pose, pt[0], pt[1])
        except Unreachable:
            return None
        best, best_d = None, math.inf
        c0, c1 = self._cmd
        for pan, dep in sols:
            sp, st = cal.servos.to_servo(pan, dep)
            for turn in (0.0, -360.0, 360.0):
                if cal.servos.within(sp + turn, st):
                    d = max(abs(sp + turn - c0), abs(st - c1))
                    if d < best_d:
                        best, best_d = (sp + turn, st), d
        return best

    def _held_pan_point(self, heads: Sequence[_Head]) -> tuple[float, float] | None:
        """Below the turret: the point at ``min_range`` on the floor line of the current pan angle
        (the pan servo keeps its angle exactly for a level mount), if it is allowed."""
        cal = self.cal
        bp, _ = cal.servos.to_beam(*self._cmd)
        r = cal.pose.rotation
        c, s_ = math.cos(math.radians(bp)), math.sin(math.radians(bp))
        ux, uy = r[0] * c + r[1] * s_, r[3] * c + r[4] * s_  # pan direction, projected on the floor
        n = math.hypot(ux, uy)
        if n < 1e-9:
            return None
        ux, uy = ux / n, uy / n
        e = cal.pose.lateral_offset
        rr = cal.min_range + 1e-4
        big_x = math.sqrt(rr * rr - e * e)
        p = (cal.pose.x + big_x * ux - e * uy, cal.pose.y + big_x * uy + e * ux)
        return p if self.violation(p[0], p[1], heads) is None else None

    def _sweep_blocked(self, start: tuple[float, float], end: tuple[float, float],
                       heads: Sequence[_Head]) -> str:
        """Why the beam moving from ``start`` to ``end`` (servo deg) would cross a forbidden point
        ('' when it does not); the end point is always checked."""
        n = max(1, math.ceil(max(abs(end[0] - start[0]), abs(end[1] - start[1])) / self.cfg.sweep_step_deg))
        cal = self.cal
        for k in range(1, n + 1):
            a = (start[0] + (end[0] - start[0]) * k / n, start[1] + (end[1] - start[1]) * k / n)
            hit = cal.floor_point(*a)
            if hit is None:
                return f"beam at {a[0]:.1f}, {a[1]:.1f} deg does not hit the floor in range"
            v = self.violation(hit[0], hit[1], heads, angles=a, check_reach=False, margins=k == n)
            if v is not None:
                return f"{v} at ({hit[0]:.2f}, {hit[1]:.2f})"
        return ""


_SOFT = frozenset({"outside_arena", "prohibited_zone", "keepout", "beam_over_head", "out_of_range",
                   "hold_pan", "slew_limit"})
"""Interventions that move the dot but leave the laser on."""
