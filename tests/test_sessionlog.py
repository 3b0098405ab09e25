"""Session log format (SPEC §6): round trip, crash safety, and the errors for every bad file."""

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest

from catmouse.data.sessionlog import (
    SCHEMA_VERSION,
    TURRET_COLUMNS,
    SessionLogError,
    SessionLogWriter,
    default_units,
    read_session,
    recover,
    session_paths,
    standard_columns,
)

META = {
    "rates": {"physics_hz": 50, "control_hz": 10},
    "room": {"width": 4.0, "height": 3.0,
             "furniture": [{"kind": "box", "x": 1.0, "y": 1.0, "w": 0.5, "h": 0.4}]},
    "seed": 7,
}


def _rows(columns, n, rng):
    rows = []
    for i in range(n):
        row = {}
        for c in columns:
            if c in ("events", "safety"):
                row[c] = ["", "caught", "bump;prohibited_zone", 'odd, "quoted" text'][i % 4]
            elif c.endswith("_engaged") or c == "laser_on":
                row[c] = int(rng.integers(0, 2))
            elif c == "t":
                row[c] = i / 50
            else:
                row[c] = float(rng.normal() * 10.0 ** int(rng.integers(-12, 6)))
        rows.append(row)
    return rows


def _write(path, columns, rows, meta=META):
    with SessionLogWriter(path, columns, meta) as w:
        for r in rows:
            w.write(r)
    return w


def test_standard_columns_order():
    assert standard_columns(["cat_0", "mouse_0"]) == [
        "t",
        "cat_0_x", "cat_0_y", "cat_0_vx", "cat_0_vy",
        "mouse_0_x", "mouse_0_y", "mouse_0_vx", "mouse_0_vy",
        "cat_0_tiredness", "cat_0_interest", "cat_0_engaged",
        "events",
    ]
    cols = standard_columns(["cat_0", "cat_1", "mouse_0"])
    assert cols.count("cat_1_interest") == 1 and "mouse_0_interest" not in cols


@pytest.mark.parametrize("bad", [[], "cat_0", ["cat"], ["cat_0", "cat_0"], [3]])
def test_standard_columns_rejects_bad_agents(bad):
    with pytest.raises(ValueError):
        standard_columns(bad)


def test_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    columns = standard_columns(["cat_0", "cat_1", "mouse_0"]) + list(TURRET_COLUMNS)
    rows = _rows(columns, 203, rng)
    rows[5]["cat_0_x"] = 0.1 + 0.2  # a float whose short repr is long
    rows[6]["cat_0_x"] = np.float64(5e-324)  # subnormal
    rows[7]["cat_0_x"] = np.float32(0.1)  # float32 widens exactly
    _write(tmp_path / "s", columns, rows)
    log = read_session(tmp_path / "s.csv")
    assert log.n_rows == 203
    assert list(log.columns) == columns
    for c in columns:
        expected = [r[c] for r in rows]
        if c in ("events", "safety"):
            assert log.column(c).tolist() == expected
        else:
            got = log.column(c)
            assert got.dtype == np.float64
            assert np.array_equal(got, np.array(expected, dtype=np.float64)), c
    assert log.meta["schema_version"] == SCHEMA_VERSION
    assert log.meta["text_columns"] == ["events", "safety"]
    assert log.meta["units"]["cat_0_vx"] == "m/s" and log.meta["units"]["pan_cmd"] == "deg"
    assert log.meta["room"] == META["room"] and log.meta["seed"] == 7
    assert log.meta["n_rows"] == 203 and log.meta["complete"] is True
    with pytest.raises(KeyError, match="no column 'nope'"):
        log.column("nope")


def test_sequence_rows_and_extra_meta(tmp_path):
    columns = ["t", "cat_0_x", "events"]
    meta = dict(META, turret_calibration={"schema_version": 1, "pose": {"x": 0.0}})
    with SessionLogWriter(tmp_path / "a.csv", columns, meta) as w:
        w.write([0.0, 1.5, ""])
        w.write((0.02, 1.25, "caught"))
    log = read_session(tmp_path / "a")
    assert log.column("cat_0_x").tolist() == [1.5, 1.25]
    assert log.meta["turret_calibration"] == {"schema_version": 1, "pose": {"x": 0.0}}


