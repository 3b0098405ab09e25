"""Import of PlayMeow's own recordings (its Unity ``Recorder.cs`` CSV) as session logs.

PlayMeow's CSV has one row per recorded frame with the columns of :data:`PLAYMEOW_COLUMNS`:
``timestamp`` (seconds since the recording started), the cat's and the laser dot's positions
``cat_x, cat_y, cat_z, laser_x, laser_y, laser_z`` in Unity's frame, ``engagement_indicator``
(0/1), ``time_since_engagement`` (s) and the dot's distances to the play area's nearer x and z
bounds, ``distance_to_boundary_x`` and ``distance_to_boundary_z``. Unity's floor plane is X–Z and
its Y axis points up; Unity's unit is the metre. PlayMeow's recorder samples every 0.1 s of game
time by default (the paper's tracker ran at 50 Hz); the rows come when a frame ends, so the
steps jitter.

:func:`import_playmeow` turns such a file into a :mod:`catmouse.data.sessionlog` session (the
format the simulator and the turret write, which :class:`catmouse.behaviours.ReplayCat` replays):

* **Axes.** Room ``x`` = Unity ``X − minX``, room ``y`` = Unity ``Z − minZ``: the origin at the
  play area's corner of least X and Z, seen from above (Unity's Y) with X to the right and Z up.
  Unity's ``Y`` (height above the floor) goes into ``cat_0_height`` and ``mouse_0_height``. The cat
  is ``cat_0``, the laser dot ``mouse_0`` (the toy agent of the PlayMeow tasks).
* **Units** (``units``): ``"m"``, ``"cm"`` or ``"mm"``, or ``"auto"``: metres unless the positions
  span more than 50 units (then centimetres) or more than 5,000 (then millimetres); a cat's room
  is 1–50 m across, so the span tells them apart.
* **Room** (``bounds``): the play area ``(minX, maxX, minZ, maxZ)`` in the file's units, or
  ``None``: recovered from the boundary columns (``minX = min(laser_x − distance_to_boundary_x)``,
  ``maxX = max(laser_x + distance_to_boundary_x)``, the same along z, exact while the dot stays
  inside and visits both halves of the area along each axis), checked against every row; the
  sidecar's ``bounds_seen`` says which bounds the rows pin down (see :func:`infer_bounds`). If the
  columns fit no play area (a dot outside it, hand-edited files) the bounding box of all positions
  is used and the sidecar says so. ``outside_room_rows`` counts the rows with the cat outside it.
* **Rate** (``rate_hz``): ``None`` takes the file's timestamps (the sidecar records their median
  rate); a number replaces them by ``row / rate_hz`` (for files whose clock is broken).
* **Resampling.** The session log has one row per physics tick (``physics_hz``, 50 by default, so
  that it replays in the env's default config): positions are interpolated linearly onto that
  grid, the engagement indicator is held from the last recorded row, velocities are the central
  differences of the interpolated positions (one-sided at the ends). ``time_since_engagement`` is
  not kept: it follows from the engagement column.
* **Gaps.** A step between two rows longer than ``max_gap`` seconds (default: 5 times the median
  step) would be interpolated across; it is an error that names the rows, unless
  ``split_gaps=True``, which writes one session per stretch between gaps (``<name>_part1``, …);
  stretches of a single row are dropped, and the sidecars record how many rows were.

Everything the import inferred (units, bounds, rate, and from what) is written under the sidecar's
``"source"`` key with the file's SHA-256, so a session says where it came from. Bad input raises
:class:`PlayMeowImportError` as ``"<file>: <what is wrong>"``, naming the 1-based data row and the
column where there is one; nothing is written then. Bad input is: a file that is not UTF-8 (a UTF-16
export says so), not CSV, a missing or duplicated column, a row of another length than the header,
a value that is not a finite number, time that does not increase, and anything past these limits,
all checked before the arrays they bound are made:

* **Field size**: at most :data:`MAX_FIELD_CHARS` (1,000) characters a field (a number takes 25).
* **Resampled length**: a session (each part, with ``split_gaps``) is at most
  :data:`MAX_ROWS_PER_RECORDED_ROW` (100) physics ticks per recorded row, and at most
  :data:`MAX_SESSION_ROWS` (10,000,000: 55 hours at 50 Hz) in all; more means broken timestamps
  (two rows 10^9 s apart) or a rate far above the recording's.
* **Rates**: ``physics_hz`` in :data:`PHYSICS_HZ_RANGE` (10-1000 Hz) and ``control_hz`` in
  :data:`CONTROL_HZ_RANGE` (0.5-100 Hz), the ranges the env takes (:class:`catmouse.core.config.EnvConfig`).

The session log is written by :class:`~catmouse.data.sessionlog.SessionLogWriter`: an import that is
interrupted (SIGINT) or cannot write (a full disk, a file-size limit) leaves ``<name>.csv.partial``
with the rows written and an incomplete sidecar, which :func:`~catmouse.data.sessionlog.recover`
(``python -m catmouse.data recover``) opens; it never leaves a log marked complete.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from catmouse.data.sessionlog import SessionLogWriter, default_units

__all__ = ["PLAYMEOW_COLUMNS", "UNITS", "MAX_FIELD_CHARS", "MAX_ROWS_PER_RECORDED_ROW", "MAX_SESSION_ROWS",
           "PHYSICS_HZ_RANGE", "CONTROL_HZ_RANGE", "PlayMeowImportError", "read_playmeow_csv", "infer_units",
           "infer_bounds", "import_playmeow"]

PLAYMEOW_COLUMNS = ("timestamp", "cat_x", "cat_y", "cat_z", "laser_x", "laser_y", "laser_z",
                    "engagement_indicator", "time_since_engagement", "distance_to_boundary_x",
                    "distance_to_boundary_z")
"""The columns of PlayMeow's ``Recorder.cs`` CSV, in its order (any order is read)."""

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
"""Metres per unit of each length unit the import takes."""

