"""Calibration: least-squares fits recover the pose, JSON round trip, refusal to run badly calibrated."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from catmouse.turret.calibration import (
    Arena,
    Calibration,
    CalibrationError,
    FitReport,
    RoomTransform,
    fit_calibration,
    fit_room_transform,
    load_calibration,
    save_calibration,
    simulated_calibration,
)
from catmouse.turret.geometry import ServoMap, TurretPose


def _truth(level=False):
    pose = TurretPose(x=1.9, y=0.05, height=1.15, yaw=92.0, pitch=0.0 if level else 4.0,
                      roll=0.0 if level else -3.0, lateral_offset=0.01, vertical_offset=0.015)
    servos = ServoMap(pan_zero=90.0, tilt_zero=3.0, tilt_min=5.0, tilt_max=88.0)
    return Calibration(pose=pose, servos=servos, max_range=3.8, min_range=0.25)


def _measure(cal, points, rng, noise_deg=0.0):
    angles = np.array([cal.angles_for(*p) for p in points])
    return angles + rng.normal(0.0, noise_deg, angles.shape)


def _guess(truth):
    # tape-measured: a few cm and degrees off; the tilt zero unknown
    pose = replace(truth.pose, x=2.0, y=0.0, height=1.2, yaw=90.0, pitch=0.0, roll=0.0)
    return replace(truth, pose=pose, servos=replace(truth.servos, tilt_zero=0.0), fit=None)


POINTS = [(0.5, 0.8), (3.5, 0.8), (0.6, 2.6), (3.4, 2.6), (2.0, 1.5), (1.2, 2.0), (2.8, 1.1), (2.0, 2.8)]


def test_full_fit_recovers_the_pose_exactly_without_noise():
    truth = _truth()
    rng = np.random.default_rng(0)
    angles = _measure(truth, POINTS, rng)
    cal = fit_calibration(angles, POINTS, _guess(truth))
    for k in ("x", "y", "height", "yaw", "pitch", "roll"):
        assert getattr(cal.pose, k) == pytest.approx(getattr(truth.pose, k), abs=1e-6), k
    assert cal.servos.tilt_zero == pytest.approx(3.0, abs=1e-6)
    assert cal.fit.method == "full" and cal.fit.n_points == 8
    assert cal.fit.rms_m < 1e-6 and cal.fit.rms_deg < 1e-6


def test_full_fit_with_noise_reports_its_residual():
    truth = _truth()
    rng = np.random.default_rng(1)
    angles = _measure(truth, POINTS, rng, noise_deg=0.3)
    cal = fit_calibration(angles, POINTS, _guess(truth))
    assert 0.05 < cal.fit.rms_deg < 0.5
    assert 0.001 < cal.fit.rms_m < 0.03
    assert abs(cal.pose.height - truth.pose.height) < 0.05
    # the fitted model aims within a few cm over the arena
    for p in [(1.0, 1.0), (3.0, 2.0)]:
        hit = truth.floor_point(*cal.angles_for(*p))
        assert math.hypot(hit[0] - p[0], hit[1] - p[1]) < 0.05
    cal.require_fitted(0.05)


def test_quick_four_point_fit_on_a_level_mount():
    truth = _truth(level=True)
    pts = POINTS[:4]
    angles = _measure(truth, pts, np.random.default_rng(2))
    cal = fit_calibration(angles, pts, _guess(truth), level=True)
    assert cal.fit.method == "quick4"
    assert cal.pose.pitch == 0.0 and cal.pose.roll == 0.0
    assert cal.pose.height == pytest.approx(1.15, abs=1e-6)
    assert cal.fit.rms_m < 1e-6


def test_fit_input_errors():
    truth = _truth()
    with pytest.raises(CalibrationError, match="needs at least 6 measured pairs, got 5"):
        fit_calibration([[90, 40]] * 5, [[1, 1]] * 5, truth)
    with pytest.raises(CalibrationError, match="needs at least 4 measured pairs, got 3"):
        fit_calibration([[90, 40]] * 3, [[1, 1]] * 3, truth, level=True)
    with pytest.raises(CalibrationError, match=r"angles must have shape \(N, 2\)"):
        fit_calibration([1, 2, 3], [[1, 1]], truth)
    bad = [[90, 40]] * 6
    bad[2] = [float("nan"), 40]
    with pytest.raises(CalibrationError, match="measured pair 2 is not finite"):
        fit_calibration(bad, [[1, 1]] * 6, truth)


def test_json_round_trip(tmp_path):
    cal = replace(simulated_calibration(), arena=Arena(4.0, 3.0, (((1, 1), (1.5, 1), (1.5, 1.4)),)),
                  room_transform=RoomTransform(12.0, 0.5, -0.2, 0.01))
    save_calibration(cal, tmp_path / "cal.json")
    back = load_calibration(tmp_path / "cal.json")
    assert back == cal
    assert json.loads((tmp_path / "cal.json").read_text())["schema_version"] == 1


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d.update(schema_version=2), "schema_version is 2, expected 1"),
        (lambda d: d.update(kind="other"), "'kind' must be"),
        (lambda d: d["pose"].update(height=-1), r"pose: TurretPose.height must be > 0 m, got -1"),
        (lambda d: d["pose"].pop("x"), "pose: .*missing 1 required positional argument: 'x'"),
        (lambda d: d.update(max_range=0.1), "max_range must be > min_range"),
        (lambda d: d["arena"].update(prohibited=[[[0, 0], [1, 1]]]), r"prohibited\[0\] needs >= 3"),
        (lambda d: d["servos"].update(pan_min=100, pan_max=50), "pan_min/pan_max must satisfy"),
    ],
)
def test_load_errors_name_the_field(tmp_path, edit, match):
    d = simulated_calibration().to_dict()
    edit(d)
    (tmp_path / "c.json").write_text(json.dumps(d))
    with pytest.raises(CalibrationError, match=match) as e:
        load_calibration(tmp_path / "c.json")
    assert "c.json" in str(e.value)


def test_load_missing_and_garbage(tmp_path):
    with pytest.raises(CalibrationError, match="does not exist"):
        load_calibration(tmp_path / "none.json")
    (tmp_path / "g.json").write_text("{")
    with pytest.raises(CalibrationError, match="not valid JSON"):
        load_calibration(tmp_path / "g.json")


def test_refuses_uncalibrated_or_poor_fit():
    cal = replace(simulated_calibration(), fit=None)
    with pytest.raises(CalibrationError, match="uncalibrated"):
        cal.require_fitted()
    poor = replace(cal, fit=FitReport("full", 8, 0.12, 0.3, 1.0, 2.0))
    with pytest.raises(CalibrationError, match="residual 0.120 m exceeds the 0.050 m threshold"):
        poor.require_fitted(0.05)


def test_reach_limits():
    cal = simulated_calibration()  # pivot (2, 0) at 1.2 m, range 0.25–3.8 m
    assert cal.angles_for(2.0, 0.1) is None  # inside min_range
    assert cal.angles_for(2.0, 3.9) is None  # beyond max_range
    a = cal.angles_for(2.0, 1.0)
    big_x = math.sqrt(1.0 - 0.01**2)
    dep = math.degrees(math.atan2(1.2, big_x) + math.asin(0.015 / math.hypot(big_x, 1.2)))
    assert a == pytest.approx((90.0 - math.degrees(math.asin(0.01)), dep), abs=1e-9)
    assert cal.floor_point(*a) == pytest.approx((2.0, 1.0), abs=1e-9)
    assert cal.floor_point(90.0, 10.0) is None  # 10° down from 1.2 m lands 6.8 m away: beyond max_range


def test_room_transform_fit_and_apply():
    truth = RoomTransform(theta=33.0, tx=1.5, ty=-0.4, floor_y=0.02)
    room = np.array([[0.5, 0.5], [3.5, 0.5], [3.5, 2.5], [0.5, 2.5]])
    # invert the transform to make SteamVR samples: (x, -z) = Rot(-theta) (room - t)
    c, s = math.cos(math.radians(33.0)), math.sin(math.radians(33.0))
    uv = (room - [1.5, -0.4]) @ np.array([[c, -s], [s, c]])
    vr = np.column_stack([uv[:, 0], np.full(4, 0.02), -uv[:, 1]])
    fit = fit_room_transform(vr, room)
    assert fit.theta == pytest.approx(33.0, abs=1e-9) and fit.tx == pytest.approx(1.5, abs=1e-9)
    assert fit.ty == pytest.approx(-0.4, abs=1e-9) and fit.floor_y == pytest.approx(0.02, abs=1e-12)
    x, y, h = fit.apply(*vr[2])
    assert (x, y, h) == pytest.approx((3.5, 2.5, 0.0), abs=1e-9)
    with pytest.raises(CalibrationError, match="need >= 2 pairs"):
        fit_room_transform([[0, 0, 0]], [[0, 0]])
