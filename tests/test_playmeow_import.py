"""PlayMeow CSV import (catmouse.data.playmeow, python -m catmouse.data import-playmeow)."""

import json
import math
import os
import re
import resource
import signal
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from catmouse.behaviours import ReplayCat, ScriptedDriver, StillToy
from catmouse.core.config import RoomConfig
from catmouse.data import read_session
from catmouse.data.__main__ import main
from catmouse.data.playmeow import PLAYMEOW_COLUMNS, PlayMeowImportError, import_playmeow, infer_units
from catmouse.data.sessionlog import SessionLogError
from catmouse.env import parallel_env
from catmouse.record import replay_reset

BOUNDS_CM = (-166.0, 45.0, 33.0, 236.0)  # Recorder.cs's default play area, in centimetres here
CAT_V = 12.0  # cm/s along +X
LASER_V = 20.0  # cm/s along +Z


def playmeow_rows(n=60, scale=100.0, bounds=BOUNDS_CM, t0=3.0, gap_after=None, seed=0):
    """Rows as PlayMeow's recorder writes them: ~10 Hz with jitter, the cat moving along +X and the
    laser along +Z at constant speeds (so linear interpolation is exact), heights on Unity's Y."""
    rng = np.random.default_rng(seed)
    t = t0 + np.cumsum(0.1 + rng.uniform(0.0, 0.02, n))
    if gap_after is not None:
        t[gap_after:] += 3.0
    rows = []
    for k, tk in enumerate(t):
        s = tk - t0
        cx, cz = -150.0 * scale / 100 + CAT_V * scale / 100 * s, 120.0 * scale / 100
        # the laser sweeps x across both halves of the area (so both x bounds show) and climbs along z
        lx, lz = (-60.0 + 80.0 * math.sin(s)) * scale / 100, 50.0 * scale / 100 + LASER_V * scale / 100 * s
        dx = min(abs(lx - bounds[0]), abs(lx - bounds[1]))
        dz = min(abs(lz - bounds[2]), abs(lz - bounds[3]))
        engaged = 1 if 1.0 <= s < 2.0 else 0
        rows.append([tk, cx, 10.0 * scale / 100, cz, lx, 0.5 * scale / 100, lz, engaged, 0.0, dx, dz])
    return rows


def write_csv(path, rows, header=PLAYMEOW_COLUMNS):
    (path.parent / "out").mkdir(exist_ok=True)  # where the tests write the session logs
    with open(path, "w") as f:
        f.write(",".join(header) + "\n")
        for r in rows:
            f.write(",".join(repr(float(v)) if isinstance(v, float) else str(v) for v in r) + "\n")
    return path