def test_empty_session_round_trips(tmp_path):
    _write(tmp_path / "e", ["t", "events"], [])
    log = read_session(tmp_path / "e")
    assert log.n_rows == 0 and log.column("t").shape == (0,)


def test_partial_file_while_open_then_atomic_rename(tmp_path):
    csv_path, json_path, partial = session_paths(tmp_path / "s")
    w = SessionLogWriter(tmp_path / "s", ["t", "cat_0_x", "events"], META, flush_every=2)
    w.write([0.0, 1.0, ""])
    w.write([0.02, 1.1, ""])
    assert partial.exists() and not csv_path.exists()
    assert partial.read_text() == "t,cat_0_x,events\n0.0,1.0,\n0.02,1.1,\n"  # flushed every 2 rows
    sidecar = json.loads(json_path.read_text())
    assert sidecar["complete"] is False
    with pytest.raises(SessionLogError, match=r"s\.csv: CSV file is missing; s\.csv\.partial exists"):
        read_session(tmp_path / "s")
    w.close()
    assert csv_path.exists() and not partial.exists()
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".tmp"] == []
    assert read_session(csv_path).n_rows == 2


def test_recover_after_crash_drops_only_the_torn_row(tmp_path):
    columns = ["t", "cat_0_x", "events"]
    w = SessionLogWriter(tmp_path / "c", columns, META, flush_every=1)
    for i in range(5):
        w.write([i / 50, float(i), ""])
    with open(w.partial_path, "a") as f:
        f.write("0.1,5.")  # the crash tears the sixth row mid-number
    # the process dies here: no close()
    log = recover(tmp_path / "c")
    assert log.n_rows == 5 and log.column("cat_0_x").tolist() == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert log.meta["recovered"] == {"dropped_torn_row": True, "n_rows": 5}
    again = read_session(tmp_path / "c")
    assert again.n_rows == 5 and again.meta["complete"] is True
    with pytest.raises(SessionLogError, match="already complete"):
        recover(tmp_path / "c")


def test_recover_keeps_a_clean_partial(tmp_path):
    w = SessionLogWriter(tmp_path / "c", ["t", "events"], META, flush_every=1)
    w.write([0.0, "start"])
    log = recover(tmp_path / "c")
    assert log.column("events").tolist() == ["start"]
    assert log.meta["recovered"]["dropped_torn_row"] is False


def test_a_block_that_raised_leaves_the_log_partial_and_recover_opens_it(tmp_path):
    csv_path, json_path, partial = session_paths(tmp_path / "x")
    with pytest.raises(RuntimeError):
        with SessionLogWriter(tmp_path / "x", ["t", "events"], META) as w:
            w.write([0.0, ""])
            w.write([0.02, "caught"])
            raise RuntimeError("boom")
    assert w.closed and not w.complete
    assert partial.exists() and not csv_path.exists()
    sidecar = json.loads(json_path.read_text())
    assert sidecar["complete"] is False and sidecar["ended_by"] == "RuntimeError" and "n_rows" not in sidecar
    with pytest.raises(SessionLogError, match=r"x\.csv: CSV file is missing; x\.csv\.partial exists"):
        read_session(tmp_path / "x")
    log = recover(tmp_path / "x")  # the rows written before the exception are kept
    assert log.column("events").tolist() == ["", "caught"]
    assert log.meta["n_rows"] == 2 and log.meta["ended_by"] == "RuntimeError"
    assert read_session(tmp_path / "x").n_rows == 2


def test_close_after_an_exception_outside_write_finalises(tmp_path):
    """An explicit close() (the turret runtime's, after a backend error) finalises: every row is whole."""
    w = SessionLogWriter(tmp_path / "y", ["t", "events"], META, flush_every=1)
    w.write([0.0, ""])
    w.meta["ended_by"] = "BackendError"
    w.close()
    assert w.complete
    log = read_session(tmp_path / "y")
    assert log.n_rows == 1 and log.meta["ended_by"] == "BackendError"


