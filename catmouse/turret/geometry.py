"""Floor point ↔ pan/tilt for a two-servo laser turret at a known pose (SPEC §7).

Frames
------
* Room frame: origin at the room's lower-left corner on the floor, x along the width, y along the
  height, z up (metres). The floor is z = 0. Same frame as the env and the session logs.
* Mount frame: origin at the pivot (where the pan and tilt axes meet), ``x_m`` the direction of
  pan 0, ``y_m`` to its left, ``z_m`` up. ``R = Rz(yaw) · Ry(pitch) · Rx(roll)`` takes mount
  vectors to the room frame; with these signs a positive ``pitch`` tips the mount nose down and a
  positive ``yaw`` turns pan 0 counter-clockwise from +x.
* Beam angles (what this module computes, degrees): ``pan`` ψ about ``z_m`` (counter-clockwise
  positive) and ``depression`` δ about the pan-rotated ``y`` axis (positive = beam below the mount's
  horizontal). The beam direction in the mount frame is ``(cos δ cos ψ, cos δ sin ψ, −sin δ)``.
* Laser offsets: the emitter sits ``lateral_offset`` = e along the tilt axis (to the left of the
  beam) and ``vertical_offset`` = b from it, perpendicular to the beam (above it when b > 0). Then
  for a target at mount-frame polar (ρ, φ) and height −H::

      pan        = φ − asin(e / ρ)
      X          = sqrt(ρ² − e²)
      depression = atan2(H, X) + asin(b / D),   D = sqrt(X² + H²)

  and :func:`beam` gives the exact forward model, so floor → angles → floor round-trips to
  rounding error.

Servo angles (what the backends are sent) are a separate affine map, :class:`ServoMap`.
Everything here is pure (``math`` on scalars for the 50 Hz path, numpy for batches).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = [
    "TurretPose",
    "ServoMap",
    "Unreachable",
    "aim",
    "aim_many",
    "aim_solutions",
    "angle_distance",
    "beam",
    "floor_hit",
    "floor_hit_many",
]

_EPS_DOWN = 1e-9  # a beam whose world z-component is above −_EPS_DOWN never meets the floor


class Unreachable(ValueError):
    """A floor point that no beam of this turret can hit (too close to the pan axis)."""


def _finite(name: str, value: float) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class TurretPose:
    """Where the turret is and how it is mounted.

    Attributes:
        x, y: pivot position on the floor plan, room frame (m).
        height: pivot height above the floor (m), > 0.
        yaw, pitch, roll: mount orientation (deg), see the module docstring.
        lateral_offset: emitter offset e along the tilt axis (m).
        vertical_offset: emitter offset b from the tilt axis, perpendicular to the beam (m).
    """

    x: float
    y: float
    height: float
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0
    lateral_offset: float = 0.0
    vertical_offset: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "height", "yaw", "pitch", "roll", "lateral_offset", "vertical_offset"):
            object.__setattr__(self, name, _finite(f"TurretPose.{name}", getattr(self, name)))
        if self.height <= 0:
            raise ValueError(f"TurretPose.height must be > 0 m, got {self.height!r}")
        for name in ("pitch", "roll"):
            if abs(getattr(self, name)) >= 60:
                raise ValueError(f"TurretPose.{name} must be within ±60°, got {getattr(self, name)!r}")
        for name in ("lateral_offset", "vertical_offset"):
            if abs(getattr(self, name)) > 0.2:
                raise ValueError(f"TurretPose.{name} must be within ±0.2 m, got {getattr(self, name)!r}")

    @cached_property
    def rotation(self) -> tuple[float, ...]:
        """Row-major 3×3 ``R`` (mount → room) as 9 floats."""
        cy, sy = math.cos(math.radians(self.yaw)), math.sin(math.radians(self.yaw))
        cp, sp = math.cos(math.radians(self.pitch)), math.sin(math.radians(self.pitch))
        cr, sr = math.cos(math.radians(self.roll)), math.sin(math.radians(self.roll))
        # Rz(yaw) @ Ry(pitch) @ Rx(roll)
        return (
            cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
            sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
            -sp, cp * sr, cp * cr,
        )

    @cached_property
    def rotation_matrix(self) -> np.ndarray:
        return np.array(self.rotation, dtype=np.float64).reshape(3, 3)

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in (
            "x", "y", "height", "yaw", "pitch", "roll", "lateral_offset", "vertical_offset")}


def aim_solutions(pose: TurretPose, x: float, y: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Both ``(pan, depression)`` solutions (deg) that put the dot on floor point ``(x, y)``.

    A beam reaches a point from either side of the pan axis: the first solution has the point in
    front of the pan axis along the beam's horizontal direction (``X = +sqrt(ρ² − e²)``, the
    depression below 90° for a level mount), the second behind it (``X = −sqrt(ρ² − e²)``: pan
    about a half-turn away and the beam tipped past the vertical, or, near the nadir with a
    vertical offset, short of it). Pan is in (−180°, 180°]. Raises :class:`Unreachable` for a point
    within the emitter's lateral offset of the pan axis. Limits are not applied here.
    """
    r = pose.rotation
    dx, dy, dz = x - pose.x, y - pose.y, -pose.height
    mx = r[0] * dx + r[3] * dy + r[6] * dz  # R^T · d
    my = r[1] * dx + r[4] * dy + r[7] * dz
    mz = r[2] * dx + r[5] * dy + r[8] * dz
    e, b = pose.lateral_offset, pose.vertical_offset
    rho = math.hypot(mx, my)
    if rho <= abs(e) or rho == 0.0:
        raise Unreachable(f"floor point ({x!r}, {y!r}) is on the pan axis of the turret")
    phi = math.atan2(my, mx)
    lat = math.asin(e / rho)
    big_x = math.sqrt(rho * rho - e * e)
    big_h = -mz
    d = math.hypot(big_x, big_h)
    if d <= abs(b):
        raise Unreachable(f"floor point ({x!r}, {y!r}) is within the emitter offset of the pivot")
    off = math.asin(b / d)
    out = []
    for pan, dep in ((phi - lat, math.atan2(big_h, big_x) + off),
                     (phi - math.pi + lat, math.atan2(big_h, -big_x) + off)):
        pan_deg = _wrap180(math.degrees(pan))
        out.append((pan_deg, math.degrees(dep)))
    return out[0], out[1]