def test_import_round_trips_axes_units_room_and_motion(tmp_path):
    rows = playmeow_rows()
    src = write_csv(tmp_path / "rec.csv", rows)
    with pytest.raises(FileExistsError, match="would replace the file it is imported from"):
        import_playmeow(src, tmp_path)
    (out,) = import_playmeow(src, tmp_path / "out")
    assert out == tmp_path / "out" / "rec.csv"
    log = read_session(out)
    s = log.meta["source"]
    assert s["units"] == "cm" and s["bounds_from"] == "distance_to_boundary columns"
    assert s["bounds"] == pytest.approx(BOUNDS_CM, abs=1e-9)
    assert (log.meta["room"]["width"] == pytest.approx(2.11)
            and log.meta["room"]["height"] == pytest.approx(2.03))
    assert log.meta["rates"] == {"physics_hz": 50.0, "control_hz": 10.0}
    t = log.column("t")
    span = rows[-1][0] - rows[0][0]
    assert len(t) == math.floor(span * 50 + 1e-9) + 1
    np.testing.assert_allclose(np.diff(t), 0.02, atol=1e-12)
    # Unity X -> room x, Unity Z -> room y, both from the play area's least corner, in metres
    s0 = rows[0][0] - 3.0  # the log's t = 0 is the first row's timestamp
    np.testing.assert_allclose(log.column("cat_0_x"), (-150.0 + CAT_V * (t + s0) - BOUNDS_CM[0]) / 100,
                               atol=1e-9)
    np.testing.assert_allclose(log.column("cat_0_y"), (120.0 - BOUNDS_CM[2]) / 100, atol=1e-9)
    assert s["bounds_seen"] == [True] * 4
    assert s["outside_room_rows"] == 0
    np.testing.assert_allclose(log.column("mouse_0_y"), (50.0 + LASER_V * (t + s0) - BOUNDS_CM[2]) / 100,
                               atol=1e-9)
    np.testing.assert_allclose(log.column("cat_0_vx"), CAT_V / 100, atol=1e-6)
    np.testing.assert_allclose(log.column("mouse_0_vy"), LASER_V / 100, atol=1e-6)
    np.testing.assert_allclose(log.column("cat_0_vy"), 0.0, atol=1e-9)
    np.testing.assert_allclose(log.column("cat_0_height"), 0.10, atol=1e-12)
    np.testing.assert_allclose(log.column("mouse_0_height"), 0.005, atol=1e-12)
    # the engagement indicator is held from the last recorded row
    eng = log.column("cat_0_engaged")
    rec_t = np.array([r[0] for r in rows]) - rows[0][0]
    rec_e = np.array([r[7] for r in rows])
    for g, e in zip(t, eng):
        assert e == rec_e[np.searchsorted(rec_t, g + 1e-9, side="right") - 1]
    assert eng.max() == 1.0 and eng.min() == 0.0


def test_units_and_room_from_options_and_from_metres(tmp_path):
    rows = playmeow_rows(scale=1.0, bounds=tuple(b / 100 for b in BOUNDS_CM))
    src = write_csv(tmp_path / "m.csv", rows)
    assert infer_units({c: np.array([r[i] for r in rows]) for i, c in enumerate(PLAYMEOW_COLUMNS)}) == "m"
    (out,) = import_playmeow(src, tmp_path / "out")
    assert read_session(out).meta["source"]["units"] == "m"
    assert read_session(out).meta["room"]["width"] == pytest.approx(2.11)
    (out,) = import_playmeow(src, tmp_path / "out", units="m", bounds=(-2.0, 1.0, 0.0, 2.5), overwrite=True)
    log = read_session(out)
    assert log.meta["source"]["bounds_from"] == "option" and log.meta["source"]["units_from"] == "option"
    assert (log.meta["room"]["width"] == pytest.approx(3.0)
            and log.meta["room"]["height"] == pytest.approx(2.5))
    assert log.column("cat_0_x")[0] == pytest.approx(rows[0][1] + 2.0)
    assert log.meta["source"]["bounds_seen"] == [True] * 4


def test_inconsistent_boundary_columns_fall_back_to_the_positions_box(tmp_path):
    rows = playmeow_rows()
    for r in rows[::7]:
        r[9] += 25.0
    rows[0][3], rows[-1][1] = 230.0, 40.0  # a cat that went further: a box of 1.9 m x 1.8 m
    (out,) = import_playmeow(write_csv(tmp_path / "odd.csv", rows), tmp_path / "out", bounds=None)
    s = read_session(out).meta["source"]
    assert s["bounds_from"].startswith("bounding box")
    xs = [r[1] for r in rows] + [r[4] for r in rows]
    assert s["bounds"][0] == min(xs) and s["bounds"][1] == max(xs)


def test_a_bound_the_dot_never_came_near_is_the_tightest_the_rows_allow_and_flagged(tmp_path):
    rows = playmeow_rows()
    for k, r in enumerate(rows):  # the dot moves in x from -40 to 0: always nearer the max x bound (45)
        r[4] = -40.0 + 40.0 * k / len(rows)
        r[9] = 45.0 - r[4]
    (out,) = import_playmeow(write_csv(tmp_path / "half.csv", rows), tmp_path / "out")
    s = read_session(out).meta["source"]
    assert s["bounds_seen"] == [False, True, True, True]
    # any minX <= -125 fits the rows; the import takes -125
    assert s["bounds"][:2] == pytest.approx([-125.0, 45.0], abs=1e-9)
    outside = sum(r[1] < -125.0 for r in rows)  # the cat starts at x = -150 .. and is outside it at first
    assert outside > 0 and s["outside_room_rows"] == outside