class _InterruptedLines(list):
    """csv.writer's target that takes the line, then raises as if SIGINT arrived right after it."""

    def write(self, line):
        self.append(line)
        raise KeyboardInterrupt


def test_a_write_interrupted_after_its_row_is_never_finalised(tmp_path):
    """A KeyboardInterrupt inside write() (between the row and its count) leaves the log partial,
    even when the caller then calls close(): a complete log always holds exactly n_rows rows."""
    w = SessionLogWriter(tmp_path / "k", ["t", "cat_0_x", "events"], META, flush_every=1)
    w.write([0.0, 1.0, ""])
    lines = _InterruptedLines()
    w._pending, w._csv = lines, csv.writer(lines, lineterminator="\n")
    with pytest.raises(KeyboardInterrupt):
        w.write([0.02, 2.0, "caught"])
    assert w.n_rows == 1  # the row went out, its count did not
    w.close()
    assert not w.complete and not session_paths(tmp_path / "k")[0].exists()
    log = recover(tmp_path / "k")
    assert log.column("cat_0_x").tolist() == [1.0, 2.0] and log.meta["n_rows"] == 2


def _write_under_file_size_limit(path, limit, n_rows):
    """In a subprocess limited to `limit`-byte files (SIGXFSZ ignored, so writes fail with EFBIG),
    write `n_rows` rows with SessionLogWriter inside a with block; returns the process."""
    import resource
    import signal
    import subprocess
    import sys

    def limit_files():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    code = (
        "import sys\n"
        "from catmouse.data.sessionlog import SessionLogWriter\n"
        f"meta = {META!r}\n"
        "with SessionLogWriter(sys.argv[1], ['t', 'cat_0_x', 'events'], meta, flush_every=100) as w:\n"
        "    for i in range(int(sys.argv[2])):\n"
        "        w.write([i / 50, 1.0 + i / 3, 'caught' if i % 7 == 0 else ''])\n"
    )
    root = Path(__file__).resolve().parents[1]
    return subprocess.run([sys.executable, "-c", code, str(path), str(n_rows)], cwd=root, capture_output=True,
                          text=True, preexec_fn=limit_files, timeout=60)


def test_a_full_disk_leaves_a_partial_log_that_recover_opens(tmp_path):
    proc = _write_under_file_size_limit(tmp_path / "f", 20_000, 5_000)
    assert proc.returncode == 1
    assert f"OSError: [Errno 27] File too large; the session log is left partial, recover() opens the rows " \
           f"written: '{tmp_path / 'f.csv.partial'}'" in proc.stderr
    csv_path, json_path, partial = session_paths(tmp_path / "f")
    assert partial.stat().st_size == 20_000 and not csv_path.exists()
    sidecar = json.loads(json_path.read_text())
    assert sidecar["complete"] is False and sidecar["ended_by"] == "OSError"
    assert sidecar["write_error"] == "[Errno 27] File too large"
    log = recover(tmp_path / "f")
    text = (tmp_path / "f.csv").read_text()
    assert text.endswith("\n") and log.n_rows == text.count("\n") - 1 > 100
    assert log.meta["recovered"] == {"dropped_torn_row": True, "n_rows": log.n_rows}
    assert log.column("cat_0_x").tolist() == [1.0 + i / 3 for i in range(log.n_rows)]


def test_recover_reopens_a_log_finalised_over_a_truncated_file(tmp_path):
    """A log an older writer marked complete after a failed write (its file torn, n_rows too big)."""
    _write(tmp_path / "o", ["t", "events"], [{"t": i / 50, "events": ""} for i in range(4)])
    csv_path, json_path, _ = session_paths(tmp_path / "o")
    csv_path.write_text(csv_path.read_text()[:-3])  # row 4 torn
    with pytest.raises(SessionLogError, match=r"o\.csv: row 4 is truncated .*recover\(\) keeps the "
                       r"rows before it"):
        read_session(tmp_path / "o")
    log = recover(tmp_path / "o")
    assert log.n_rows == 3
    assert log.meta["recovered"] == {"dropped_torn_row": True, "n_rows": 3, "claimed_n_rows": 4}
    assert read_session(tmp_path / "o").n_rows == 3