COLUMNS = ("t", "cat_0_x", "cat_0_y", "cat_0_vx", "cat_0_vy", "mouse_0_x", "mouse_0_y", "mouse_0_vx",
           "mouse_0_vy", "cat_0_engaged", "cat_0_height", "mouse_0_height")
"""The columns of an imported session log."""

MAX_FIELD_CHARS = 1_000
"""The longest field (characters) a PlayMeow CSV may have."""

MAX_ROWS_PER_RECORDED_ROW = 100
"""The most physics ticks a session may have per recorded row (10 Hz rows at 1 kHz physics)."""

MAX_SESSION_ROWS = 10_000_000
"""The most physics ticks an imported session may have (55.6 hours at 50 Hz)."""

PHYSICS_HZ_RANGE = (10.0, 1000.0)
"""The physics rates the import writes at: the env's (:class:`catmouse.core.config.EnvConfig`)."""

CONTROL_HZ_RANGE = (0.5, 100.0)
"""The control rates the import records: the env's."""

_POSITIONS = ("cat_x", "cat_z", "laser_x", "laser_z")


class PlayMeowImportError(ValueError):
    """A PlayMeow CSV that cannot be imported as it is; the message names the file, row and column."""


def _decode(path: Path, raw: bytes) -> str:
    """The text of `raw` (UTF-8, with or without a byte-order mark); an error naming `path` otherwise."""
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
            what = "it is UTF-16 (it starts with a UTF-16 byte-order mark)"
        else:
            what = f"byte {e.start} ({raw[e.start:e.start + 1]!r}) is not UTF-8: {e.reason}"
        raise PlayMeowImportError(f"{path}: not UTF-8 text: {what}; PlayMeow writes UTF-8, save the file as "
                                  f"UTF-8") from None


def _rows(path: Path, text: str) -> list[list[str]]:
    """The CSV rows of `text`; an error naming `path` and the line for a field over the limit or bad CSV."""
    reader = csv.reader(io.StringIO(text, newline=""))
    rows = []
    try:
        for r in reader:
            for j, v in enumerate(r):
                if len(v) > MAX_FIELD_CHARS:
                    where = (f"column {rows[0][j].strip()!r}" if rows and j < len(rows[0])
                             else f"field {j + 1}")
                    raise PlayMeowImportError(f"{path}: line {reader.line_num}, {where}: "
                                              f"{len(v):,} characters, more than the {MAX_FIELD_CHARS:,} a "
                                              "field may have")
            rows.append(r)
    except csv.Error as e:
        if "field limit" in str(e):
            raise PlayMeowImportError(f"{path}: line {reader.line_num}: a field of more than "
                                      f"{csv.field_size_limit():,} characters, more than the "
                                      f"{MAX_FIELD_CHARS:,} a field may have") from None
        raise PlayMeowImportError(f"{path}: line {reader.line_num}: not CSV: {e}") from None
    return rows


def _read(path: Path) -> tuple[bytes, list[list[str]]]:
    """The bytes of `path` and its CSV rows."""
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise PlayMeowImportError(f"{path}: cannot read it: {e.strerror or e}") from None
    return raw, _rows(path, _decode(path, raw))