def test_a_given_rate_replaces_the_timestamps(tmp_path):
    (out,) = import_playmeow(write_csv(tmp_path / "r.csv", playmeow_rows(n=31)),
                             tmp_path / "out", rate_hz=10.0)
    log = read_session(out)
    assert (log.meta["source"]["rate_from"] == "option"
            and log.meta["source"]["rate_hz"] == pytest.approx(10.0))
    assert log.column("t")[-1] == pytest.approx(3.0)


def test_missing_column_is_named(tmp_path):
    header = [c for c in PLAYMEOW_COLUMNS if c != "laser_z"]
    rows = [r[:6] + r[7:] for r in playmeow_rows()]
    with pytest.raises(PlayMeowImportError, match="missing column 'laser_z'"):
        import_playmeow(write_csv(tmp_path / "bad.csv", rows, header), tmp_path / "out")
    assert not list(tmp_path.glob("bad.json"))


@pytest.mark.parametrize("value, what", [("nan", "is not finite"), ("abc", "is not a number"),
                                         ("inf", "is not finite")])
def test_bad_values_name_file_row_and_column(tmp_path, value, what):
    rows = playmeow_rows()
    rows[4][3] = value
    src = write_csv(tmp_path / "bad.csv", rows)
    with pytest.raises(PlayMeowImportError, match=rf"bad.csv: row 5, column 'cat_z': '{value}' {what}"):
        import_playmeow(src, tmp_path / "out")
    assert not (tmp_path / "bad.json").exists()


def test_time_going_backwards_names_the_row(tmp_path):
    rows = playmeow_rows()
    rows[9][0] = rows[8][0]
    with pytest.raises(PlayMeowImportError, match="row 10, column 'timestamp'"):
        import_playmeow(write_csv(tmp_path / "back.csv", rows), tmp_path / "out")


def test_a_gap_is_an_error_naming_the_rows_or_splits_the_session(tmp_path):
    src = write_csv(tmp_path / "gap.csv", playmeow_rows(n=60, gap_after=25))
    with pytest.raises(PlayMeowImportError, match="rows 25 and 26 are 3.1"):
        import_playmeow(src, tmp_path / "out")
    assert not (tmp_path / "gap.json").exists()
    parts = import_playmeow(src, tmp_path / "out", split_gaps=True)
    assert [p.name for p in parts] == ["gap_part1.csv", "gap_part2.csv"]
    a, b = (read_session(p) for p in parts)
    assert a.meta["source"]["rows"] == [1, 25] and b.meta["source"]["rows"] == [26, 60]
    # each part starts at its own t = 0, where the cat is where the recording had it
    assert b.column("t")[0] == 0.0
    rows = playmeow_rows(n=60, gap_after=25)
    min_x = b.meta["source"]["bounds"][0]
    assert b.column("cat_0_x")[0] == pytest.approx((rows[25][1] - min_x) / 100, abs=1e-12)
    assert import_playmeow(src, tmp_path / "out", max_gap=5.0, overwrite=True)[0].name == "gap.csv"