def test_refuses_to_overwrite(tmp_path):
    _write(tmp_path / "o", ["t", "events"], [])
    with pytest.raises(FileExistsError, match="o.csv already exists"):
        SessionLogWriter(tmp_path / "o", ["t", "events"], META)
    w = SessionLogWriter(tmp_path / "o", ["t", "events"], META, overwrite=True)
    w.close()


# ---- writer-side errors ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "meta, match",
    [
        ({"room": META["room"], "seed": 0}, "missing the required key 'rates'"),
        (dict(META, rates={"physics_hz": 0, "control_hz": 10}), r"rates\.physics_hz must be a positive "
         r"number, got 0"),
        (dict(META, room={"width": 4.0, "height": -1, "furniture": []}), r"room\.height .* got -1"),
        (dict(META, room={"width": 4.0, "height": 3.0}), r"room\.furniture must be a list"),
        (dict(META, seed="7"), "seed must be an integer or null, got '7'"),
        (dict(META, text_columns=["nope"]), "text column 'nope' is not one of the columns"),
        (dict(META, n_rows=3), "'n_rows' is set by the writer"),
    ],
)
def test_writer_rejects_bad_meta(tmp_path, meta, match):
    with pytest.raises(SessionLogError, match=match):
        SessionLogWriter(tmp_path / "m", ["t", "events"], meta)
    assert not (tmp_path / "m.csv.partial").exists()


@pytest.mark.parametrize(
    "row, match",
    [
        ({"t": 0.0}, "row 1 is missing column 'cat_0_x'"),
        ({"t": 0.0, "cat_0_x": 1.0, "events": "", "zzz": 1}, "row 1 has unknown column 'zzz'"),
        ([0.0, 1.0], "row 1 has 2 values, expected 3 columns"),
        ([0.0, float("nan"), ""], "row 1, column 'cat_0_x': nan is not finite"),
        ([0.0, float("inf"), ""], "row 1, column 'cat_0_x': inf is not finite"),
        ([0.0, "abc", ""], "row 1, column 'cat_0_x': 'abc' is not a number"),
        ([0.0, 1.0, 5], "row 1, column 'events': text value 5 is not a str"),
        ([0.0, 1.0, "a\nb"], "row 1, column 'events': text contains a line break"),
    ],
)
def test_writer_rejects_bad_rows(tmp_path, row, match):
    w = SessionLogWriter(tmp_path / "r", ["t", "cat_0_x", "events"], META)
    with pytest.raises(SessionLogError, match=match) as e:
        w.write(row)
    assert "r.csv" in str(e.value)
    w.close()


# ---- reader-side errors: each names the file, the row and the column -------------------------


@pytest.fixture
def good_log(tmp_path):
    rows = [{"t": i / 50, "cat_0_x": 1.0 + i, "cat_0_y": 2.0, "events": ""} for i in range(4)]
    _write(tmp_path / "g", ["t", "cat_0_x", "cat_0_y", "events"], rows)
    return session_paths(tmp_path / "g")


def _edit_sidecar(json_path, **changes):
    meta = json.loads(json_path.read_text())
    meta.update(changes)
    json_path.write_text(json.dumps(meta))


def test_missing_sidecar(good_log):
    csv_path, json_path, _ = good_log
    os.remove(json_path)
    with pytest.raises(SessionLogError, match=r"g\.csv: sidecar g\.json is missing"):
        read_session(csv_path)


def test_unparseable_sidecar(good_log):
    csv_path, json_path, _ = good_log
    json_path.write_text("{not json")
    with pytest.raises(SessionLogError, match=r"g\.json: sidecar is not valid JSON"):
        read_session(csv_path)


def test_wrong_schema_version(good_log):
    csv_path, json_path, _ = good_log
    _edit_sidecar(json_path, schema_version=SCHEMA_VERSION + 1)
    with pytest.raises(SessionLogError, match=rf"g\.json: schema_version is {SCHEMA_VERSION + 1}, this "
                       rf"reader expects {SCHEMA_VERSION}"):
        read_session(csv_path)


