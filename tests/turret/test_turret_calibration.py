"""Calibration: least-squares fits recover the pose, JSON round trip, refusal to run badly calibrated;
pair sets that cannot promise the floor error limit are refused by the fit, the CLI and the console."""

import json
import math
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catmouse.turret.calibration import (
    MAX_FLOOR_ERROR_M,
    SERVO_RESOLUTION_DEG,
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
    with pytest.raises(CalibrationError, match="measured pair 3 is not finite"):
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


# ------------------------------------------------------------------------------------------------
# calibrations that cannot lie: degenerate pair sets are refused, naming why
# ------------------------------------------------------------------------------------------------

ROOT = Path(__file__).resolve().parents[2]
ARC = [(1.9 + 2.5 * math.cos(a), 0.05 + 2.5 * math.sin(a)) for a in np.radians([10, 40, 70, 110, 140, 170])]
OFF_BY_30CM = POINTS[:4] + [(2.3, 1.5)] + POINTS[5:6]  # pair 5's mark measured 0.3 m off
DEGENERATE = {  # name: (marks, the angles' true marks, the reason)
    "identical": ([(2.0, 1.5)] * 6, None, r"pairs 1 and 2 are the same mark \(0\.000 m apart\)"),
    "a repeated mark": (POINTS[:5] + [POINTS[2]], None, r"pairs 3 and 6 are the same mark"),
    "collinear": ([(0.5 + 0.5 * i, 0.5 + 0.4 * i) for i in range(6)], None,
                  r"the marks are nearly collinear \(all within 0\.000 m of one line 3\.20 m long\)"),
    "clustered": ([(2.0 + 0.01 * (i % 3), 1.5 + 0.01 * (i // 3)) for i in range(6)], None,
                  r"the marks span only 0\.02 m × 0\.01 m of a 4\.0 × 3\.0 m arena"),
    "a cluster and one far mark": ([(2.0 + 0.01 * i, 1.5) for i in range(5)] + [(3.5, 2.6)], None,
                                   r"the marks are nearly collinear"),
    "on an arc around the turret": (ARC, None, r"ill-conditioned fit \(condition number "
                                    r"2\.76e\+03 > 1e\+03\): the marks do not pin down tilt_zero and height"),
    "one far outlier": (OFF_BY_30CM, POINTS[:6], r"pair 5's residual 0\.30 m is an outlier: the "
                        r"other 5 pairs fit to 0\.00° without it"),
    "a gross blunder": (POINTS + [(3.0, 2.9)], POINTS + [POINTS[0]], r"pair 9's residual 3\.26 m "
                        r"is an outlier: the other 8 pairs fit to 0\.00° without it"),
    "half the arena": ([(0.4, 0.6), (1.8, 0.6), (0.5, 2.7), (1.8, 2.7), (1.0, 1.5), (1.5, 2.0)], None,
                       r"worst floor error over the arena 0\.154 m > 0\.080 m limit \(at \(4\.00, 3\.00\) m, "
                       r"for 0\.14° of angle noise\)"),
}


def _degenerate(name):
    marks, true_marks, match = DEGENERATE[name]
    truth = _truth()
    return _measure(truth, true_marks or marks, np.random.default_rng(0)), marks, match


@pytest.mark.parametrize("name", sorted(DEGENERATE))
def test_fit_refuses_pairs_that_cannot_promise_the_limit(name):
    angles, marks, match = _degenerate(name)
    with pytest.raises(CalibrationError, match=match):
        fit_calibration(angles, marks, _guess(_truth()))


def test_zero_residual_does_not_promise_zero_error():
    truth = _truth()
    cal = fit_calibration(_measure(truth, POINTS, np.random.default_rng(0)), POINTS, _guess(truth))
    assert cal.fit.rms_m < 1e-9
    assert cal.fit.sigma_deg == SERVO_RESOLUTION_DEG / math.sqrt(12.0)  # the servo's floor, not the residual
    assert cal.fit.floor_error_m == pytest.approx(0.0664, abs=5e-4)  # at the far corner, 3.5 m away
    assert cal.fit.floor_error_at == (0.0, 3.0)
    # the limit is a keyword: the same pairs cannot promise 5 cm
    with pytest.raises(CalibrationError, match=r"worst floor error over the arena 0\.066 m > 0\.050 m limit"):
        fit_calibration(_measure(truth, POINTS, np.random.default_rng(0)), POINTS, _guess(truth),
                        max_floor_error_m=0.05)
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(CalibrationError, match="max_floor_error_m must be"):
            fit_calibration(_measure(truth, POINTS, np.random.default_rng(0)), POINTS, _guess(truth),
                            max_floor_error_m=bad)


def test_noisy_residuals_widen_the_promise():
    truth = _truth()
    angles = _measure(truth, POINTS, np.random.default_rng(1), noise_deg=0.3)
    cal = fit_calibration(angles, POINTS, _guess(truth))
    assert cal.fit.sigma_deg > SERVO_RESOLUTION_DEG / math.sqrt(12.0)  # the residuals' own, larger
    assert 0.0664 < cal.fit.floor_error_m <= MAX_FLOOR_ERROR_M


def test_the_promise_is_saved_and_required(tmp_path):
    truth = _truth()
    cal = fit_calibration(_measure(truth, POINTS, np.random.default_rng(0)), POINTS, _guess(truth))
    save_calibration(cal, tmp_path / "cal.json")
    d = json.loads((tmp_path / "cal.json").read_text())
    assert d["fit"]["floor_error_m"] == cal.fit.floor_error_m and d["fit"]["floor_error_at"] == [0.0, 3.0]
    assert load_calibration(tmp_path / "cal.json") == cal
    cal.require_fitted(0.05)
    with pytest.raises(CalibrationError, match=r"promises a worst floor error of 0\.066 m, above the "
                       r"0\.050 m limit"):
        cal.require_fitted(0.05, max_floor_error_m=0.05)
    # a file from a fit that recorded no promise (an older version) loads, but does not run
    for k in ("floor_error_m", "floor_error_at", "sigma_deg"):
        del d["fit"][k]
    (tmp_path / "old.json").write_text(json.dumps(d))
    old = load_calibration(tmp_path / "old.json")
    assert old.fit.floor_error_m is None
    with pytest.raises(CalibrationError, match=r"records no promised floor error \(fitted by an "
                       r"older version\): refit it"):
        old.require_fitted()
    # the simulator's own calibration is exact by construction
    simulated_calibration().require_fitted()
    replace(simulated_calibration(), fit=FitReport("simulated", 0, 0.0, 0.0, 0.0, 0.0)).require_fitted()
    d["fit"]["floor_error_m"] = -0.01
    (tmp_path / "neg.json").write_text(json.dumps(d))
    with pytest.raises(CalibrationError, match=r"neg\.json: fit: FitReport\.floor_error_m must be >= 0"):
        load_calibration(tmp_path / "neg.json")


def _pairs_csv(path, angles, marks):
    rows = ["pan,tilt,x,y"] + [",".join(repr(float(v)) for v in (*a, x, y))
                               for a, (x, y) in zip(angles, marks)]
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize("name", ["identical", "collinear", "clustered", "one far outlier", "half the arena"])
def test_cli_calibrate_refuses_degenerate_pairs(tmp_path, capsys, name):
    from catmouse.turret import __main__ as cli

    angles, marks, match = _degenerate(name)
    pairs = _pairs_csv(tmp_path / "pairs.csv", angles, marks)
    save_calibration(_guess(_truth()), tmp_path / "guess.json")
    rc = cli.main(["calibrate", str(pairs), "--initial", str(tmp_path / "guess.json"),
                   "--out", str(tmp_path / "cal.json")])
    err = capsys.readouterr().err
    assert rc == 2 and f"error: {pairs}: no calibration written: " in err
    assert re.search(match, err), err
    assert not (tmp_path / "cal.json").exists()


def test_cli_calibrate_in_a_subprocess(tmp_path):
    """``python -m catmouse.turret calibrate``: a good set writes the file, a degenerate one is refused."""
    truth = _truth()
    save_calibration(_guess(truth), tmp_path / "guess.json")
    good = _pairs_csv(tmp_path / "good.csv", _measure(truth, POINTS, np.random.default_rng(0)), POINTS)
    bad = _pairs_csv(tmp_path / "bad.csv", *_degenerate("identical")[:2])
    cmd = [sys.executable, "-m", "catmouse.turret", "calibrate", "--initial", str(tmp_path / "guess.json")]
    ok = subprocess.run(cmd + [str(good), "--out", str(tmp_path / "good.json")], cwd=ROOT,
                        capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert (json.loads(ok.stdout)["fit"]["floor_error_m"]
            == load_calibration(tmp_path / "good.json").fit.floor_error_m)
    no = subprocess.run(cmd + [str(bad), "--out", str(tmp_path / "bad.json")], cwd=ROOT,
                        capture_output=True, text=True)
    assert (no.returncode == 2 and "pairs 1 and 2 are the same mark" in no.stderr
            and "Traceback" not in no.stderr)
    assert not (tmp_path / "bad.json").exists()


def test_cli_calibrate_max_floor_error(tmp_path, capsys):
    from catmouse.turret import __main__ as cli

    truth = _truth()
    save_calibration(_guess(truth), tmp_path / "guess.json")
    good = _pairs_csv(tmp_path / "good.csv", _measure(truth, POINTS, np.random.default_rng(0)), POINTS)
    base = ["calibrate", str(good), "--initial", str(tmp_path / "guess.json"), "--out",
            str(tmp_path / "cal.json")]
    assert cli.main(base + ["--max-floor-error", "0.05"]) == 2  # more than these 8 marks can promise
    assert "worst floor error over the arena 0.066 m > 0.050 m limit" in capsys.readouterr().err
    assert not (tmp_path / "cal.json").exists()
    assert cli.main(base + ["--max-floor-error", "0.07"]) == 0
    assert load_calibration(tmp_path / "cal.json").fit.floor_error_m == pytest.approx(0.0664, abs=5e-4)


def _console_service(tmp_path):
    """The console's runtime service (no sessions) on the tape-measured guess of the true turret."""
    service = pytest.importorskip("catmouse.turret.service")
    truth = _truth()
    return service, service.TurretService(lambda *a: None, _guess(truth), _guess(truth),
                                          tmp_path / "cal.json")


def _console_pairs(angles, marks) -> list:
    """(pan, tilt, x, y) rows as the console records them."""
    return [(float(a[0]), float(a[1]), float(x), float(y)) for a, (x, y) in zip(angles, marks)]


@pytest.mark.parametrize("name", ["identical", "collinear", "clustered", "one far outlier"])
def test_console_fit_refuses_degenerate_pairs_and_save_has_nothing(tmp_path, name):
    service, svc = _console_service(tmp_path)
    angles, marks, match = _degenerate(name)
    svc.pairs = _console_pairs(angles, marks)
    with pytest.raises(CalibrationError, match=match):
        svc.fit(quick=False)
    assert svc.fitted is None
    with pytest.raises(service.ConsoleConflict, match="nothing to save"):
        svc.save()
    assert not (tmp_path / "cal.json").exists()
    # the good set fits, shows its promise, and saves
    svc.pairs = _console_pairs(_measure(_truth(), POINTS, np.random.default_rng(0)), POINTS)
    assert svc.fit(quick=False)["floor_error_m"] == pytest.approx(0.0664, abs=5e-4)
    assert svc.save()["in_use"] is True and load_calibration(tmp_path / "cal.json").fit.floor_error_m < 0.07


def test_console_a_refused_fit_after_a_good_one_leaves_nothing_to_save(tmp_path):
    """Save writes the fit of the pairs on the list, or nothing: a refused refit (or a new pair)
    drops the earlier fit, so Save cannot write it beside a pairs CSV it does not match."""
    service, svc = _console_service(tmp_path)
    svc.pairs = _console_pairs(_measure(_truth(), POINTS, np.random.default_rng(0)), POINTS)
    svc.fit(quick=False)
    assert svc.fitted is not None
    angles, marks, match = _degenerate("identical")
    svc.pairs = _console_pairs(angles, marks)
    with pytest.raises(CalibrationError, match=match):
        svc.fit(quick=False)
    assert svc.fitted is None
    with pytest.raises(service.ConsoleConflict, match="nothing to save"):
        svc.save()
    assert not (tmp_path / "cal.json").exists()


@pytest.mark.slow
def test_the_promise_holds_for_most_noisy_fits():
    """100 fits of the 8 marks with the servo's resolution as noise (uniform ±0.25°): the true worst
    floor error over the arena stays within the promise in ≥ 85 % of the fits accepted (measured:
    79 of 87)."""
    truth = _truth()
    rng = np.random.default_rng(0)
    grid = np.array([(x, y) for x in np.linspace(0, 4, 41) for y in np.linspace(0, 3, 31)])
    accepted = held = 0
    for _ in range(100):
        angles = _measure(truth, POINTS, rng) + rng.uniform(-0.25, 0.25, (len(POINTS), 2))
        try:
            cal = fit_calibration(angles, POINTS, _guess(truth))
        except CalibrationError:
            continue
        accepted += 1
        sp, st, ok = cal.reachable_many(grid)
        worst = max(math.dist(truth.floor_point(a, b), g) for g, a, b in zip(grid[ok], sp[ok], st[ok]))
        held += worst <= cal.fit.floor_error_m
    assert accepted >= 80 and held >= 0.85 * accepted, (accepted, held)
