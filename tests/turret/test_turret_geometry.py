"""Floor ↔ pan/tilt geometry: exact round trips, the offset formulas, horizon, servo map."""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from catmouse.turret.geometry import (
    ServoMap,
    TurretPose,
    Unreachable,
    aim,
    aim_many,
    aim_solutions,
    angle_distance,
    beam,
    floor_hit,
    floor_hit_many,
)

poses = st.builds(
    TurretPose,
    x=st.floats(-1.0, 5.0),
    y=st.floats(-1.0, 4.0),
    height=st.floats(0.3, 2.5),
    yaw=st.floats(-180.0, 180.0),
    pitch=st.floats(-20.0, 20.0),
    roll=st.floats(-20.0, 20.0),
    lateral_offset=st.floats(-0.05, 0.05),
    vertical_offset=st.floats(-0.05, 0.05),
)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(pose=poses, x=st.floats(0.0, 4.0), y=st.floats(0.0, 3.0))
def test_round_trip_floor_angles_floor(pose, x, y):
    rho = math.hypot(x - pose.x, y - pose.y)
    if rho < 0.2:  # near the pan axis (and within the offsets) aim is ill-conditioned
        return
    try:
        pan, dep = aim(pose, x, y)
    except Unreachable:
        return
    hit = floor_hit(pose, pan, dep)
    if hit is None:  # only possible for points beyond a tilted mount's horizon
        (ox, oy, oz), (dx, dy, dz) = beam(pose, pan, dep)
        assert dz > -1e-6
        return
    assert abs(hit[0] - x) < 1e-9 and abs(hit[1] - y) < 1e-9


NADIR_FLIP = TurretPose(x=0, y=0, height=0.65625, yaw=0, pitch=0, roll=17.0, lateral_offset=0,
                        vertical_offset=-0.048828125)
"""Hypothesis found it: at pan 0°, depression 86° the dot lands behind the pan axis, and the
solution in front of it (pan 180°) is the other branch of the inverse."""


@settings(max_examples=200, deadline=None, derandomize=True)
@given(pose=poses, pan=st.floats(-179.0, 179.0), dep=st.floats(2.0, 88.0))
@example(pose=NADIR_FLIP, pan=0.0, dep=86.0)
def test_round_trip_angles_floor_angles(pose, pan, dep):
    """Aiming from the current angles at the point they hit gives those angles back: the nearest
    solution, never the other branch."""
    hit = floor_hit(pose, pan, dep)
    if hit is None or math.hypot(hit[0] - pose.x, hit[1] - pose.y) < 0.2:
        return
    p2, d2 = aim(pose, *hit, near=(pan, dep))
    assert abs((p2 - pan + 180) % 360 - 180) < 1e-7 and abs(d2 - dep) < 1e-7
    # both solutions hit the point, and they are far apart (a flip between them is a large move)
    a, b = aim_solutions(pose, *hit)
    for sol in (a, b):
        h2 = floor_hit(pose, *sol)
        assert h2 is not None and math.hypot(h2[0] - hit[0], h2[1] - hit[1]) < 1e-7
    assert angle_distance(a, b) > 90.0


def test_nadir_flip_example():
    hit = floor_hit(NADIR_FLIP, 0.0, 86.0)
    front, back = aim_solutions(NADIR_FLIP, *hit)
    assert front == pytest.approx((179.99999999999835, 85.83950710482556), abs=1e-9)  # what aim gave before
    assert back == pytest.approx((0.0, 86.0), abs=1e-9)
    assert aim(NADIR_FLIP, *hit, near=(0.0, 86.0)) == back
    assert aim(NADIR_FLIP, *hit, near=(170.0, 80.0)) == front
    assert aim(NADIR_FLIP, *hit) == front  # without the current angles: the point in front
    with pytest.raises(ValueError, match="near"):
        aim(NADIR_FLIP, *hit, near=(float("nan"), 0.0))