def read_playmeow_csv(path) -> dict:
    """The numeric columns of PlayMeow CSV `path`, as float64 arrays keyed by name.

    Raises :class:`PlayMeowImportError` for a file that is not UTF-8 CSV, a field over
    :data:`MAX_FIELD_CHARS`, a missing or duplicated column (named), a value that is not a finite
    number (file, 1-based data row, column), fewer than two rows, or a timestamp that does not
    increase (the row)."""
    path = Path(path)
    return _columns(path, _read(path)[1])


def _columns(path: Path, rows: list[list[str]]) -> dict:
    if not rows:
        raise PlayMeowImportError(f"{path}: empty file, expected a header with {', '.join(PLAYMEOW_COLUMNS)}")
    header = [h.strip() for h in rows[0]]
    for c in PLAYMEOW_COLUMNS:
        if c not in header:
            raise PlayMeowImportError(f"{path}: missing column {c!r} (the header has {', '.join(header)})")
    first: dict[str, int] = {}
    for j, c in enumerate(header, start=1):
        if c and c in first:
            raise PlayMeowImportError(f"{path}: column {c!r} appears twice in the header (fields "
                                      f"{first[c]} and {j})")
        first.setdefault(c, j)
    index = {c: header.index(c) for c in PLAYMEOW_COLUMNS}
    data = [r for r in rows[1:] if any(v.strip() for v in r)]
    if len(data) < 2:
        raise PlayMeowImportError(f"{path}: {len(data)} data row(s); a session needs at least 2")
    out = {c: np.empty(len(data)) for c in PLAYMEOW_COLUMNS}
    for k, r in enumerate(data, start=1):
        if len(r) != len(header):
            raise PlayMeowImportError(f"{path}: row {k} has {len(r)} fields, the header {len(header)}")
        for c, i in index.items():
            try:
                v = float(r[i])
            except ValueError:
                raise PlayMeowImportError(f"{path}: row {k}, column {c!r}: {r[i]!r} "
                                          "is not a number") from None
            if not math.isfinite(v):
                raise PlayMeowImportError(f"{path}: row {k}, column {c!r}: {r[i]!r} is not finite")
            out[c][k - 1] = v
    steps = np.diff(out["timestamp"])
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0)) + 1
        ts = index["timestamp"]
        raise PlayMeowImportError(f"{path}: row {k + 1}, column 'timestamp': {data[k][ts].strip()} does not "
                                  f"come after row {k}'s {data[k - 1][ts].strip()}")
    return out


def infer_units(rec: dict) -> str:
    """``"m"``, ``"cm"`` or ``"mm"`` from the span of the positions (see the module docstring)."""
    span = max(float(rec[c].max() - rec[c].min()) for c in _POSITIONS)
    return "m" if span <= 50 else "cm" if span <= 5000 else "mm"


def infer_bounds(rec: dict) -> tuple[tuple[float, float, float, float], str, list[bool]]:
    """The play area ``(minX, maxX, minZ, maxZ)`` in the file's units, how it was found, and which
    of the four bounds the data pins down.

    A row's ``distance_to_boundary_x`` is the dot's distance to the *nearer* x bound, so a bound is
    seen only on rows where the dot was in its half of the area; a bound never seen is the tightest
    one the rows allow (``min(laser_x - distance_to_boundary_x)`` for minX), flagged ``False``."""
    lx, lz = rec["laser_x"], rec["laser_z"]
    dx, dz = rec["distance_to_boundary_x"], rec["distance_to_boundary_z"]
    b = (float((lx - dx).min()), float((lx + dx).max()), float((lz - dz).min()), float((lz + dz).max()))
    tol = 1e-4 * max(b[1] - b[0], b[3] - b[2], 1e-12)
    fit_x = np.minimum(abs(lx - b[0]), abs(lx - b[1]))
    fit_z = np.minimum(abs(lz - b[2]), abs(lz - b[3]))
    if (b[1] > b[0] and b[3] > b[2] and np.allclose(fit_x, dx, rtol=0, atol=tol)
            and np.allclose(fit_z, dz, rtol=0, atol=tol)):
        near_lo_x, near_hi_x = abs(lx - dx - b[0]) <= tol, abs(lx + dx - b[1]) <= tol
        near_lo_z, near_hi_z = abs(lz - dz - b[2]) <= tol, abs(lz + dz - b[3]) <= tol
        seen = [bool((near_lo_x & ~near_hi_x).any()), bool((near_hi_x & ~near_lo_x).any()),
                bool((near_lo_z & ~near_hi_z).any()), bool((near_hi_z & ~near_lo_z).any())]
        return b, "distance_to_boundary columns", seen
    xs = np.concatenate([rec["cat_x"], lx])
    zs = np.concatenate([rec["cat_z"], lz])
    return ((float(xs.min()), float(xs.max()), float(zs.min()), float(zs.max())),
            "bounding box of the positions (the distance_to_boundary columns fit no play area)", [False] * 4)