def _wrap180(a: float) -> float:
    a = math.fmod(a, 360.0)
    if a <= -180.0:
        a += 360.0
    elif a > 180.0:
        a -= 360.0
    return a


def angle_distance(a: tuple[float, float], b: tuple[float, float]) -> float:
    """The larger of the two angle differences (deg) between ``(pan, depression)`` pairs, the pan
    difference taken the short way round."""
    return max(abs(_wrap180(a[0] - b[0])), abs(a[1] - b[1]))


def aim(pose: TurretPose, x: float, y: float, near: tuple[float, float] | None = None) -> tuple[float, float]:
    """Beam angles ``(pan, depression)`` in degrees that put the dot on floor point ``(x, y)``.

    Of the two solutions (:func:`aim_solutions`) it returns the one nearest ``near`` (the current
    beam angles, by :func:`angle_distance`), so that aiming is continuous: a target near the nadir
    does not flip the pan by a half-turn. Without ``near``, the solution with the point in front
    of the pan axis. Pan is in (−180°, 180°]. Raises :class:`Unreachable` for a point within the
    emitter's lateral offset of the pan axis. Limits (range, servo travel) are not applied here.
    """
    front, back = aim_solutions(pose, x, y)
    if near is None:
        return front
    near = (_finite("near[0]", near[0]), _finite("near[1]", near[1]))
    return back if angle_distance(back, near) < angle_distance(front, near) else front