def test_level_mount_matches_the_offset_formulas():
    e, b, h = 0.03, 0.02, 1.0
    pose = TurretPose(0.0, 0.0, h, lateral_offset=e, vertical_offset=b)
    x, y = 2.0, 1.0
    rho = math.hypot(x, y)
    phi = math.atan2(y, x)
    big_x = math.sqrt(rho**2 - e**2)
    pan, dep = aim(pose, x, y)
    assert pan == pytest.approx(math.degrees(phi - math.asin(e / rho)), abs=1e-12)
    assert dep == pytest.approx(math.degrees(math.atan2(h, big_x) + math.asin(b / math.hypot(big_x, h))),
                                abs=1e-12)


def test_simple_cases_are_exact():
    pose = TurretPose(1.0, 1.0, 1.0)
    assert aim(pose, 2.0, 1.0) == pytest.approx((0.0, 45.0), abs=1e-12)
    assert aim(pose, 1.0, 2.0) == pytest.approx((90.0, 45.0), abs=1e-12)
    assert floor_hit(pose, 180.0, 45.0) == pytest.approx((0.0, 1.0), abs=1e-12)
    yawed = TurretPose(0.0, 0.0, 1.0, yaw=90.0)
    assert aim(yawed, 0.0, 1.0) == pytest.approx((0.0, 45.0), abs=1e-12)


def test_no_floor_hit_at_or_above_the_horizon():
    pose = TurretPose(0.0, 0.0, 1.0)
    assert floor_hit(pose, 0.0, 0.0) is None
    assert floor_hit(pose, 30.0, -5.0) is None
    # a mount pitched 10° nose-up: a depression of 5° in the mount frame is above the world horizon
    up = TurretPose(0.0, 0.0, 1.0, pitch=-10.0)
    assert floor_hit(up, 0.0, 5.0) is None
    hit = floor_hit(up, 0.0, 15.0)
    assert hit == pytest.approx((1.0 / math.tan(math.radians(5.0)), 0.0), rel=1e-12)


def test_point_on_the_pan_axis_is_unreachable():
    with pytest.raises(Unreachable):
        aim(TurretPose(1.0, 1.0, 1.0, lateral_offset=0.02), 1.0, 1.01)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(height=0.0), "height must be > 0"),
        (dict(height=float("nan")), "height must be finite"),
        (dict(pitch=70.0), "pitch must be within"),
        (dict(lateral_offset=0.5), "lateral_offset must be within"),
        (dict(x="a"), "x must be a number"),
    ],
)
def test_pose_validation(kw, match):
    args = dict(x=0.0, y=0.0, height=1.0)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        TurretPose(**args)


def test_vectorised_matches_scalar():
    rng = np.random.default_rng(3)
    pose = TurretPose(2.0, 0.0, 1.2, yaw=90.0, pitch=5.0, roll=-3.0, lateral_offset=0.01,
                      vertical_offset=0.02)
    xy = np.column_stack([rng.uniform(0, 4, 200), rng.uniform(0.3, 3, 200)])
    pan, dep, ok = aim_many(pose, xy)
    assert ok.all()
    for i in range(len(xy)):
        p, d = aim(pose, *xy[i])
        assert pan[i] == pytest.approx(p, abs=1e-9) and dep[i] == pytest.approx(d, abs=1e-9)
    hits = floor_hit_many(pose, pan, dep)
    assert np.allclose(hits, xy, atol=1e-9)
    none = floor_hit_many(pose, np.array([0.0]), np.array([-10.0]))
    assert np.isnan(none).all()


def test_servo_map():
    s = ServoMap(pan_zero=90.0, tilt_zero=10.0, pan_sign=-1, tilt_sign=1)
    assert s.to_servo(30.0, 40.0) == (60.0, 50.0)
    assert s.to_beam(60.0, 50.0) == (30.0, 40.0)
    # pan unwraps to the representation nearest the middle of the travel
    s2 = ServoMap(pan_zero=170.0, pan_min=0.0, pan_max=180.0)
    assert s2.to_servo(-175.0, 0.0)[0] == pytest.approx(-5.0)
    assert s2.to_servo(175.0, 0.0)[0] == pytest.approx(-15.0)
    assert s.clip(-5.0, 200.0) == (0.0, 90.0)
    with pytest.raises(ValueError, match="pan_sign must be"):
        ServoMap(pan_sign=2)
    with pytest.raises(ValueError, match="home_tilt must be within"):
        ServoMap(home_tilt=5.0)