def _plain(v) -> str:
    """`v` as the error messages print it: a number plainly (``5.0``, not ``np.float64(5.0)``)."""
    if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_)):
        return repr(int(v)) if isinstance(v, (int, np.integer)) else repr(float(v))
    return repr(v)


def _stretches(t: np.ndarray, max_gap: float) -> list[tuple[int, int]]:
    """[start, stop) row ranges between steps longer than `max_gap`."""
    cuts = np.flatnonzero(np.diff(t) > max_gap) + 1
    edges = [0, *cuts.tolist(), len(t)]
    return list(zip(edges[:-1], edges[1:]))


def _resampled(rec: dict, t: np.ndarray, rows: slice, scale: float, bounds, physics_hz: float) -> dict:
    """The session log's columns for rows `rows` of `rec`, on the physics grid."""
    ts = t[rows] - t[rows][0]
    grid = np.arange(int(math.floor(ts[-1] * physics_hz + 1e-9)) + 1) / physics_hz
    dt = 1.0 / physics_hz
    out = {"t": grid}
    for agent, (cx, cy, cz) in (("cat_0", ("cat_x", "cat_y", "cat_z")),
                                ("mouse_0", ("laser_x", "laser_y", "laser_z"))):
        x = np.interp(grid, ts, (rec[cx][rows] - bounds[0]) * scale)
        y = np.interp(grid, ts, (rec[cz][rows] - bounds[2]) * scale)
        out[f"{agent}_x"], out[f"{agent}_y"] = x, y
        if len(grid) > 1:
            out[f"{agent}_vx"], out[f"{agent}_vy"] = np.gradient(x, dt), np.gradient(y, dt)
        else:
            out[f"{agent}_vx"] = out[f"{agent}_vy"] = np.zeros(1)
        out[f"{agent}_height"] = np.interp(grid, ts, rec[cy][rows] * scale)
    held = np.searchsorted(ts, grid + 1e-9, side="right") - 1
    out["cat_0_engaged"] = (rec["engagement_indicator"][rows][held] != 0).astype(float)
    return out