def beam(pose: TurretPose, pan: float,
         depression: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """The beam for angles in degrees: ``(origin, unit direction)``, both in the room frame."""
    p, t = math.radians(pan), math.radians(depression)
    cp, sp, ct, st = math.cos(p), math.sin(p), math.cos(t), math.sin(t)
    e, b = pose.lateral_offset, pose.vertical_offset
    dmx, dmy, dmz = ct * cp, ct * sp, -st
    omx = -e * sp + b * st * cp
    omy = e * cp + b * st * sp
    omz = b * ct
    r = pose.rotation
    origin = (
        pose.x + r[0] * omx + r[1] * omy + r[2] * omz,
        pose.y + r[3] * omx + r[4] * omy + r[5] * omz,
        pose.height + r[6] * omx + r[7] * omy + r[8] * omz,
    )
    direction = (
        r[0] * dmx + r[1] * dmy + r[2] * dmz,
        r[3] * dmx + r[4] * dmy + r[5] * dmz,
        r[6] * dmx + r[7] * dmy + r[8] * dmz,
    )
    return origin, direction


def floor_hit(pose: TurretPose, pan: float, depression: float) -> tuple[float, float] | None:
    """Where the beam at ``(pan, depression)`` (deg) lands on the floor, or ``None`` when it points
    at or above the horizon (in the room frame, so a tilted mount is handled)."""
    (ox, oy, oz), (dx, dy, dz) = beam(pose, pan, depression)
    if dz >= -_EPS_DOWN or oz <= 0.0:
        return None
    s = -oz / dz
    return ox + s * dx, oy + s * dy


# ---- batches (numpy), for the safety layer's search over candidate points --------------------


def aim_many(pose: TurretPose, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised :func:`aim` over ``xy`` of shape (N, 2): ``(pan, depression, ok)``, shape (N,)
    each; ``ok`` is False where the point is unreachable (angles are NaN there)."""
    xy = np.asarray(xy, dtype=np.float64)
    r = pose.rotation_matrix
    d = np.empty((xy.shape[0], 3))
    d[:, 0] = xy[:, 0] - pose.x
    d[:, 1] = xy[:, 1] - pose.y
    d[:, 2] = -pose.height
    m = d @ r  # rows are R^T · d
    e, b = pose.lateral_offset, pose.vertical_offset
    rho = np.hypot(m[:, 0], m[:, 1])
    ok = (rho > abs(e)) & (rho > 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        pan = np.arctan2(m[:, 1], m[:, 0]) - np.arcsin(np.where(ok, e / np.where(ok, rho, 1.0), np.nan))
        big_x = np.sqrt(np.where(ok, rho * rho - e * e, np.nan))
        big_h = -m[:, 2]
        dd = np.hypot(big_x, big_h)
        ok &= dd > abs(b)
        dep = np.arctan2(big_h, big_x) + np.arcsin(np.where(ok, b / np.where(ok, dd, 1.0), np.nan))
    pan_deg = np.degrees(pan)
    pan_deg = np.where(pan_deg <= -180.0, pan_deg + 360.0,
                       np.where(pan_deg > 180.0, pan_deg - 360.0, pan_deg))
    return np.where(ok, pan_deg, np.nan), np.where(ok, np.degrees(dep), np.nan), ok


def beam_origin_many(pose: TurretPose, pan: np.ndarray, depression: np.ndarray) -> np.ndarray:
    """Emitter positions (N, 3) in the room frame for arrays of angles (deg)."""
    p, t = np.radians(pan), np.radians(depression)
    cp, sp, ct, st = np.cos(p), np.sin(p), np.cos(t), np.sin(t)
    e, b = pose.lateral_offset, pose.vertical_offset
    om = np.stack([-e * sp + b * st * cp, e * cp + b * st * sp, b * ct], axis=1)
    return om @ pose.rotation_matrix.T + np.array([pose.x, pose.y, pose.height])


def floor_hit_many(pose: TurretPose, pan: np.ndarray, depression: np.ndarray) -> np.ndarray:
    """Vectorised :func:`floor_hit`: (N, 2) floor points, NaN rows where there is no floor hit."""
    p, t = np.radians(np.asarray(pan, dtype=np.float64)), np.radians(np.asarray(depression, dtype=np.float64))
    cp, sp, ct, st = np.cos(p), np.sin(p), np.cos(t), np.sin(t)
    dm = np.stack([ct * cp, ct * sp, -st], axis=1)
    d = dm @ pose.rotation_matrix.T
    o = beam_origin_many(pose, np.degrees(p), np.degrees(t))
    down = (d[:, 2] < -_EPS_DOWN) & (o[:, 2] > 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(down, -o[:, 2] / np.where(down, d[:, 2], -1.0), np.nan)
    out = o[:, :2] + s[:, None] * d[:, :2]
    out[~down] = np.nan
    return out


@dataclass(frozen=True)
class ServoMap:
    """Beam angles ↔ servo angles, with the servos' travel limits and home (all degrees).

    ``servo_pan = pan_zero + pan_sign · pan`` and ``servo_tilt = tilt_zero + tilt_sign · depression``.
    ``pan_zero`` is indistinguishable from the mount's yaw, so calibration fits the yaw and keeps
    ``pan_zero`` as given; ``tilt_zero`` is fitted.

    Attributes:
        pan_zero, tilt_zero: servo angle at pan 0 / at a horizontal beam.
        pan_sign, tilt_sign: +1 or −1 (the direction a servo angle increase turns the beam).
        pan_min, pan_max, tilt_min, tilt_max: travel limits; commands are always inside them.
        home_pan, home_tilt: where the servos park with the laser off.
    """

    pan_zero: float = 90.0
    tilt_zero: float = 0.0
    pan_sign: int = 1
    tilt_sign: int = 1
    pan_min: float = 0.0
    pan_max: float = 180.0
    tilt_min: float = 10.0
    tilt_max: float = 90.0
    home_pan: float = 90.0
    home_tilt: float = 80.0

    def __post_init__(self) -> None:
        for name in ("pan_zero", "tilt_zero", "pan_min", "pan_max", "tilt_min", "tilt_max",
                     "home_pan", "home_tilt"):
            object.__setattr__(self, name, _finite(f"ServoMap.{name}", getattr(self, name)))
        for name in ("pan_sign", "tilt_sign"):
            if getattr(self, name) not in (1, -1):
                raise ValueError(f"ServoMap.{name} must be +1 or -1, got {getattr(self, name)!r}")
            object.__setattr__(self, name, int(getattr(self, name)))
        for lo, hi in (("pan_min", "pan_max"), ("tilt_min", "tilt_max")):
            a, b = getattr(self, lo), getattr(self, hi)
            if not (0.0 <= a < b <= 270.0):
                raise ValueError(f"ServoMap.{lo}/{hi} must satisfy 0 <= {lo} < {hi} <= 270, got {a!r}, {b!r}")
        if not self.pan_min <= self.home_pan <= self.pan_max:
            raise ValueError(f"ServoMap.home_pan must be within [pan_min, pan_max], got {self.home_pan!r}")
        if not self.tilt_min <= self.home_tilt <= self.tilt_max:
            raise ValueError("ServoMap.home_tilt must be within [tilt_min, tilt_max], got "
                             f"{self.home_tilt!r}")

    def to_servo(self, pan: float, depression: float) -> tuple[float, float]:
        """Servo angles for beam angles; pan is unwrapped (±360°) to the representation nearest
        the middle of the pan travel."""
        sp = self.pan_zero + self.pan_sign * pan
        mid = 0.5 * (self.pan_min + self.pan_max)
        while sp - mid > 180.0:
            sp -= 360.0
        while sp - mid < -180.0:
            sp += 360.0
        return sp, self.tilt_zero + self.tilt_sign * depression

    def to_servo_many(self, pan: np.ndarray, depression: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sp = self.pan_zero + self.pan_sign * np.asarray(pan)
        mid = 0.5 * (self.pan_min + self.pan_max)
        sp = mid + (sp - mid + 180.0) % 360.0 - 180.0
        return sp, self.tilt_zero + self.tilt_sign * np.asarray(depression)

    def to_beam(self, servo_pan: float, servo_tilt: float) -> tuple[float, float]:
        """Beam angles ``(pan, depression)`` for servo angles."""
        return (servo_pan - self.pan_zero) * self.pan_sign, (servo_tilt - self.tilt_zero) * self.tilt_sign

    def within(self, servo_pan: float, servo_tilt: float) -> bool:
        return self.pan_min <= servo_pan <= self.pan_max and self.tilt_min <= servo_tilt <= self.tilt_max

    def clip(self, servo_pan: float, servo_tilt: float) -> tuple[float, float]:
        return (min(max(servo_pan, self.pan_min), self.pan_max),
                min(max(servo_tilt, self.tilt_min), self.tilt_max))

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in (
            "pan_zero", "tilt_zero", "pan_sign", "tilt_sign", "pan_min", "pan_max",
            "tilt_min", "tilt_max", "home_pan", "home_tilt")}