def test_command_line_writes_sessions_and_reports_errors(tmp_path, capsys):
    src = write_csv(tmp_path / "cli.csv", playmeow_rows())
    out = tmp_path / "sessions"
    assert main(["import-playmeow", str(src), "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out / "cli.csv")
    assert main(["import-playmeow", str(src), "--out", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err
    bad = write_csv(tmp_path / "short.csv", playmeow_rows()[:1])
    assert main(["import-playmeow", str(bad), "--out", str(out)]) == 2
    assert "short.csv: 1 data row(s)" in capsys.readouterr().err


def test_replay_cat_follows_an_imported_session(tmp_path):
    (out,) = import_playmeow(write_csv(tmp_path / "rec.csv", playmeow_rows(n=60)), tmp_path / "out")
    log = read_session(out)
    room = log.meta["room"]
    env = parallel_env(action_mode="continuous", layout="empty",
                       room=RoomConfig(width=room["width"], height=room["height"]),
                       catch_distance=0.01, max_cycles=50)
    d = ScriptedDriver(env, {"cat_0": ReplayCat(env.config, "cat_0", log=log),
                             "mouse_0": StillToy(env.config)})
    d.reset(**replay_reset(log))
    xs, ys = log.column("cat_0_x"), log.column("cat_0_y")
    worst, k = 0.0, 0
    while env.agents:
        d.step()
        k += 1
        r = k * env.config.substeps
        worst = max(worst, math.hypot(env.world.x[0] - xs[r], env.world.y[0] - ys[r]))
    assert k == 50
    assert worst < 0.01  # the cat starts at rest, the recorded one at 0.12 m/s


# ---- malformed files: each error names the file and what is wrong, before anything big is made ----


def _refused(src, out, match, **options):
    """import_playmeow(src) raises PlayMeowImportError matching `match`, allocating under 20 MB, writing
    nothing."""
    tracemalloc.start()
    try:
        with pytest.raises(PlayMeowImportError, match=match) as e:
            import_playmeow(src, out, **options)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6, f"{peak / 1e6:.1f} MB allocated"
    assert list(out.iterdir()) == []
    assert "np.float64" not in str(e.value)
    return str(e.value)


def test_a_field_over_the_limit_is_refused_naming_the_file_line_and_column(tmp_path):
    rows = playmeow_rows()
    rows[3][2] = "1" * 200_000  # past the csv module's own limit (131,072), which would raise _csv.Error
    src = write_csv(tmp_path / "long.csv", rows)
    _refused(src, tmp_path / "out", rf"^{re.escape(str(src))}: line 5: a field of more than "
                                    rf"131,072 characters, more than the 1,000 a field may have$")
    rows[3][2] = "1" * 2_000
    write_csv(src, rows)
    _refused(src, tmp_path / "out", r"long\.csv: line 5, column 'cat_y': 2,000 characters, more "
             r"than the 1,000")
    assert main(["import-playmeow", str(src), "--out", str(tmp_path / "out")]) == 2


def test_timestamps_a_billion_seconds_apart_are_refused_before_resampling(tmp_path, capsys):
    rows = playmeow_rows(n=2)
    rows[0][0], rows[1][0] = 0.0, 1e9  # resampled at 50 Hz: 5e10 rows, 373 GiB a column set
    src = write_csv(tmp_path / "far.csv", rows)
    msg = _refused(src, tmp_path / "out", r"far\.csv: rows 1-2 span 1e\+09 s, 50,000,000,001 rows at "
                                          r"physics_hz=50: more than 200 \(at most 100 per recorded row")
    assert "check the timestamps" in msg
    assert main(["import-playmeow", str(src), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == f"error: {msg}\n"


def test_the_resampled_length_is_bounded_in_all_and_per_recorded_row(tmp_path):
    # ~3.3 s: 3.3 * 1000 + 1 rows, more than 31 * 100
    src = write_csv(tmp_path / "r.csv", playmeow_rows(n=31))
    _refused(src, tmp_path / "out", r"r\.csv: rows 1-31 span 3\.3\d* s, 3,3\d\d rows at "
                                    r"physics_hz=1000: more than 3,100", physics_hz=1000.0)
    _refused(src, tmp_path / "out", r"r\.csv: rows 1-31 span 3e\+06 s, 150,000,001 rows at "
                                    r"physics_hz=50: more than 3,100", rate_hz=1e-5)


@pytest.mark.parametrize("option, value, match", [
    ("physics_hz", 1e9, r"physics_hz=1000000000\.0: must be 10-1000 Hz \(the env's range\)"),
    ("physics_hz", np.float64(5.0), r"physics_hz=5\.0: must be 10-1000 Hz"),
    ("control_hz", 1e3, r"control_hz=1000\.0: must be 0\.5-100 Hz"),
    ("rate_hz", -1.0, r"rate_hz=-1\.0: must be a positive number"),
    ("max_gap", float("nan"), r"max_gap=nan: must be a positive number"),
])
def test_rates_out_of_range_are_refused_naming_the_file_and_the_option(tmp_path, option, value, match):
    src = write_csv(tmp_path / "hz.csv", playmeow_rows())
    _refused(src, tmp_path / "out", rf"^{re.escape(str(src))}: {match}", **{option: value})


def test_physics_hz_out_of_range_is_a_usage_error_on_the_command_line(tmp_path, capsys):
    src = write_csv(tmp_path / "hz.csv", playmeow_rows())
    with pytest.raises(SystemExit) as e:
        main(["import-playmeow", str(src), "--out", str(tmp_path / "out"), "--physics-hz", "1e9"])
    assert e.value.code == 2
    assert "argument --physics-hz: '1e9': must be 10-1000 Hz (the env's range)" in capsys.readouterr().err
    assert list((tmp_path / "out").iterdir()) == []


def test_out_an_existing_file_is_a_clear_error(tmp_path, capsys):
    src = write_csv(tmp_path / "rec.csv", playmeow_rows())
    not_a_folder = tmp_path / "notes.txt"
    not_a_folder.write_text("x")
    assert main(["import-playmeow", str(src), "--out", str(not_a_folder)]) == 2
    assert capsys.readouterr().err == f"error: {not_a_folder}: --out is a file, not a folder\n"
    with pytest.raises(PlayMeowImportError, match=rf"^{re.escape(str(not_a_folder))}: not a folder "
                                                  rf"\(the session logs of rec\.csv go in a folder\)$"):
        import_playmeow(src, not_a_folder)
    assert not_a_folder.read_text() == "x"


def test_utf16_input_is_refused_naming_the_file_and_the_encoding(tmp_path, capsys):
    text = write_csv(tmp_path / "u8.csv", playmeow_rows()).read_text()
    src = tmp_path / "u16.csv"
    src.write_text(text, encoding="utf-16")  # what Excel's "Unicode text" export writes
    msg = _refused(src, tmp_path / "out", rf"^{re.escape(str(src))}: not UTF-8 text: it is "
                                          r"UTF-16 \(it starts with a UTF-16 byte-order mark\); "
                                          r"PlayMeow writes UTF-8")
    assert main(["import-playmeow", str(src), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == f"error: {msg}\n"
    src.write_bytes(text.encode("utf-8").replace(b"timestamp", b"t\xe9mestamp"))  # Latin-1, no BOM
    _refused(src, tmp_path / "out", r"u16\.csv: not UTF-8 text: byte 1 \(b'\\xe9'\) is not UTF-8: invalid "
                                    r"continuation byte")


def test_a_duplicated_column_is_refused(tmp_path):
    header = list(PLAYMEOW_COLUMNS) + ["cat_x"]
    src = write_csv(tmp_path / "dup.csv", [r + [0.0] for r in playmeow_rows()], header)
    _refused(src, tmp_path / "out", rf"^{re.escape(str(src))}: column 'cat_x' appears twice in the header "
                                    r"\(fields 2 and 12\)$")


def test_time_going_backwards_prints_the_numbers_as_the_file_has_them(tmp_path):
    rows = playmeow_rows()
    rows[9][0] = 5.0
    rows[8][0] = 7.25
    src = write_csv(tmp_path / "back.csv", rows)
    _refused(src, tmp_path / "out", r"back\.csv: row 10, column 'timestamp': 5\.0 does not come after "
             r"row 9's 7\.25$")


# ---- interrupted or failing imports leave a partial log that recover opens ----------------------

ROOT = Path(__file__).resolve().parents[1]


def _cli(args, *, preexec_fn=None, code="from catmouse.data.__main__ import main; "
         "sys.exit(main(sys.argv[1:]))"):
    return subprocess.run([sys.executable, "-c", "import sys\n" + code, *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, preexec_fn=preexec_fn,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))


def _assert_a_prefix_of(log, full):
    for c in full.columns:
        assert np.array_equal(log.column(c), full.column(c)[:log.n_rows]), c


_SIGINT_AT_ROW = """
import os, signal
from catmouse.data import sessionlog
from catmouse.data.__main__ import main
signal.signal(signal.SIGINT, signal.default_int_handler)  # also when started with SIGINT ignored
write = sessionlog.SessionLogWriter.write
def write_then_sigint(self, row):
    if self.n_rows == 15_000:
        os.kill(os.getpid(), signal.SIGINT)  # a real SIGINT, delivered while the import writes
    write(self, row)
sessionlog.SessionLogWriter.write = write_then_sigint
sys.exit(main(sys.argv[1:]))
"""


def test_sigint_mid_import_leaves_a_partial_log_that_recover_opens(tmp_path):
    src = write_csv(tmp_path / "big.csv", playmeow_rows(n=3_500))  # ~17,900 rows at 50 Hz
    proc = _cli(["import-playmeow", src, "--out", tmp_path / "out"], code=_SIGINT_AT_ROW)
    partial = tmp_path / "out" / "big.csv.partial"
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr == (f"error: {src}: interrupted; left partial: {partial} (python -m "
                           f"catmouse.data recover opens it)\n")
    assert not (tmp_path / "out" / "big.csv").exists()
    sidecar = json.loads((tmp_path / "out" / "big.json").read_text())
    assert sidecar["complete"] is False and sidecar["ended_by"] == "KeyboardInterrupt"
    with pytest.raises(SessionLogError, match="big.csv.partial exists: the writer did not "
                       "close, call recover"):
        read_session(tmp_path / "out" / "big")
    proc = _cli(["recover", partial])
    assert proc.returncode == 0, proc.stderr
    log = read_session(tmp_path / "out" / "big")
    assert proc.stdout == f"{tmp_path / 'out' / 'big.csv'}: {log.n_rows} rows\n"
    # the rows passed to write() before the signal, all whole: those the import writes without one
    assert log.n_rows in (15_000, 15_001) and log.meta["n_rows"] == log.n_rows
    (tmp_path / "clean").mkdir()
    (full,) = import_playmeow(src, tmp_path / "clean")
    _assert_a_prefix_of(log, read_session(full))


def test_a_file_size_limit_mid_import_leaves_a_partial_log_that_recover_opens(tmp_path):
    def limit_files():  # writes past 200 kB fail with EFBIG (SIGXFSZ ignored, or it would kill the process)
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))

    src = write_csv(tmp_path / "big.csv", playmeow_rows(n=3_500))  # the session log: ~4 MB
    proc = _cli(["import-playmeow", src, "--out", tmp_path / "out"], preexec_fn=limit_files)
    partial = tmp_path / "out" / "big.csv.partial"
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr == (f"error: {partial}: File too large; the session log is left partial, "
                           f"recover() opens the rows written\n")
    assert partial.stat().st_size == 200_000 and not (tmp_path / "out" / "big.csv").exists()
    sidecar = json.loads((tmp_path / "out" / "big.json").read_text())
    assert sidecar["complete"] is False and sidecar["write_error"] == "[Errno 27] File too large"
    proc = _cli(["recover", tmp_path / "out" / "big"])
    assert proc.returncode == 0, proc.stderr
    log = read_session(tmp_path / "out" / "big")
    assert proc.stdout == f"{tmp_path / 'out' / 'big.csv'}: {log.n_rows} rows, dropped a torn last row\n"
    text = (tmp_path / "out" / "big.csv").read_text()
    assert log.n_rows == text.count("\n") - 1 and log.n_rows > 500
    assert log.meta["recovered"] == {"dropped_torn_row": True, "n_rows": log.n_rows}
    (tmp_path / "clean").mkdir()
    (full,) = import_playmeow(src, tmp_path / "clean")
    _assert_a_prefix_of(log, read_session(full))
