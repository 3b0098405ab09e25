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
* ``fit``: the least-squares report. The runtime refuses a calibration without one, or whose
  floor residual exceeds its threshold (:meth:`Calibration.require_fitted`).

Fitting (:func:`fit_calibration`) uses ``scipy.optimize.least_squares`` over the pivot position
and height, the mount yaw (which absorbs the pan servo's zero), pitch and roll, and the tilt
servo's zero, from ≥ 6 measured (servo angles, floor point) pairs; ``level=True`` is the 4-point
quick fit (pitch = roll = 0, ≥ 4 pairs). Saved as JSON with a schema version.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from catmouse.turret.geometry import ServoMap, TurretPose, Unreachable, aim, aim_many, floor_hit

__all__ = [
    "CALIBRATION_SCHEMA_VERSION",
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
                raise CalibrationError(f"Arena.prohibited[{i}] must be a list of [x, y] vertices, got {poly!r}") from None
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
    """How well a calibration explains its measurements."""

    method: str  # "full", "quick4", "simulated" or "manual"
    n_points: int
    rms_m: float  # floor distance: beam at the measured angles vs the measured point
    max_m: float
    rms_deg: float  # servo angle residual
    max_deg: float

    def to_dict(self) -> dict:
        return {"method": self.method, "n_points": self.n_points, "rms_m": self.rms_m,
                "max_m": self.max_m, "rms_deg": self.rms_deg, "max_deg": self.max_deg}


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

    def require_fitted(self, max_residual_m: float = 0.05) -> None:
        """Raise :class:`CalibrationError` unless the calibration was fitted well enough to run."""
        if self.fit is None:
            raise CalibrationError("turret is uncalibrated: fit a calibration first (python -m catmouse.turret calibrate)")
        if not self.fit.rms_m <= max_residual_m:
            raise CalibrationError(
                f"calibration residual {self.fit.rms_m:.3f} m exceeds the {max_residual_m:.3f} m threshold: "
                "re-measure and refit")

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
                f"{where}: schema_version is {d.get('schema_version')!r}, expected {CALIBRATION_SCHEMA_VERSION}")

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
        fit=FitReport("simulated", 0, 0.0, 0.0, 0.0, 0.0),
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
        raise CalibrationError(f"measured pair {bad} is not finite: angles {a[bad]}, point {p[bad]}")
    return a, p


def _residual_report(cal: Calibration, angles: np.ndarray, points: np.ndarray, method: str) -> FitReport:
    pan, dep, ok = aim_many(cal.pose, points)
    sp, st = cal.servos.to_servo_many(pan, dep)
    da = np.stack([(sp - angles[:, 0] + 180.0) % 360.0 - 180.0, st - angles[:, 1]], 1)
    da[~ok] = 180.0
    dm = []
    for (a0, a1), (x, y) in zip(angles, points):
        bp, bd = cal.servos.to_beam(a0, a1)
        hit = floor_hit(cal.pose, bp, bd)
        dm.append(math.inf if hit is None else math.hypot(hit[0] - x, hit[1] - y))
    dm = np.array(dm)
    return FitReport(method, int(len(angles)), float(np.sqrt(np.mean(dm**2))), float(dm.max()),
                     float(np.sqrt(np.mean(da**2))), float(np.abs(da).max()))


def fit_calibration(
    angles: Sequence[Sequence[float]],
    points: Sequence[Sequence[float]],
    initial: Calibration,
    *,
    level: bool = False,
) -> Calibration:
    """Fit ``initial``'s pose and tilt zero to measured pairs by least squares.

    Args:
        angles: (N, 2) servo angles (deg) at which the dot was seen at ...
        points: (N, 2) measured floor points (m, room frame).
        initial: a rough guess (tape-measured position and height, approximate yaw); its laser
            offsets, servo signs, limits, pan zero, ranges, arena and room transform are kept.
        level: the 4-point quick fit: assume a level mount (pitch = roll = 0); needs N ≥ 4.
            Otherwise fit pitch and roll too; needs N ≥ 6.

    Returns:
        the fitted :class:`Calibration`, its ``fit`` report holding the residuals.
    """
    from scipy.optimize import least_squares

    a, p = _as_pairs(angles, points, 4 if level else 6)
    pose0, s0 = initial.pose, initial.servos

    def unpack(v: np.ndarray) -> tuple[TurretPose, ServoMap]:
        if level:
            x, y, h, yaw, tz = v
            pitch = roll = 0.0
        else:
            x, y, h, yaw, pitch, roll, tz = v
        pose = replace(pose0, x=float(x), y=float(y), height=float(max(h, 1e-3)), yaw=float(yaw),
                       pitch=float(np.clip(pitch, -59, 59)), roll=float(np.clip(roll, -59, 59)))
        return pose, replace(s0, tilt_zero=float(tz))

    def residuals(v: np.ndarray) -> np.ndarray:
        pose, servos = unpack(v)
        pan, dep, ok = aim_many(pose, p)
        sp, st = servos.to_servo_many(pan, dep)
        r = np.stack([(sp - a[:, 0] + 180.0) % 360.0 - 180.0, st - a[:, 1]], 1)
        r[~ok] = 90.0
        return r.ravel()

    best = None
    for dyaw in (0.0, 90.0, 180.0, 270.0):
        if level:
            v0 = np.array([pose0.x, pose0.y, pose0.height, pose0.yaw + dyaw, s0.tilt_zero])
        else:
            v0 = np.array([pose0.x, pose0.y, pose0.height, pose0.yaw + dyaw, pose0.pitch, pose0.roll, s0.tilt_zero])
        sol = least_squares(residuals, v0, method="trf", x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12,
                            max_nfev=2000)
        if best is None or sol.cost < best.cost:
            best = sol
    pose, servos = unpack(best.x)
    yaw = (pose.yaw + 180.0) % 360.0 - 180.0
    pose = replace(pose, yaw=yaw)
    cal = replace(initial, pose=pose, servos=servos, fit=None)
    return replace(cal, fit=_residual_report(cal, a, p, "quick4" if level else "full"))


def fit_room_transform(steamvr_xyz: Sequence[Sequence[float]], room_xy: Sequence[Sequence[float]],
                       floor_y: float | None = None) -> RoomTransform:
    """Rigid 2D fit (Kabsch) of SteamVR positions of a tracker placed at ≥ 2 known room points.

    ``floor_y`` defaults to the mean SteamVR height of the samples (a tracker lying on the floor).
    """
    v = np.asarray(steamvr_xyz, dtype=np.float64)
    r = np.asarray(room_xy, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or r.shape != (v.shape[0], 2) or v.shape[0] < 2:
        raise CalibrationError(f"need >= 2 pairs of SteamVR (x, y, z) and room (x, y), got {v.shape} and {r.shape}")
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