def test_missing_required_meta_key(good_log):
    csv_path, json_path, _ = good_log
    meta = json.loads(json_path.read_text())
    del meta["room"]
    json_path.write_text(json.dumps(meta))
    with pytest.raises(SessionLogError, match=r"g\.json: sidecar is missing the required key 'room'"):
        read_session(csv_path)


def test_missing_column_in_csv(good_log):
    csv_path, _, _ = good_log
    lines = csv_path.read_text().splitlines()
    csv_path.write_text("\n".join(",".join(l.split(",")[:1] + l.split(",")[2:]) for l in lines) + "\n")
    with pytest.raises(SessionLogError, match=r"g\.csv: header is missing column 'cat_0_x' listed "
                       r"in the sidecar"):
        read_session(csv_path)


def test_missing_value_in_a_row(good_log):
    csv_path, _, _ = good_log
    lines = csv_path.read_text().splitlines()
    lines[3] = ",".join(lines[3].split(",")[:2])  # data row 3 loses cat_0_y and events
    csv_path.write_text("\n".join(lines) + "\n")
    with pytest.raises(SessionLogError, match=r"g\.csv: row 3 has 2 values, expected 4 \(first missing "
                       r"column 'cat_0_y'\)"):
        read_session(csv_path)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "NaN"])
def test_non_finite_value(good_log, value):
    csv_path, _, _ = good_log
    lines = csv_path.read_text().splitlines()
    parts = lines[2].split(",")
    parts[2] = value
    lines[2] = ",".join(parts)
    csv_path.write_text("\n".join(lines) + "\n")
    with pytest.raises(SessionLogError, match=rf"g\.csv: row 2, column 'cat_0_y': '{value}' is not finite"):
        read_session(csv_path)


def test_not_a_number(good_log):
    csv_path, _, _ = good_log
    text = csv_path.read_text().replace("3.0,2.0", "3.0,two", 1)
    csv_path.write_text(text)
    with pytest.raises(SessionLogError, match=r"row 3, column 'cat_0_y': 'two' is not a number"):
        read_session(csv_path)


def test_truncated_last_line(good_log):
    csv_path, _, _ = good_log
    text = csv_path.read_text()
    csv_path.write_text(text[:-4])  # the crash cut row 4 mid-value
    with pytest.raises(SessionLogError, match=r"g\.csv: row 4 is truncated"):
        read_session(csv_path)


def test_truncated_at_a_line_boundary(good_log):
    csv_path, _, _ = good_log
    lines = csv_path.read_text().splitlines(keepends=True)
    csv_path.write_text("".join(lines[:-1]))  # row 4 gone entirely
    with pytest.raises(SessionLogError, match=r"has 3 data rows but the sidecar says n_rows=4 \(row 4 "
                       r"onwards is missing"):
        read_session(csv_path)


def test_incomplete_sidecar_is_an_error(good_log):
    csv_path, json_path, _ = good_log
    _edit_sidecar(json_path, complete=False)
    with pytest.raises(SessionLogError, match="incomplete.*recover"):
        read_session(csv_path)


def test_recover_still_rejects_defects_in_the_middle(tmp_path):
    w = SessionLogWriter(tmp_path / "d", ["t", "cat_0_x", "events"], META, flush_every=1)
    w.write([0.0, 1.0, ""])
    with open(w.partial_path, "a") as f:
        f.write("0.02,nan,\n0.04,1.0,\n")
    with pytest.raises(SessionLogError, match=r"d\.csv\.partial: row 2, column 'cat_0_x': 'nan' "
                       r"is not finite"):
        recover(tmp_path / "d")


def test_default_units():
    assert default_units(["t", "cat_0_x", "mouse_0_vy", "cat_0_engaged", "weird"]) == {
        "t": "s",
        "cat_0_x": "m",
        "mouse_0_vy": "m/s",
        "cat_0_engaged": "bool (0/1)",
        "weird": "unknown",
    }