def import_playmeow(path, out_dir, *, units: str = "auto", bounds: Sequence[float] | None = None,
                    rate_hz: float | None = None, physics_hz: float = 50.0, control_hz: float = 10.0,
                    max_gap: float | None = None, split_gaps: bool = False,
                    overwrite: bool = False) -> list[Path]:
    """Convert PlayMeow CSV `path` into session log(s) in `out_dir`, named after the file; returns
    the CSV paths written. The options are those of the module docstring."""
    path, out_dir = Path(path), Path(out_dir)
    if units != "auto" and units not in UNITS:
        raise PlayMeowImportError(f"{path}: units={units!r}: must be auto, {', '.join(UNITS)}")
    for name, v, (lo, hi) in (("physics_hz", physics_hz, PHYSICS_HZ_RANGE),
                              ("control_hz", control_hz, CONTROL_HZ_RANGE),
                              ("rate_hz", rate_hz, (0.0, math.inf)), ("max_gap", max_gap, (0.0, math.inf))):
        if v is None and name in ("rate_hz", "max_gap"):
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise PlayMeowImportError(f"{path}: {name}={_plain(v)}: must be a positive number")
        if not lo <= v <= hi:
            raise PlayMeowImportError(f"{path}: {name}={_plain(v)}: must be {lo:g}-{hi:g} Hz "
                                      "(the env's range)")
    if out_dir.exists() and not out_dir.is_dir():
        raise PlayMeowImportError(f"{out_dir}: not a folder (the session logs of {path.name} go in a folder)")
    raw, rows = _read(path)
    rec = _columns(path, rows)
    del rows
    n = len(rec["timestamp"])
    t = rec["timestamp"] if rate_hz is None else np.arange(n) / rate_hz
    median = float(np.median(np.diff(t)))
    gap = 5.0 * median if max_gap is None else float(max_gap)
    stretches = _stretches(t, gap)
    if len(stretches) > 1 and not split_gaps:
        a, _ = stretches[1]
        raise PlayMeowImportError(
            f"{path}: rows {a} and {a + 1} are {t[a] - t[a - 1]:.3f} s apart, more than the largest step "
            f"taken ({gap:.3f} s; the median is {median:.3f} s): split the session there (split_gaps, "
            f"--split-gaps) or allow longer steps (max_gap, --max-gap)")
    for a, b in stretches:
        span = float(t[b - 1] - t[a])
        ticks = span * physics_hz + 1.0  # the resampled length, before anything that long is made
        limit = min(MAX_ROWS_PER_RECORDED_ROW * (b - a), MAX_SESSION_ROWS)
        if not ticks <= limit:
            raise PlayMeowImportError(
                f"{path}: rows {a + 1}-{b} span {span:g} s, {ticks:,.0f} rows at "
                f"physics_hz={physics_hz:g}: more than {limit:,} (at most {MAX_ROWS_PER_RECORDED_ROW} per "
                f"recorded row and {MAX_SESSION_ROWS:,} in all); check the timestamps, or give the file's "
                f"rate (rate_hz, --rate) or a lower physics_hz (--physics-hz)")
    unit = infer_units(rec) if units == "auto" else units
    if bounds is None:
        bounds, bounds_from, bounds_seen = infer_bounds(rec)
    else:
        bounds_seen = [True] * 4
        bounds = tuple(float(b) for b in bounds)
        if (len(bounds) != 4 or not all(map(math.isfinite, bounds))
                or bounds[1] <= bounds[0] or bounds[3] <= bounds[2]):
            raise PlayMeowImportError(f"{path}: bounds={list(bounds)}: must be minX < maxX, minZ < "
                                      f"maxZ, finite, in the file's units")
        bounds_from = "option"
    scale = UNITS[unit]
    width, height = (bounds[1] - bounds[0]) * scale, (bounds[3] - bounds[2]) * scale
    if not (1.0 <= width <= 50.0 and 1.0 <= height <= 50.0):
        raise PlayMeowImportError(f"{path}: the play area is {width:.3f} m x {height:.3f} m in "
                                  f"{unit} (bounds {bounds}, from the {bounds_from}); the env takes 1-50 m a "
                                  f"side: give units or bounds")
    outside = int(((rec["cat_x"] < bounds[0]) | (rec["cat_x"] > bounds[1]) | (rec["cat_z"] < bounds[2])
                   | (rec["cat_z"] > bounds[3])).sum())
    kept = [(a, b) for a, b in stretches if b - a >= 2]
    dropped = sum(b - a for a, b in stretches if b - a < 2)
    if not kept:
        raise PlayMeowImportError(f"{path}: every stretch between gaps has a single row; nothing to import")
    digest = hashlib.sha256(raw).hexdigest()
    del raw
    names = [path.stem] if len(kept) == 1 else [f"{path.stem}_part{k}" for k in range(1, len(kept) + 1)]
    if not out_dir.is_dir():
        raise FileNotFoundError(f"{out_dir}: no such folder (the session logs of {path.name} go there)")
    for name in names:
        if (out_dir / f"{name}.csv").resolve() == path.resolve():
            raise FileExistsError(f"{path}: the session log would replace the file it is imported from; "
                                  f"give another --out")
        if not overwrite and (out_dir / f"{name}.csv").exists():
            raise FileExistsError(f"{out_dir / name}.csv already exists (overwrite it with --overwrite)")
    units_of = default_units(COLUMNS)
    units_of.update(cat_0_height="m", mouse_0_height="m")
    written = []
    for part, (name, (a, b)) in enumerate(zip(names, kept), start=1):
        cols = _resampled(rec, t, slice(a, b), scale, bounds, physics_hz)
        source = {
            "format": "playmeow", "file": path.name, "sha256": digest, "rows": [a + 1, b], "of_rows": n,
            "rate_hz": round(1.0 / median, 6), "rate_from": "timestamps" if rate_hz is None else "option",
            "units": unit, "units_from": "inferred from the positions' span" if units == "auto" else "option",
            "bounds": list(bounds), "bounds_from": bounds_from, "bounds_seen": bounds_seen,
            "outside_room_rows": outside,
            "axes": "x = X - minX, y = Z - minZ (Unity's floor plane X-Z; its Y, up, is *_height)",
            "resampling": "positions linear onto the physics_hz grid, engagement held, velocities central "
                          "differences",
            "part": part, "parts": len(kept), "dropped_rows": dropped,
        }
        meta = {"rates": {"physics_hz": physics_hz, "control_hz": control_hz},
                "room": {"width": width, "height": height, "furniture": []}, "seed": None,
                "agents": ["cat_0", "mouse_0"], "units": units_of, "source": source}
        with SessionLogWriter(out_dir / name, COLUMNS, meta, flush_every=10_000, overwrite=overwrite) as w:
            for row in zip(*(cols[c] for c in COLUMNS)):
                w.write([float(v) for v in row])
        written.append(w.csv_path)
    return written
