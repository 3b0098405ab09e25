"""Turret calibration: the pose, the servo map, the arena and the tracker's room transform.

A :class:`Calibration` is everything the runtime needs to know about one installation:

* ``pose`` (:class:`~catmouse.turret.geometry.TurretPose`) and ``servos``
  (:class:`~catmouse.turret.geometry.ServoMap`): floor point ↔ servo angles;
* ``min_range`` / ``max_range``: the horizontal distance from the pivot at which the beam may hit
  the floor. ``max_range`` is the horizon limit (one degree of tilt moves the dot ~17 cm at 3 m
  from a 1 m high turret, and a beam near the horizon reaches eye height); below ``min_range`` the
  pan is held (the pan axis is singular straight below the turret);
* ``arena``: the room's floor (width × height) and its prohibited polygons (mirrors, glass,
  furniture tops) where the dot must never land;
* ``room_transform``: SteamVR (Y-up) → room frame, for ``vive:`` trackers;
* ``fit``: the least-squares report, with the worst floor error over the arena that the fit
  promises. The runtime refuses a calibration without one, whose floor residual exceeds its
  threshold, or whose promised floor error exceeds :data:`MAX_FLOOR_ERROR_M` or was never
  recorded (:meth:`Calibration.require_fitted`).

Fitting (:func:`fit_calibration`) uses ``scipy.optimize.least_squares`` over the pivot position
and height, the mount yaw (which absorbs the pan servo's zero), pitch and roll, and the tilt
servo's zero, from ≥ 6 measured (servo angles, floor point) pairs; ``level=True`` is the 4-point
quick fit (pitch = roll = 0, ≥ 4 pairs). Saved as JSON with a schema version.

A fit refuses (:class:`CalibrationError`, naming the reason) pairs that cannot promise the floor
error limit: two pairs on the same mark, marks bunched together or on one line, an
ill-conditioned Jacobian, a single pair that the others contradict (an outlier), and finally a
worst floor error over the arena above the limit. That error is propagated from the fit's
parameter covariance ``σ² (JᵀJ)⁻¹`` (``J`` the Jacobian of the angle residuals at the solution;
``σ`` the residuals' standard deviation, but never below a hobby servo's angle resolution,
:data:`SERVO_RESOLUTION_DEG` / √12, so that a zero residual does not promise zero error) through
:func:`~catmouse.turret.geometry.floor_hit` to a grid over the reachable part of the arena: at
each grid point, the servo angles the fit would command there and the 2 × 2 covariance of where
that beam lands; the promise is :data:`FLOOR_ERROR_SIGMAS` standard deviations along the worst
direction at the worst point.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from catmouse.turret.geometry import (ServoMap, TurretPose, Unreachable, aim, aim_many, floor_hit,
                                      floor_hit_many)

__all__ = [
    "CALIBRATION_SCHEMA_VERSION",
    "MAX_FLOOR_ERROR_M",
    "SERVO_RESOLUTION_DEG",
    "FLOOR_ERROR_SIGMAS",
    "CalibrationError",
    "Arena",
    "RoomTransform",
    "FitReport",
    "Calibration",
    "fit_calibration",
    "fit_room_transform",
    "simulated_calibration",
    "load_calibration",
    "save_calibration",
]

CALIBRATION_SCHEMA_VERSION = 1
_KIND = "catmouse.turret.calibration"

MAX_FLOOR_ERROR_M = 0.08
"""The largest promised worst floor error (m) a fit may have (:func:`fit_calibration`) and the
runtime accepts (:meth:`Calibration.require_fitted`). With 0.5° servos, 6–8 marks spread over a
4 × 3 m room promise 6–7 cm at its far corners (the tilt moves the dot ~11 m/rad at 3.5 m from a
1.2 m high turret); 3 cm would take ~35 marks."""
SERVO_RESOLUTION_DEG = 0.5
"""A hobby servo's angle resolution (deadband): the servo sits anywhere within it of the command,
so the pairs' angles carry at least ``SERVO_RESOLUTION_DEG / √12`` (deg) of noise."""
FLOOR_ERROR_SIGMAS = 2.0
"""The promised floor error is this many standard deviations along the worst direction."""
MIN_MARK_SEPARATION_M = 0.005
"""Marks closer than this (m, a laser dot's size) are the same mark."""
MIN_MARK_SPAN_FRACTION = 0.25
"""The marks must span at least this fraction of the arena's shorter side."""
MIN_MARK_WIDTH_FRACTION = 0.1
"""The marks' extent across their principal line must be at least this fraction of its length."""
MAX_CONDITION_NUMBER = 1e3
"""The largest condition number of the column-scaled residual Jacobian a fit may have."""


