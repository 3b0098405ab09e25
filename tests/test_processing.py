"""PlayMeow's data processing (SPEC §6): resampling, jitter filter, derivatives, scaling, windows, splits."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from catmouse.data.processing import (
    ProcessingConfig,
    Scaler,
    Track,
    as_track,
    build_dataset,
    hampel_filter,
    holdout_split,
    kfold_by_session,
    make_windows,
    resample,
    session_features,
    velocity_acceleration,
    window_starts,
)
from catmouse.data.sessionlog import SessionLog, SessionLogWriter, read_session, standard_columns

META = {"rates": {"physics_hz": 50, "control_hz": 10}, "room": {"width": 4.0, "height": 3.0, "furniture": []},
        "seed": 0, "schema_version": 1}


def _session(n_rows, amplitude=1.0, phase=0.0, t=None, path=None):
    """A cat circling the room centre and a still mouse, logged at 50 Hz, as an in-memory SessionLog."""
    t = np.arange(n_rows) / 50.0 if t is None else np.asarray(t, dtype=np.float64)
    cols = {
        "t": t,
        "cat_0_x": 2.0 + amplitude * np.cos(0.5 * t + phase),
        "cat_0_y": 1.5 + amplitude * np.sin(0.5 * t + phase),
        "cat_0_vx": -0.5 * amplitude * np.sin(0.5 * t + phase),
        "cat_0_vy": 0.5 * amplitude * np.cos(0.5 * t + phase), "mouse_0_x": np.full(n_rows, 1.0),
        "mouse_0_y": np.full(n_rows, 1.0), "mouse_0_vx": np.zeros(n_rows), "mouse_0_vy": np.zeros(n_rows),
        "events": np.array([""] * n_rows),
    }
    return SessionLog(meta=dict(META), columns=cols, path=path)


def _write(tmp_path, name, log):
    """Write ``log`` with SessionLogWriter and read it back, so that messages carry a real file path."""
    cols = standard_columns(["cat_0", "mouse_0"])
    with SessionLogWriter(tmp_path / name, cols, {k: META[k] for k in ("rates", "room", "seed")}) as w:
        for i in range(log.n_rows):
            w.write({c: (log.columns[c][i] if c in log.columns else (0.0 if c != "events" else ""))
                     for c in cols})
    return read_session(tmp_path / name)


# -- resampling ----------------------------------------------------------------------------------------------


def test_resample_block_mean_of_ramp_and_sine():
    n, t = 1003, np.arange(1003) / 50.0  # 3 rows past the last whole block: dropped
    w = 2 * math.pi * 0.7
    log = SessionLog(meta=dict(META), columns={"t": t, "a": 2.0 + 3.0 * t, "s": np.sin(w * t),
                                               "events": np.array([""] * n)})
    out = resample(log, 5.0)
    assert out.rate_hz == 5.0 and out.n_rows == 100 and set(out.columns) == {"t", "a", "s"}
    k = np.arange(100)
    centre = 0.2 * k + 0.09  # mean of t over rows 10k .. 10k+9
    np.testing.assert_allclose(out.columns["t"], centre, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.columns["a"], 2.0 + 3.0 * centre, rtol=0, atol=1e-12)
    h = 1 / 50.0  # mean of sin(w (t0 + j h)), j = 0..9, in closed form
    expected = np.sin(w * centre) * np.sin(10 * w * h / 2) / (10 * np.sin(w * h / 2))
    np.testing.assert_allclose(out.columns["s"], expected, rtol=0, atol=1e-12)
    assert resample(log, 50.0).columns["s"].tolist() == log.columns["s"].tolist()
    with pytest.raises(ValueError, match="not a whole number"):
        resample(log, 7.0)


# -- jitter filter -------------------------------------------------------------------------------------------


def test_hampel_removes_spike_and_keeps_smooth_signals():
    t = np.arange(500) / 50.0
    smooth = 2.0 + 0.5 * np.sin(2 * math.pi * 0.2 * t)  # a cat at up to 0.63 m/s, 12.6 mm per 50 Hz row
    assert np.array_equal(hampel_filter(smooth), smooth)
    ramp = 0.3 * t
    assert np.array_equal(hampel_filter(ramp), ramp)
    step = np.where(t < 3.0, 0.0, 1.0)
    assert np.array_equal(hampel_filter(step), step)  # an edge is not jitter
    spiky = smooth.copy()
    spiky[200] += 0.3  # tracker jitter: 30 cm off for one row
    spiky[300] -= 0.3
    out = hampel_filter(spiky)
    # a replaced sample is a neighbour's value: off by a step or two at most
    step = np.abs(np.diff(smooth)).max()
    assert abs(out[200] - smooth[200]) <= 2 * step and abs(out[300] - smooth[300]) <= 2 * step < 0.3 / 10
    others = np.r_[0:200, 201:300, 301:500]
    assert np.array_equal(out[others], smooth[others])


# -- derivatives ---------------------------------------------------------------------------------------------


def test_velocity_acceleration_of_a_quadratic():
    rate, t = 5.0, np.arange(20) / 5.0
    p = 1.0 + 2.0 * t + 1.5 * t**2  # v = 2 + 3 t, a = 3
    v, a = velocity_acceleration(p, rate)
    np.testing.assert_allclose(v[1:], 2.0 + 3.0 * (t[1:] - 0.1), rtol=0, atol=1e-9)  # backward: t - dt/2
    assert v[0] == v[1]
    np.testing.assert_allclose(a, 3.0, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match=">= 3"):
        velocity_acceleration(p[:2], rate)


# -- windows -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [15, 16, 17, 18, 50, 51])
def test_window_counts_overlap_and_targets(n):
    f = np.arange(n * 3, dtype=np.float64).reshape(n, 3)
    X, y = make_windows(f, window=10, stride=2, horizon=5)
    count = (n - 10 - 5) // 2 + 1
    assert X.shape == (count, 10, 3) and y.shape == (count, 2)
    for k in range(count):
        assert np.array_equal(X[k], f[2 * k: 2 * k + 10])  # window k+1 starts 2 steps after window k
        assert np.array_equal(y[k], f[2 * k + 9 + 5, :2])  # 5 steps after the window's last step
    assert len(window_starts(n, 10, 2, 5)) == count


def test_windows_of_a_session_and_config():
    cfg = ProcessingConfig()
    assert cfg.stride == 2 and cfg.feature_names == ("cat_0_x", "cat_0_y", "cat_0_vx", "cat_0_vy", "cat_0_ax",
                                                     "cat_0_ay")
    (f,) = session_features(_session(500), cfg)  # 500 rows at 50 Hz -> 50 steps at 5 Hz
    assert f.shape == (50, 6)
    assert make_windows(f)[0].shape[0] == (50 - 15) // 2 + 1 == 18
    assert ProcessingConfig(window=20, overlap=0.75).stride == 5
    assert len(ProcessingConfig(toy="mouse_0").feature_names) == 12
    with pytest.raises(ValueError, match="overlap"):
        ProcessingConfig(overlap=0.85)
    with pytest.raises(ValueError, match="on_gap"):
        ProcessingConfig(on_gap="skip")


# -- splits --------------------------------------------------------------------------------------------------


def test_splits_by_session_do_not_leak():
    train, hold = holdout_split(23, 0.2, seed=3)
    assert len(hold) == 5 and sorted(train + hold) == list(range(23)) and not set(train) & set(hold)
    folds = kfold_by_session(train, k=5, seed=3)
    assert len(folds) == 5
    vals = [set(v) for _, v in folds]
    assert sorted(len(v) for v in vals) == [3, 3, 4, 4, 4]
    for i, (tr, va) in enumerate(folds):
        assert not set(tr) & set(va) and sorted(tr + va) == sorted(train)
        assert not set(va) & set(hold) and not set(tr) & set(hold)
        for j in range(i):
            assert not vals[i] & vals[j]
    assert set().union(*vals) | set(hold) == set(range(23))
    assert holdout_split(23, 0.2, seed=3) == (train, hold)
    assert kfold_by_session(train, 5, seed=3) == folds
    assert holdout_split(23, 0.2, seed=4) != (train, hold)
    assert kfold_by_session(train, 5, seed=4) != folds
    names = [f"s{i}.csv" for i in range(10)]
    tr, ho = holdout_split(names, 0.2, seed=0)
    assert len(ho) == 2 and set(tr) | set(ho) == set(names)
    with pytest.raises(ValueError, match="k="):
        kfold_by_session(3, k=5)


def test_splits_touch_no_global_rng():
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    holdout_split(10, 0.2, seed=1)
    kfold_by_session(10, 5, seed=1)
    assert np.array_equal(np.random.get_state()[1], before)


# -- scaling -------------------------------------------------------------------------------------------------


def test_scaler_fitted_on_training_sessions_only():
    sessions = [_session(600, 0.5, 0.0), _session(600, 0.6, 1.0), _session(600, 0.55, 2.0),
                _session(600, 0.7, 3.0), _session(600, 1.2, 4.0)]  # hold-out (4) ranges wider
    ds = build_dataset(sessions, train=[0, 1, 2], val=[3], holdout=[4])
    rows = np.concatenate([f for s in sessions[:3] for f in session_features(s)])
    np.testing.assert_array_equal(ds.scaler.min_, rows.min(axis=0))
    np.testing.assert_array_equal(ds.scaler.max_, rows.max(axis=0))
    all_rows = np.concatenate([f for s in sessions for f in session_features(s)])
    assert (all_rows.min(axis=0) < ds.scaler.min_).all()
    Xtr, ytr = ds.train
    Xho, yho = ds.holdout
    assert Xtr.shape == (3 * 23, 10, 6) and ytr.shape == (3 * 23, 2) and Xho.shape == (23, 10, 6)
    assert float(Xtr.abs().max()) <= 1 + 1e-6 and float(ytr.abs().max()) <= 1 + 1e-6
    assert float(Xho.abs().max()) > 1.5 and float(yho.abs().max()) > 1.5  # not clipped
    raw = ds.scaler.inverse_transform(yho.numpy().astype(np.float64), ds.target_names)
    (f,) = session_features(sessions[4])
    np.testing.assert_allclose(raw, make_windows(f)[1], atol=1e-5)
    with pytest.raises(ValueError, match="both train and holdout"):
        build_dataset(sessions, train=[0, 1], holdout=[1])


def test_scaler_round_trip_and_constant_feature():
    data = np.array([[0.0, 5.0, -2.0], [4.0, 5.0, 2.0], [2.0, 5.0, 0.0]])
    s = Scaler(["a", "b", "c"]).fit(data)
    z = s.transform(data)
    np.testing.assert_allclose(z, [[-1, 0, -1], [1, 0, 1], [0, 0, 0]])
    assert s.transform([8.0, 6.0, 0.0]).tolist() == [3.0, 1.0, 0.0]  # outside the range: beyond [-1, 1]
    assert s.transform([[4.0]], columns=["a"]).tolist() == [[1.0]]
    s2 = Scaler.from_dict(json.loads(json.dumps(s.to_dict(), allow_nan=False)))
    np.testing.assert_array_equal(s2.transform(data), z)
    np.testing.assert_allclose(s2.inverse_transform(z), data)
    with pytest.raises(ValueError, match="no feature 'z'"):
        s.transform([[1.0]], columns=["z"])
    assert Scaler().fit(data).transform(data[:, :1], columns=[0]).tolist() == [[-1.0], [1.0], [0.0]]
    with pytest.raises(ValueError, match="not fitted"):
        Scaler().transform(data)


# -- errors and gaps -----------------------------------------------------------------------------------------


def test_too_short_session_names_it(tmp_path):
    log = _write(tmp_path, "short", _session(100))  # 10 steps at 5 Hz < 10 + 5
    with pytest.raises(ValueError, match=r"short\.csv.*100 rows at 50 Hz give 10 steps.*at least 15 steps"):
        session_features(log)
    with pytest.raises(ValueError, match="session 2.*too short"):
        build_dataset([_session(600), _session(600), _session(100)], train=[0, 1], holdout=[2])


def test_gap_in_time_names_the_row(tmp_path):
    t = np.arange(1000) / 50.0
    t[400:] += 1.0  # data row 401 comes 1.02 s after row 400
    log = _write(tmp_path, "gappy", _session(1000, t=t))
    with pytest.raises(ValueError, match=r"gappy\.csv: row 401: gap in time"):
        session_features(log)
    a, b = session_features(log, ProcessingConfig(on_gap="split"))
    assert a.shape[0] == 40 and b.shape[0] == 60
    assert sum(make_windows(f)[0].shape[0] for f in (a, b)) == 13 + 23 == 36
    ds = build_dataset([log], train=[0], config=ProcessingConfig(on_gap="split"))
    assert ds.train[0].shape[0] == 36
    t2 = np.arange(1000) / 50.0
    t2[100:] += 1.0  # first piece: 10 steps, too short: dropped
    (only,) = session_features(_session(1000, t=t2), ProcessingConfig(on_gap="split"))
    assert only.shape[0] == 90
    t3 = np.arange(200) / 50.0
    t3[100:] += 1.0
    with pytest.raises(ValueError, match="longest gap-free piece"):
        session_features(_session(200, t=t3), ProcessingConfig(on_gap="split"))
    t4 = np.arange(200) / 50.0
    t4[50] = t4[49]
    with pytest.raises(ValueError, match="row 51: t = .* does not increase"):
        session_features(_session(200, t=t4))


def test_non_finite_value_names_file_row_column():
    log = _session(600, path=Path("/data/s7.csv"))
    log.columns["cat_0_y"][37] = np.nan
    log.columns["mouse_0_x"][300] = np.inf
    with pytest.raises(ValueError, match=r"/data/s7\.csv: row 38, column 'cat_0_y'.*not finite"):
        session_features(log)
    piece = Track({"t": np.arange(5) / 50.0, "x": np.array([0, 1, np.inf, 3, 4.0])}, 50.0, "p", first_row=101)
    with pytest.raises(ValueError, match="p: row 103, column 'x'"):
        session_features(piece)
    assert as_track(log).name == str(Path("/data/s7.csv")) and "events" not in as_track(log).columns


def test_module_stays_light():
    code = "import sys, catmouse.data.processing; print('torch' in sys.modules, 'pymunk' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]