class CalibrationError(ValueError):
    """A calibration that is missing, malformed, or not good enough to run with."""


def _num(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CalibrationError(f"{where} must be a finite number, got {value!r}")
    return float(value)


# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Arena:
    """The floor the dot may use: ``[0, width] × [0, height]`` minus the prohibited polygons.

    ``prohibited`` is a tuple of polygons, each a tuple of ≥ 3 ``(x, y)`` vertices (m), either
    winding, not self-intersecting.
    """

    width: float = 4.0
    height: float = 3.0
    prohibited: tuple[tuple[tuple[float, float], ...], ...] = ()

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = _num(f"Arena.{name}", getattr(self, name))
            if v <= 0:
                raise CalibrationError(f"Arena.{name} must be > 0 m, got {v!r}")
            object.__setattr__(self, name, v)
        polys = []
        for i, poly in enumerate(self.prohibited):
            try:
                pts = tuple((float(p[0]), float(p[1])) for p in poly)
            except (TypeError, ValueError, IndexError):
                raise CalibrationError(f"Arena.prohibited[{i}] must be a list of [x, y] "
                                       f"vertices, got {poly!r}") from None
            if len(pts) < 3 or not all(math.isfinite(c) for p in pts for c in p):
                raise CalibrationError(f"Arena.prohibited[{i}] needs >= 3 finite vertices, got {poly!r}")
            area2 = sum(pts[k][0] * pts[k - 1][1] - pts[k - 1][0] * pts[k][1] for k in range(len(pts)))
            if abs(area2) < 1e-12:
                raise CalibrationError(f"Arena.prohibited[{i}] has zero area: {poly!r}")
            polys.append(pts)
        object.__setattr__(self, "prohibited", tuple(polys))

    def to_dict(self) -> dict:
        return {"width": self.width, "height": self.height,
                "prohibited": [[list(p) for p in poly] for poly in self.prohibited]}


@dataclass(frozen=True)
class RoomTransform:
    """SteamVR tracking space (Y up, metres) → room frame.

    Room ``(X, Y) = Rot(theta) · (x_vr, −z_vr) + (tx, ty)`` (``(x, −z)`` is SteamVR's floor plane
    seen from above with a right-handed orientation), and height above the floor
    ``= y_vr − floor_y``.
    """

    theta: float = 0.0  # deg
    tx: float = 0.0
    ty: float = 0.0
    floor_y: float = 0.0

    def __post_init__(self) -> None:
        for name in ("theta", "tx", "ty", "floor_y"):
            object.__setattr__(self, name, _num(f"RoomTransform.{name}", getattr(self, name)))

    def apply(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        c, s = math.cos(math.radians(self.theta)), math.sin(math.radians(self.theta))
        u, v = x, -z
        return c * u - s * v + self.tx, s * u + c * v + self.ty, y - self.floor_y

    def to_dict(self) -> dict:
        return {"theta": self.theta, "tx": self.tx, "ty": self.ty, "floor_y": self.floor_y}


@dataclass(frozen=True)
class FitReport:
    """How well a calibration explains its measurements, and what it promises elsewhere.

    ``floor_error_m`` is the worst floor error over the arena that the fit promises (see the
    module docstring), at ``floor_error_at`` (x, y); ``sigma_deg`` the angle noise it assumed.
    They are ``None`` in files from fits that did not record them.
    """

    method: str  # "full", "quick4", "simulated" or "manual"
    n_points: int
    rms_m: float  # floor distance: beam at the measured angles vs the measured point
    max_m: float
    rms_deg: float  # servo angle residual
    max_deg: float
    floor_error_m: float | None = None
    floor_error_at: tuple[float, float] | None = None
    sigma_deg: float | None = None

    def __post_init__(self) -> None:
        for name in ("floor_error_m", "sigma_deg"):
            v = getattr(self, name)
            if v is not None and not _num(f"FitReport.{name}", v) >= 0:
                raise CalibrationError(f"FitReport.{name} must be >= 0, got {v!r}")
        at = self.floor_error_at
        if at is not None:
            if not isinstance(at, (list, tuple)) or len(at) != 2:
                raise CalibrationError(f"FitReport.floor_error_at must be [x, y], got {at!r}")
            object.__setattr__(self, "floor_error_at", (_num("FitReport.floor_error_at[0]", at[0]),
                                                        _num("FitReport.floor_error_at[1]", at[1])))

    def to_dict(self) -> dict:
        return {"method": self.method, "n_points": self.n_points, "rms_m": self.rms_m,
                "max_m": self.max_m, "rms_deg": self.rms_deg, "max_deg": self.max_deg,
                "floor_error_m": self.floor_error_m,
                "floor_error_at": None if self.floor_error_at is None else list(self.floor_error_at),
                "sigma_deg": self.sigma_deg}


@dataclass(frozen=True)
class Calibration:
    """One turret installation (see the module docstring)."""

    pose: TurretPose
    servos: ServoMap = field(default_factory=ServoMap)
    max_range: float = 3.5
    min_range: float = 0.25
    arena: Arena = field(default_factory=Arena)
    room_transform: RoomTransform | None = None
    fit: FitReport | None = None

    def __post_init__(self) -> None:
        lo = _num("Calibration.min_range", self.min_range)
        hi = _num("Calibration.max_range", self.max_range)
        if lo <= abs(self.pose.lateral_offset) + 0.01:
            raise CalibrationError(
                f"Calibration.min_range must exceed the laser's lateral offset + 0.01 m, got {lo!r}")
        if hi <= lo:
            raise CalibrationError(f"Calibration.max_range must be > min_range, got {hi!r} <= {lo!r}")
        object.__setattr__(self, "min_range", lo)
        object.__setattr__(self, "max_range", hi)

    # -- floor point <-> servo angles ---------------------------------------------------------
    def angles_for(self, x: float, y: float) -> tuple[float, float] | None:
        """Servo angles that put the dot on ``(x, y)``, or ``None`` if the point is not reachable
        (outside [min_range, max_range] of the pivot, or beyond the servos' travel)."""
        rho = math.hypot(x - self.pose.x, y - self.pose.y)
        if not self.min_range <= rho <= self.max_range:
            return None
        try:
            pan, dep = aim(self.pose, x, y)
        except Unreachable:
            return None
        sp, st = self.servos.to_servo(pan, dep)
        return (sp, st) if self.servos.within(sp, st) else None

    def floor_point(self, servo_pan: float, servo_tilt: float) -> tuple[float, float] | None:
        """Where the dot lands for servo angles; ``None`` above the horizon or beyond max_range."""
        pan, dep = self.servos.to_beam(servo_pan, servo_tilt)
        hit = floor_hit(self.pose, pan, dep)
        if hit is None or math.hypot(hit[0] - self.pose.x, hit[1] - self.pose.y) > self.max_range:
            return None
        return hit

    def reachable_many(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised :meth:`angles_for`: ``(servo_pan, servo_tilt, ok)`` for (N, 2) points."""
        pan, dep, ok = aim_many(self.pose, xy)
        sp, st = self.servos.to_servo_many(pan, dep)
        rho = np.hypot(xy[:, 0] - self.pose.x, xy[:, 1] - self.pose.y)
        s = self.servos
        with np.errstate(invalid="ignore"):
            ok = ok & (rho >= self.min_range) & (rho <= self.max_range)
            ok &= (sp >= s.pan_min) & (sp <= s.pan_max) & (st >= s.tilt_min) & (st <= s.tilt_max)
        return sp, st, ok

    def require_fitted(self, max_residual_m: float = 0.05,
                       max_floor_error_m: float = MAX_FLOOR_ERROR_M) -> None:
        """Raise :class:`CalibrationError` unless the calibration was fitted well enough to run:
        fitted, its floor residual within ``max_residual_m``, and its promised worst floor error
        recorded and within ``max_floor_error_m``. A fit that recorded no floor error (a file
        from an older version, or a hand-written one) is refused; ``method == "simulated"``, the
        simulator's own exact calibration, is exempt."""
        if self.fit is None:
            raise CalibrationError("turret is uncalibrated: fit a calibration first (python -m "
                                   "catmouse.turret calibrate)")
        if not self.fit.rms_m <= max_residual_m:
            raise CalibrationError(
                f"calibration residual {self.fit.rms_m:.3f} m exceeds the {max_residual_m:.3f} m threshold: "
                "re-measure and refit")
        err = self.fit.floor_error_m
        if err is None and self.fit.method != "simulated":
            raise CalibrationError(
                "the calibration records no promised floor error (fitted by an older version): refit it "
                "from its pairs (python -m catmouse.turret calibrate PAIRS.csv --initial GUESS.json "
                "--out CAL.json)")
        if err is not None and not err <= max_floor_error_m:
            raise CalibrationError(
                f"calibration promises a worst floor error of {err:.3f} m, above the "
                f"{max_floor_error_m:.3f} m limit: add marks spread over the arena and refit")

    # -- JSON ---------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "schema_version": CALIBRATION_SCHEMA_VERSION,
            "kind": _KIND,
            "pose": self.pose.to_dict(),
            "servos": self.servos.to_dict(),
            "max_range": self.max_range,
            "min_range": self.min_range,
            "arena": self.arena.to_dict(),
            "room_transform": None if self.room_transform is None else self.room_transform.to_dict(),
            "fit": None if self.fit is None else self.fit.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "calibration") -> "Calibration":
        if not isinstance(d, Mapping):
            raise CalibrationError(f"{where}: must be a JSON object")
        if d.get("kind") != _KIND:
            raise CalibrationError(f"{where}: 'kind' must be {_KIND!r}, got {d.get('kind')!r}")
        if d.get("schema_version") != CALIBRATION_SCHEMA_VERSION:
            raise CalibrationError(
                f"{where}: schema_version is {d.get('schema_version')!r}, expected "
                f"{CALIBRATION_SCHEMA_VERSION}")

        def sub(key: str, klass, required: bool = True):
            v = d.get(key)
            if v is None and not required:
                return None
            if not isinstance(v, Mapping):
                raise CalibrationError(f"{where}: {key!r} must be an object, got {v!r}")
            try:
                return klass(**v)
            except TypeError as e:
                raise CalibrationError(f"{where}: {key}: {e}") from None
            except ValueError as e:
                raise CalibrationError(f"{where}: {key}: {e}") from None

        try:
            return cls(
                pose=sub("pose", TurretPose),
                servos=sub("servos", ServoMap),
                max_range=d.get("max_range"),
                min_range=d.get("min_range"),
                arena=sub("arena", Arena),
                room_transform=sub("room_transform", RoomTransform, required=False),
                fit=sub("fit", FitReport, required=False),
            )
        except CalibrationError as e:
            if str(e).startswith(where):
                raise
            raise CalibrationError(f"{where}: {e}") from None


def save_calibration(cal: Calibration, path: str | os.PathLike) -> None:
    """Write ``cal`` as JSON, atomically."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(cal.to_dict(), indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def load_calibration(path: str | os.PathLike) -> Calibration:
    path = Path(path)
    if not path.exists():
        raise CalibrationError(f"calibration file {path} does not exist")
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise CalibrationError(f"{path}: not valid JSON: {e}") from None
    return Calibration.from_dict(d, where=str(path))


def simulated_calibration() -> Calibration:
    """The simulated turret of ``--backend sim``: on the middle of the bottom wall of the default
    4 × 3 m room, 1.2 m up, pan 0 pointing into the room; a perfect fit."""
    return Calibration(
        pose=TurretPose(x=2.0, y=0.0, height=1.2, yaw=90.0, lateral_offset=0.01, vertical_offset=0.015),
        servos=ServoMap(pan_zero=90.0, tilt_zero=0.0, pan_min=0.0, pan_max=180.0,
                        tilt_min=10.0, tilt_max=85.0, home_pan=90.0, home_tilt=80.0),
        max_range=3.8,
        min_range=0.25,
        arena=Arena(4.0, 3.0),
        fit=FitReport("simulated", 0, 0.0, 0.0, 0.0, 0.0, floor_error_m=0.0),
    )


# ------------------------------------------------------------------------------------------------
# Fitting
# ------------------------------------------------------------------------------------------------


def _as_pairs(angles: Any, points: Any, need: int) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(angles, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    if a.size == 0 and p.size == 0:
        raise CalibrationError(f"this fit needs at least {need} measured pairs, got 0")
    if a.ndim != 2 or a.shape[1] != 2:
        raise CalibrationError(f"angles must have shape (N, 2) (servo pan, tilt in degrees), got {a.shape}")
    if p.shape != a.shape:
        raise CalibrationError(f"points must have the same shape as angles {a.shape}, got {p.shape}")
    if a.shape[0] < need:
        raise CalibrationError(f"this fit needs at least {need} measured pairs, got {a.shape[0]}")
    if not (np.isfinite(a).all() and np.isfinite(p).all()):
        bad = int(np.flatnonzero(~(np.isfinite(a).all(1) & np.isfinite(p).all(1)))[0])
        raise CalibrationError(f"measured pair {bad + 1} is not finite: angles {a[bad]}, point {p[bad]}")
    return a, p


def _check_marks(points: np.ndarray, arena: Arena) -> None:
    """Refuse mark layouts that cannot pin down the pose, naming why (pairs numbered from 1)."""
    n = len(points)
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    i, j = np.triu_indices(n, 1)
    close = np.flatnonzero(d[i, j] < MIN_MARK_SEPARATION_M)
    if close.size:
        a, b = int(i[close[0]]), int(j[close[0]])
        raise CalibrationError(
            f"pairs {a + 1} and {b + 1} are the same mark ({d[a, b]:.3f} m apart): each pair "
            "needs its own mark")
    centred = points - points.mean(0)
    axes = np.linalg.svd(centred, full_matrices=False)[2]
    along, across = np.ptp(centred @ axes[0]), np.ptp(centred @ axes[1])
    need = MIN_MARK_SPAN_FRACTION * min(arena.width, arena.height)
    if along < need:
        sx, sy = np.ptp(points, axis=0)
        raise CalibrationError(
            f"the marks span only {sx:.2f} m × {sy:.2f} m of a {arena.width:.1f} × "
            f"{arena.height:.1f} m arena: spread them over it (the farthest at least {need:.2f} m apart)")
    if across < MIN_MARK_WIDTH_FRACTION * along:
        off = float(np.abs(centred @ axes[1]).max())
        raise CalibrationError(
            f"the marks are nearly collinear (all within {off:.3f} m of one line {along:.2f} m long): "
            "add marks off that line")


def _residual_report(cal: Calibration, angles: np.ndarray, points: np.ndarray,
                     method: str, **extra) -> FitReport:
    pan, dep, ok = aim_many(cal.pose, points)
    sp, st = cal.servos.to_servo_many(pan, dep)
    da = np.stack([(sp - angles[:, 0] + 180.0) % 360.0 - 180.0, st - angles[:, 1]], 1)
    da[~ok] = 180.0
    dm = _floor_misses(cal.pose, cal.servos, angles, points)
    return FitReport(method, int(len(angles)), float(np.sqrt(np.mean(dm**2))), float(dm.max()),
                     float(np.sqrt(np.mean(da**2))), float(np.abs(da).max()), **extra)


def _floor_misses(pose: TurretPose, servos: ServoMap, angles: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N,) floor distance (m) from each mark to where the beam at its angles lands (inf: no hit)."""
    dm = []
    for (a0, a1), (x, y) in zip(angles, points):
        hit = floor_hit(pose, *servos.to_beam(a0, a1))
        dm.append(math.inf if hit is None else math.hypot(hit[0] - x, hit[1] - y))
    return np.array(dm)


class _Model:
    """The fitted parameters ``v`` (x, y, height, yaw[, pitch, roll], tilt_zero) ↔ a pose and servo map."""

    def __init__(self, initial: Calibration, level: bool) -> None:
        self.pose0, self.servos0, self.level = initial.pose, initial.servos, level
        self.names = ["x", "y", "height", "yaw"] + ([] if level else ["pitch", "roll"]) + ["tilt_zero"]

    def start(self, dyaw: float) -> np.ndarray:
        p, s = self.pose0, self.servos0
        tilt = [] if self.level else [p.pitch, p.roll]
        return np.array([p.x, p.y, p.height, p.yaw + dyaw, *tilt, s.tilt_zero])

    def unpack(self, v: np.ndarray) -> tuple[TurretPose, ServoMap]:
        if self.level:
            x, y, h, yaw, tz = v
            pitch = roll = 0.0
        else:
            x, y, h, yaw, pitch, roll, tz = v
        pose = replace(self.pose0, x=float(x), y=float(y), height=float(max(h, 1e-3)), yaw=float(yaw),
                       pitch=float(np.clip(pitch, -59, 59)), roll=float(np.clip(roll, -59, 59)))
        return pose, replace(self.servos0, tilt_zero=float(tz))

    def residuals(self, v: np.ndarray, a: np.ndarray, p: np.ndarray) -> np.ndarray:
        """(2N,) servo angle residuals (deg): the angles the model aims at each mark − the measured."""
        pose, servos = self.unpack(v)
        pan, dep, ok = aim_many(pose, p)
        sp, st = servos.to_servo_many(pan, dep)
        r = np.stack([(sp - a[:, 0] + 180.0) % 360.0 - 180.0, st - a[:, 1]], 1)
        r[~ok] = 90.0
        return r.ravel()

    def solve(self, a: np.ndarray, p: np.ndarray, starts: Sequence[np.ndarray]):
        from scipy.optimize import least_squares

        best = None
        for v0 in starts:
            sol = least_squares(self.residuals, v0, args=(a, p), method="trf", x_scale="jac",
                                xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=2000)
            if best is None or sol.cost < best.cost:
                best = sol
        return best


def _sigma(r: np.ndarray, n_params: int) -> float:
    """The residuals' standard deviation (deg) with ``n_params`` fitted parameters."""
    dof = r.size - n_params
    return math.sqrt(float(np.sum(r**2)) / dof) if dof > 0 else math.inf


def _promised_floor_error(cal: Calibration, model: _Model, v: np.ndarray,
                          cov: np.ndarray) -> tuple[float, tuple[float, float]]:
    """The worst floor error (m) the parameter covariance ``cov`` allows over the reachable arena,
    and where: on a ≤ 10 cm grid, the servo angles ``cal`` commands at each point, the 2 × 2
    covariance of where that beam lands (central differences of ``floor_hit_many`` in ``v``), and
    :data:`FLOOR_ERROR_SIGMAS` times the square root of its largest eigenvalue."""
    w, h = cal.arena.width, cal.arena.height
    nx, ny = (int(min(81, max(2, math.ceil(side / 0.1) + 1))) for side in (w, h))
    gx, gy = np.meshgrid(np.linspace(0.0, w, nx), np.linspace(0.0, h, ny))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    sp, st, ok = cal.reachable_many(grid)
    if not ok.any():
        raise CalibrationError(
            f"no point of the {w:.1f} × {h:.1f} m arena is within reach of the fitted turret "
            f"(range {cal.min_range:.2f}–{cal.max_range:.2f} m, servo travel): check the initial guess")
    sp, st, grid = sp[ok], st[ok], grid[ok]

    def land(vv: np.ndarray) -> np.ndarray:
        pose, servos = model.unpack(vv)
        return floor_hit_many(pose, *servos.to_beam(sp, st))

    jac = np.empty((len(grid), 2, len(v)))
    for k in range(len(v)):
        dv = np.zeros(len(v))
        dv[k] = 1e-6 * max(1.0, abs(v[k]))
        jac[:, :, k] = (land(v + dv) - land(v - dv)) / (2.0 * dv[k])
    c = np.einsum("nij,jk,nlk->nil", jac, cov, jac)
    cxx, cxy, cyy = c[:, 0, 0], c[:, 0, 1], c[:, 1, 1]
    worst = 0.5 * (cxx + cyy) + np.hypot(0.5 * (cxx - cyy), cxy)
    worst = np.where(np.isfinite(worst), worst, np.inf)  # a perturbed beam that misses the floor
    k = int(np.argmax(worst))
    return FLOOR_ERROR_SIGMAS * math.sqrt(max(float(worst[k]), 0.0)), (float(grid[k, 0]), float(grid[k, 1]))


def fit_calibration(
    angles: Sequence[Sequence[float]],
    points: Sequence[Sequence[float]],
    initial: Calibration,
    *,
    level: bool = False,
    max_floor_error_m: float = MAX_FLOOR_ERROR_M,
) -> Calibration:
    """Fit ``initial``'s pose and tilt zero to measured pairs by least squares, and refuse a fit
    that cannot promise ``max_floor_error_m`` over the arena.

    Args:
        angles: (N, 2) servo angles (deg) at which the dot was seen at ...
        points: (N, 2) measured floor points (m, room frame).
        initial: a rough guess (tape-measured position and height, approximate yaw); its laser
            offsets, servo signs, limits, pan zero, ranges, arena and room transform are kept.
        level: the 4-point quick fit: assume a level mount (pitch = roll = 0); needs N ≥ 4.
            Otherwise fit pitch and roll too; needs N ≥ 6.
        max_floor_error_m: the largest worst floor error over the arena (m) the fit may promise.

    Returns:
        the fitted :class:`Calibration`; its ``fit`` report holds the residuals and the promised
        worst floor error (``floor_error_m``, at ``floor_error_at``, for ``sigma_deg`` of angle
        noise; see the module docstring).

    Raises:
        CalibrationError: naming the reason (pairs are numbered from 1, in the order given): too
            few or non-finite pairs; two pairs on the same mark (closer than
            :data:`MIN_MARK_SEPARATION_M`); marks spanning less than
            :data:`MIN_MARK_SPAN_FRACTION` of the arena's shorter side, or nearly collinear
            (narrower than :data:`MIN_MARK_WIDTH_FRACTION` of their length); a column-scaled
            Jacobian with a condition number above :data:`MAX_CONDITION_NUMBER`; a pair whose
            removal lets the others fit within twice the servo noise while it misses (an outlier);
            a promised worst floor error above ``max_floor_error_m``.
    """
    limit = _num("max_floor_error_m", max_floor_error_m)
    if limit <= 0:
        raise CalibrationError(f"max_floor_error_m must be > 0 m, got {max_floor_error_m!r}")
    need = 4 if level else 6
    a, p = _as_pairs(angles, points, need)
    _check_marks(p, initial.arena)
    model = _Model(initial, level)
    n_params = len(model.names)

    # ALGO LOGIC: the least-squares fit, from the guess turned by each quarter-turn of yaw
    best = model.solve(a, p, [model.start(dyaw) for dyaw in (0.0, 90.0, 180.0, 270.0)])
    v, jac = best.x, best.jac

    # the angle noise: the residuals', but never below what the servo's resolution leaves
    sigma_floor = SERVO_RESOLUTION_DEG / math.sqrt(12.0)
    sigma_res = _sigma(best.fun, n_params)
    sigma = max(sigma_res, sigma_floor)

    # one pair that the others contradict: without it, the rest fit within the servo noise
    # (looked for first: a gross outlier can drag the fit to a clipped, singular pose)
    if sigma_res > 2.0 * sigma_floor and 2 * (len(a) - 1) - n_params >= 2:
        loo = []
        for k in range(len(a)):
            keep = np.arange(len(a)) != k
            sol = model.solve(a[keep], p[keep], [v, model.start(0.0)])
            loo.append((_sigma(sol.fun, n_params), k, sol.x))
        s_k, k, v_k = min(loo, key=lambda t: t[0])
        if s_k <= 2.0 * sigma_floor:
            miss = float(_floor_misses(*model.unpack(v_k), a[k:k + 1], p[k:k + 1])[0])
            raise CalibrationError(
                f"pair {k + 1}'s residual {miss:.2f} m is an outlier: the other {len(a) - 1} pairs fit to "
                f"{s_k:.2f}° without it; re-measure its mark or drop it")

    # the Jacobian must pin every parameter down (columns scaled to unit length: unit-free)
    norms = np.linalg.norm(jac, axis=0)
    scaled = jac / np.where(norms > 0, norms, 1.0)
    _, sv, vt = np.linalg.svd(scaled, full_matrices=False)
    cond = math.inf if not sv[-1] > 0 or not np.all(norms > 0) else float(sv[0] / sv[-1])
    if not cond <= MAX_CONDITION_NUMBER:
        weak = [model.names[k] for k in np.argsort(-np.abs(vt[-1]))[:2]]
        misfit = (f"; the pairs also fit badly (residual σ {sigma_res:.2f}°): check them and the "
                  "initial guess"
                  if sigma_res > 2.0 * sigma_floor else "")
        raise CalibrationError(
            f"ill-conditioned fit (condition number {cond:.3g} > {MAX_CONDITION_NUMBER:.0e}): the "
            f"marks do not pin down {weak[0]} and {weak[1]}; spread them over the arena{misfit}")

    # ALGO LOGIC: parameter covariance sigma^2 (J^T J)^-1, through floor_hit to the arena
    inv_scaled = (vt.T / sv**2) @ vt
    cov = sigma**2 * inv_scaled / np.outer(norms, norms)
    pose, servos = model.unpack(v)
    cal = replace(initial, pose=replace(pose, yaw=(pose.yaw + 180.0) % 360.0 - 180.0),
                  servos=servos, fit=None)
    err, at = _promised_floor_error(cal, model, v, cov)
    if not err <= limit:
        raise CalibrationError(
            f"worst floor error over the arena {err:.3f} m > {limit:.3f} m limit (at ({at[0]:.2f}, "
            f"{at[1]:.2f}) m, for {sigma:.2f}° of angle noise): add marks near there, or re-measure if the "
            "residual is large")
    report = _residual_report(cal, a, p, "quick4" if level else "full",
                              floor_error_m=err, floor_error_at=at, sigma_deg=sigma)
    return replace(cal, fit=report)


def fit_room_transform(steamvr_xyz: Sequence[Sequence[float]], room_xy: Sequence[Sequence[float]],
                       floor_y: float | None = None) -> RoomTransform:
    """Rigid 2D fit (Kabsch) of SteamVR positions of a tracker placed at ≥ 2 known room points.

    ``floor_y`` defaults to the mean SteamVR height of the samples (a tracker lying on the floor).
    """
    v = np.asarray(steamvr_xyz, dtype=np.float64)
    r = np.asarray(room_xy, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or r.shape != (v.shape[0], 2) or v.shape[0] < 2:
        raise CalibrationError(f"need >= 2 pairs of SteamVR (x, y, z) and room (x, y), got {v.shape} "
                               f"and {r.shape}")
    if not (np.isfinite(v).all() and np.isfinite(r).all()):
        raise CalibrationError("room transform samples must be finite")
    uv = np.stack([v[:, 0], -v[:, 2]], 1)
    mu_a, mu_b = uv.mean(0), r.mean(0)
    h = (uv - mu_a).T @ (r - mu_b)
    u, _, vt = np.linalg.svd(h)
    rot = vt.T @ u.T
    if np.linalg.det(rot) < 0:  # a reflection: the frames cannot be matched by a rotation
        vt[-1] *= -1
        rot = vt.T @ u.T
    t = mu_b - rot @ mu_a
    theta = math.degrees(math.atan2(rot[1, 0], rot[0, 0]))
    fy = float(v[:, 1].mean()) if floor_y is None else float(floor_y)
    return RoomTransform(theta=theta, tx=float(t[0]), ty=float(t[1]), floor_y=fy)
