"""Session logs: one row per physics tick, CSV plus a JSON sidecar (SPEC §6).

A session ``<name>`` is two files side by side:

* ``<name>.csv``: a header line with the column names, then one row per physics tick (50 Hz by
  default). Numbers are written with Python's shortest round-trip ``repr``, so a float64 read back
  is bit-identical to the one written.
* ``<name>.json``: the sidecar (see :data:`SCHEMA_VERSION`)::

      {
        "schema_version": 1,
        "columns": ["t", "cat_0_x", ...],      # exactly the CSV header, in order
        "text_columns": ["events"],            # the non-numeric columns
        "units": {"t": "s", "cat_0_x": "m", ...},
        "rates": {"physics_hz": 50, "control_hz": 10},
        "room": {"width": 4.0, "height": 3.0, "furniture": [...]},
        "seed": 0,                             # int or null
        "turret_calibration": {...},           # optional: catmouse.turret calibration JSON
        "n_rows": 1234,                        # written on close
        "complete": true,                      # false while the writer is still open
        ...                                    # any further keys the caller passed
      }

Column naming convention
------------------------
* ``t``: seconds since the start of the session.
* Per agent (``cat_0`` … ``cat_{n-1}``, ``mouse_0``): ``<agent>_x``, ``<agent>_y`` (metres) and
  ``<agent>_vx``, ``<agent>_vy`` (m/s), in the room frame: origin at the room's lower-left corner,
  x along the width, y along the height.
* Per cat: ``<cat>_tiredness`` (the env's tiredness units), ``<cat>_interest`` (0–1) and
  ``<cat>_engaged`` (0/1).
* ``events``: the names of the events of that tick joined with ``;`` (empty when none).
* The turret runtime adds :data:`TURRET_COLUMNS`: ``pan_cmd``, ``tilt_cmd`` (servo degrees sent),
  ``pan``, ``tilt`` (servo degrees where the servos are, NaN-free: the commanded value when the
  backend cannot tell), ``laser_on`` (0/1) and ``safety`` (the reasons of the safety interventions in
  force, ``;``-joined, empty when none).

Non-numeric columns are declared in ``meta["text_columns"]``; by default ``events`` and ``safety``
are text. Every other column is numeric and must be finite: write NaN nowhere.

Crash safety
------------
:class:`SessionLogWriter` streams rows to ``<name>.csv.partial`` (written every ``flush_every``
rows) and writes the sidecar atomically (temporary file + :func:`os.replace`) when it opens, marked
``"complete": false``. :meth:`SessionLogWriter.close` writes the rest, fsyncs, renames the CSV to
its final name and rewrites the sidecar with ``"complete": true`` and ``n_rows``. A log marked
complete holds exactly its ``n_rows`` rows: a block that raised (the writer used as a context
manager), a write that failed (``OSError``: a full disk, a file-size limit) and a write that was
interrupted (``KeyboardInterrupt`` inside :meth:`~SessionLogWriter.write`) never finalise it; it
stays partial with the rows that reached the file, and the sidecar records why (``ended_by``,
``write_error``). A crashed session leaves the same. :func:`recover` finalises them, dropping at
most one incomplete trailing line and recording what it did under ``meta["recovered"]``.

:func:`read_session` validates everything and raises :class:`SessionLogError` (a ``ValueError``)
naming the file, the 1-based data row and the column; nothing is silently skipped.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from catmouse.data.atomic import write_bytes_atomic

__all__ = [
    "SCHEMA_VERSION",
    "REQUIRED_META",
    "TURRET_COLUMNS",
    "DEFAULT_TEXT_COLUMNS",
    "SessionLogError",
    "SessionLog",
    "SessionLogWriter",
    "read_session",
    "recover",
    "standard_columns",
    "default_units",
    "session_paths",
]

SCHEMA_VERSION = 1
"""Version of the sidecar/CSV layout. Bump it on any incompatible change."""

REQUIRED_META = ("schema_version", "columns", "text_columns", "units", "rates", "room", "seed")
"""Keys every sidecar must carry (the writer fills ``schema_version``, ``columns``,
``text_columns`` and ``units`` itself; the caller must give ``rates``, ``room`` and ``seed``)."""

TURRET_COLUMNS = ("pan_cmd", "tilt_cmd", "pan", "tilt", "laser_on", "safety")
"""Columns the turret runtime appends to :func:`standard_columns`."""

DEFAULT_TEXT_COLUMNS = ("events", "safety")

AGENT_FIELDS = ("x", "y", "vx", "vy")
CAT_FIELDS = ("tiredness", "interest", "engaged")

_UNIT_BY_SUFFIX = {
    "_x": "m",
    "_y": "m",
    "_vx": "m/s",
    "_vy": "m/s",
    "_tiredness": "tiredness units",
    "_interest": "1",
    "_engaged": "bool (0/1)",
}
_UNIT_BY_NAME = {
    "t": "s",
    "events": "text (';'-joined event names)",
    "pan_cmd": "deg",
    "tilt_cmd": "deg",
    "pan": "deg",
    "tilt": "deg",
    "laser_on": "bool (0/1)",
    "safety": "text (';'-joined reasons)",
}
_AGENT_RE = re.compile(r"^[A-Za-z][A-Za-z0-9]*_[0-9]+$")
_COLUMN_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class SessionLogError(ValueError):
    """A session log that cannot be written or read as it is; the message names file, row, column."""


def session_paths(path: str | os.PathLike) -> tuple[Path, Path, Path]:
    """``(csv, json sidecar, csv.partial)`` for ``path`` given with or without the ``.csv`` suffix."""
    p = Path(path)
    if p.suffix == ".partial":
        p = p.with_suffix("")
    if p.suffix in (".csv", ".json"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".csv"), p.with_name(p.name + ".json"), p.with_name(p.name + ".csv.partial")


def standard_columns(agents: Sequence[str]) -> list[str]:
    """The standard columns for ``agents`` (e.g. ``["cat_0", "mouse_0"]``), in the documented order.

    ``t``, then ``<agent>_x, _y, _vx, _vy`` for every agent in the given order, then
    ``<cat>_tiredness, _interest, _engaged`` for every agent whose name starts with ``cat_``,
    then ``events``.
    """
    if isinstance(agents, str) or not isinstance(agents, Sequence):
        raise ValueError(f"agents must be a list of agent names, got {agents!r}")
    if len(agents) == 0:
        raise ValueError("agents must not be empty")
    seen: set[str] = set()
    for a in agents:
        if not isinstance(a, str) or not _AGENT_RE.match(a):
            raise ValueError(f"agent name {a!r} is not of the form '<kind>_<index>' (e.g. 'cat_0')")
        if a in seen:
            raise ValueError(f"agent name {a!r} appears twice in agents")
        seen.add(a)
    cols = ["t"]
    for a in agents:
        cols += [f"{a}_{f}" for f in AGENT_FIELDS]
    for a in agents:
        if a.startswith("cat_"):
            cols += [f"{a}_{f}" for f in CAT_FIELDS]
    cols.append("events")
    return cols


def default_units(columns: Iterable[str]) -> dict[str, str]:
    """Units for the columns that follow the naming convention (others get ``"unknown"``)."""
    units = {}
    for c in columns:
        if c in _UNIT_BY_NAME:
            units[c] = _UNIT_BY_NAME[c]
            continue
        for suffix, unit in _UNIT_BY_SUFFIX.items():
            if c.endswith(suffix):
                units[c] = unit
                break
        else:
            units[c] = "unknown"
    return units


# --------------------------------------------------------------------------------------------
# Validation shared by the writer and the reader
# --------------------------------------------------------------------------------------------


def _check_columns(columns: Any, where: str) -> list[str]:
    if isinstance(columns, str) or not isinstance(columns, Sequence) or len(columns) == 0:
        raise SessionLogError(f"{where}: 'columns' must be a non-empty list of names, got {columns!r}")
    seen: set[str] = set()
    for c in columns:
        if not isinstance(c, str) or not _COLUMN_RE.match(c):
            raise SessionLogError(f"{where}: column name {c!r} is not an identifier")
        if c in seen:
            raise SessionLogError(f"{where}: column {c!r} appears twice")
        seen.add(c)
    return list(columns)


def _check_meta(meta: Mapping[str, Any], columns: list[str], where: str) -> None:
    """Validate the sidecar fields; raise SessionLogError naming the key and its value."""
    for key in REQUIRED_META:
        if key not in meta:
            raise SessionLogError(f"{where}: sidecar is missing the required key {key!r}")
    if meta["schema_version"] != SCHEMA_VERSION:
        raise SessionLogError(
            f"{where}: schema_version is {meta['schema_version']!r}, this reader expects {SCHEMA_VERSION}"
        )
    text = meta["text_columns"]
    if isinstance(text, str) or not isinstance(text, Sequence):
        raise SessionLogError(f"{where}: 'text_columns' must be a list of column names, got {text!r}")
    for c in text:
        if c not in columns:
            raise SessionLogError(f"{where}: text column {c!r} is not one of the columns")
    units = meta["units"]
    if not isinstance(units, Mapping):
        raise SessionLogError(f"{where}: 'units' must be an object, got {units!r}")
    rates = meta["rates"]
    if not isinstance(rates, Mapping):
        raise SessionLogError(f"{where}: 'rates' must be an object with physics_hz and control_hz, "
                              f"got {rates!r}")
    for key in ("physics_hz", "control_hz"):
        v = rates.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise SessionLogError(f"{where}: rates.{key} must be a positive number, got {v!r}")
    room = meta["room"]
    if not isinstance(room, Mapping):
        raise SessionLogError(f"{where}: 'room' must be an object with width, height, "
                              f"furniture, got {room!r}")
    for key in ("width", "height"):
        v = room.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise SessionLogError(f"{where}: room.{key} must be a positive number of metres, got {v!r}")
    furniture = room.get("furniture", None)
    if not isinstance(furniture, list):
        raise SessionLogError(f"{where}: room.furniture must be a list (empty for none), got {furniture!r}")
    seed = meta["seed"]
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise SessionLogError(f"{where}: seed must be an integer or null, got {seed!r}")


def _atomic_write_json(path: Path, obj: Mapping[str, Any]) -> None:
    write_bytes_atomic(path,
                       (json.dumps(obj, indent=2, sort_keys=False, allow_nan=False) + "\n").encode("utf-8"))


def _format_number(value: Any, col: str, row: int, where: str) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SessionLogError(f"{where}: row {row}, column {col!r}: {value!r} is not a number") from None
    if not math.isfinite(v):
        raise SessionLogError(f"{where}: row {row}, column {col!r}: {value!r} is not finite")
    return repr(v)


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------


class _Lines(list):
    """The lines :func:`csv.writer` formats (one ``write`` per row), waiting to be written."""

    write = list.append


class SessionLogWriter:
    """Stream a session log to disk, crash-safe and atomic.

    Args:
        path: ``<dir>/<name>`` or ``<dir>/<name>.csv``; the sidecar is ``<dir>/<name>.json``.
        columns: the column names, in order (see :func:`standard_columns`).
        meta: sidecar fields; must give ``rates`` (``physics_hz``, ``control_hz``), ``room``
            (``width``, ``height``, ``furniture``) and ``seed``. ``text_columns`` defaults to those of
            ``events``/``safety`` present in ``columns``; ``units`` defaults to
            :func:`default_units`. Other keys (e.g. ``turret_calibration``) are kept as given.
        flush_every: write the rows to the file every this many rows (50 = once a second at 50 Hz).
        overwrite: replace an existing finished log of the same name instead of refusing.

    Used as a context manager, leaving the block normally finalises the log; leaving it by an
    exception does not: the log stays partial (``<name>.csv.partial`` with the rows written so
    far, the sidecar ``complete: false`` with the exception's type under ``ended_by``) and
    :func:`recover` opens it. :meth:`close` finalises as well, except after a write that failed
    (an ``OSError``, re-raised with the file's name; the sidecar gets ``write_error``) or was
    interrupted (an exception, e.g. ``KeyboardInterrupt``, raised inside :meth:`write`): then the
    file may end in a torn row and close() leaves the log partial in the same way.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        columns: Sequence[str],
        meta: Mapping[str, Any],
        *,
        flush_every: int = 50,
        overwrite: bool = False,
    ) -> None:
        self.csv_path, self.json_path, self.partial_path = session_paths(path)
        where = str(self.csv_path)
        self.columns = _check_columns(columns, where)
        if not isinstance(meta, Mapping):
            raise SessionLogError(f"{where}: meta must be a dict, got {type(meta).__name__}")
        if isinstance(flush_every, bool) or not isinstance(flush_every, int) or flush_every < 1:
            raise ValueError(f"flush_every must be a positive integer, got {flush_every!r}")
        full = dict(meta)
        for key in ("n_rows", "complete"):
            if key in full:
                raise SessionLogError(f"{where}: meta key {key!r} is set by the writer, do not pass it")
        if "columns" in full and list(full["columns"]) != self.columns:
            raise SessionLogError(f"{where}: meta['columns'] differs from the columns argument")
        full["schema_version"] = SCHEMA_VERSION
        full["columns"] = self.columns
        full.setdefault("text_columns", [c for c in self.columns if c in DEFAULT_TEXT_COLUMNS])
        full.setdefault("units", default_units(self.columns))
        full["complete"] = False
        _check_meta(full, self.columns, where)
        try:
            json.dumps(full, allow_nan=False)
        except (TypeError, ValueError) as e:
            raise SessionLogError(f"{where}: meta is not JSON-serialisable without NaN: {e}") from None
        self.meta = full
        self._text = frozenset(full["text_columns"])
        self._is_text = [c in self._text for c in self.columns]
        self.flush_every = flush_every
        self.n_rows = 0
        self._closed = False
        self._complete = False
        self._writing = False  # inside write(): still set afterwards if it was interrupted
        self._flushing = False  # inside _flush(): still set afterwards if it was interrupted
        self._failure: str | None = None  # the OSError that made the file unwritable

        if not self.csv_path.parent.is_dir():
            raise FileNotFoundError(f"{where}: directory {self.csv_path.parent} does not exist")
        if not overwrite:
            for p in (self.csv_path, self.partial_path):
                if p.exists():
                    raise FileExistsError(f"{p} already exists (pass overwrite=True to replace it)")
        self._pending = _Lines()
        self._csv = csv.writer(self._pending, lineterminator="\n")
        self._fh = open(self.partial_path, "wb", buffering=0)
        try:
            self._csv.writerow(self.columns)
            self._flush()
            _atomic_write_json(self.json_path, self.meta)
        except BaseException:
            self._closed = True
            self._fh.close()
            self.partial_path.unlink(missing_ok=True)
            raise

    # -- context manager --------------------------------------------------------------------
    def __enter__(self) -> "SessionLogWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
            return
        if not self._closed:
            self.meta["ended_by"] = exc_type.__name__
        self._abandon()

    # -- rows --------------------------------------------------------------------------------
    def write(self, row: Mapping[str, Any] | Sequence[Any]) -> None:
        """Append one row: a dict with exactly the columns, or a sequence in column order."""
        if self._closed:
            raise SessionLogError(f"{self.csv_path}: write() after close()")
        if self._failure is not None:
            raise SessionLogError(f"{self.partial_path}: write() after a failed write "
                                  f"({self._failure}); the log stays partial: recover() opens it")
        rownum = self.n_rows + 1
        where = str(self.csv_path)
        if isinstance(row, Mapping):
            missing = [c for c in self.columns if c not in row]
            if missing:
                raise SessionLogError(f"{where}: row {rownum} is missing column {missing[0]!r}")
            if len(row) != len(self.columns):
                extra = [k for k in row if k not in set(self.columns)]
                raise SessionLogError(f"{where}: row {rownum} has unknown column {extra[0]!r}")
            values = [row[c] for c in self.columns]
        elif isinstance(row, (str, bytes)) or not isinstance(row, (Sequence, np.ndarray)):
            raise SessionLogError(f"{where}: row {rownum} must be a dict or a sequence, got "
                                  f"{type(row).__name__}")
        else:
            values = list(row)
            if len(values) != len(self.columns):
                raise SessionLogError(
                    f"{where}: row {rownum} has {len(values)} values, expected {len(self.columns)} columns"
                )
        out = []
        for col, is_text, v in zip(self.columns, self._is_text, values):
            if is_text:
                if not isinstance(v, str):
                    raise SessionLogError(f"{where}: row {rownum}, column {col!r}: text value "
                                          f"{v!r} is not a str")
                if "\n" in v or "\r" in v:
                    raise SessionLogError(f"{where}: row {rownum}, column {col!r}: text "
                                          "contains a line break")
                out.append(v)
            else:
                out.append(_format_number(v, col, rownum, where))
        self._writing = True
        self._csv.writerow(out)
        self.n_rows = rownum
        if rownum % self.flush_every == 0:
            self._flush()
        self._writing = False

    def _flush(self) -> None:
        """Write the pending lines to the file; an OSError marks the log unfinishable."""
        self._flushing = True
        data = memoryview("".join(self._pending).encode("utf-8"))
        self._pending.clear()
        try:
            while data:
                data = data[self._fh.write(data):]
        except OSError as e:
            self._failure = f"[Errno {e.errno}] {e.strerror}" if e.errno else str(e)
            self.meta["write_error"] = self._failure
            raise OSError(e.errno, f"{e.strerror}; the session log is left partial, recover() opens the rows "
                                   f"written", str(self.partial_path)) from e
        self._flushing = False

    def _abandon(self) -> None:
        """Stop without finalising: the partial file keeps the rows written (and the pending ones,
        unless a write failed or was interrupted), the sidecar stays ``complete: false``."""
        if self._closed:
            return
        self._closed = True
        try:
            if not self._flushing and self._failure is None:
                try:
                    self._flush()
                except OSError:
                    pass
        finally:
            self._fh.close()
            try:
                _atomic_write_json(self.json_path, self.meta)
            except OSError:
                pass  # the sidecar written when the log opened says complete: false all the same

    def close(self) -> None:
        """Finalise: write the rest, fsync, rename ``.partial`` to ``.csv``, rewrite the sidecar as
        complete. After a failed or interrupted write it leaves the log partial instead."""
        if self._closed:
            return
        if self._writing or self._flushing or self._failure is not None:
            self._abandon()
            return
        try:
            self._flush()
            os.fsync(self._fh.fileno())
        except BaseException:
            self._abandon()
            raise
        self._closed = True
        self._fh.close()
        os.replace(self.partial_path, self.csv_path)
        self.meta["n_rows"] = self.n_rows
        self.meta["complete"] = True
        _atomic_write_json(self.json_path, self.meta)
        self._complete = True

    @property
    def closed(self) -> bool:
        """Whether the writer is done (finalised or left partial)."""
        return self._closed

    @property
    def complete(self) -> bool:
        """Whether :meth:`close` finalised the log (``False`` while open or when left partial)."""
        return self._complete


# --------------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------------


@dataclass
class SessionLog:
    """A session log read back: the sidecar ``meta`` and one array per column.

    Numeric columns are ``float64`` arrays of shape ``(n_rows,)``; text columns are arrays of
    ``str`` of the same shape.
    """

    meta: dict[str, Any]
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    path: Path | None = None

    @property
    def n_rows(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0

    @property
    def column_names(self) -> list[str]:
        return list(self.columns)

    def column(self, name: str) -> np.ndarray:
        """The array of column ``name``; ``KeyError`` naming the available columns otherwise."""
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"{self.path}: no column {name!r}; columns are {list(self.columns)}") from None


def _load_sidecar(json_path: Path, csv_path: Path) -> dict[str, Any]:
    if not json_path.exists():
        raise SessionLogError(f"{csv_path}: sidecar {json_path.name} is missing")
    try:
        meta = json.loads(json_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise SessionLogError(f"{json_path}: sidecar is not valid JSON: {e}") from None
    if not isinstance(meta, dict):
        raise SessionLogError(f"{json_path}: sidecar must be a JSON object")
    return meta


def _parse_csv(csv_path: Path, text: str, columns: list[str], text_cols: set[str], *, allow_torn_tail: bool):
    """Parse the CSV text; returns (arrays, dropped_tail). Raises SessionLogError on any defect."""
    where = str(csv_path)
    dropped_tail = False
    if text and not text.endswith("\n"):
        if not allow_torn_tail:
            n_lines = text.count("\n")  # complete lines before the torn one (header included)
            what = f"row {n_lines}" if n_lines else "the header line"
            raise SessionLogError(f"{where}: {what} is truncated (the file does not end with a newline; "
                                  f"recover() keeps the rows before it)")
        text = text[: text.rfind("\n") + 1]
        dropped_tail = True
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(reader)
    except StopIteration:
        raise SessionLogError(f"{where}: file is empty (no header line)") from None
    if header != columns:
        missing = [c for c in columns if c not in header]
        extra = [c for c in header if c not in columns]
        if missing:
            raise SessionLogError(f"{where}: header is missing column {missing[0]!r} listed in the sidecar")
        if extra:
            raise SessionLogError(f"{where}: header has column {extra[0]!r} not listed in the sidecar")
        raise SessionLogError(f"{where}: header columns are in a different order than the sidecar's")
    n = len(columns)
    rows = []
    for i, r in enumerate(reader, start=1):
        if len(r) != n:
            col = columns[len(r)] if len(r) < n else None
            detail = f"first missing column {col!r}" if col else "extra values"
            raise SessionLogError(f"{where}: row {i} has {len(r)} values, expected {n} ({detail})")
        rows.append(r)
    arrays: dict[str, np.ndarray] = {}
    for j, c in enumerate(columns):
        raw = [r[j] for r in rows]
        if c in text_cols:
            arrays[c] = np.array(raw, dtype=str)
            continue
        try:
            arr = np.array(raw, dtype=np.float64) if raw else np.zeros(0, dtype=np.float64)
        except ValueError:
            for i, s in enumerate(raw, start=1):
                try:
                    float(s)
                except ValueError:
                    raise SessionLogError(f"{where}: row {i}, column {c!r}: {s!r} is not a number") from None
            raise  # pragma: no cover - numpy and float() agree
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            i = int(bad[0])
            raise SessionLogError(f"{where}: row {i + 1}, column {c!r}: {raw[i]!r} is not finite")
        arrays[c] = arr
    return arrays, dropped_tail


def read_session(path: str | os.PathLike) -> SessionLog:
    """Read and validate the session log at ``path`` (with or without ``.csv``)."""
    csv_path, json_path, partial_path = session_paths(path)
    meta = _load_sidecar(json_path, csv_path)
    where = str(json_path)
    columns = _check_columns(meta.get("columns"), where)
    _check_meta(meta, columns, where)
    if not csv_path.exists():
        hint = (f"; {partial_path.name} exists: the writer did not close, call recover()"
                if partial_path.exists() else "")
        raise SessionLogError(f"{csv_path}: CSV file is missing{hint}")
    if meta.get("complete") is False:
        raise SessionLogError(f"{where}: sidecar marks the session incomplete (the writer did not close); "
                              "call recover()")
    text = csv_path.read_text(encoding="utf-8")
    arrays, _ = _parse_csv(csv_path, text, columns, set(meta["text_columns"]), allow_torn_tail=False)
    n = len(arrays[columns[0]])
    if "n_rows" in meta and meta["n_rows"] != n:
        claimed = meta["n_rows"]
        why = (f"row {n + 1} onwards is missing: truncated file?" if isinstance(claimed, int) and claimed > n
               else "more rows than the sidecar says;")
        raise SessionLogError(
            f"{csv_path}: has {n} data rows but the sidecar says n_rows={claimed!r} "
            f"({why} recover() keeps the rows it has)"
        )
    return SessionLog(meta=meta, columns=arrays, path=csv_path)


def recover(path: str | os.PathLike) -> SessionLog:
    """Finalise a session whose writer did not close (a crash, a failed or interrupted write);
    return it read back.

    Keeps every complete row of ``<name>.csv.partial`` (or of ``<name>.csv`` when the sidecar is
    incomplete), drops an incomplete trailing line (a row torn by the crash), renames the file to
    ``<name>.csv`` and rewrites the sidecar with ``complete: true``, ``n_rows`` and
    ``recovered: {"dropped_torn_row": bool, "n_rows": int}``. A log that is marked complete but
    whose file ends in a torn row or holds another number of rows than its ``n_rows`` (one finalised
    by an older writer after a failed write) is recovered the same way, ``recovered`` then also
    giving ``"claimed_n_rows"``; a complete log that reads back as it says is an error (use
    :func:`read_session`). A defect anywhere else in the file (a bad value, a short row in the
    middle) is still an error.
    """
    csv_path, json_path, partial_path = session_paths(path)
    meta = _load_sidecar(json_path, csv_path)
    where = str(json_path)
    columns = _check_columns(meta.get("columns"), where)
    _check_meta(meta, columns, where)
    source = partial_path if partial_path.exists() else csv_path
    if not source.exists():
        raise SessionLogError(f"{csv_path}: neither {partial_path.name} nor {csv_path.name} exists: "
                              "nothing to recover")
    text = source.read_text(encoding="utf-8")
    arrays, dropped = _parse_csv(source, text, columns, set(meta["text_columns"]), allow_torn_tail=True)
    n = len(arrays[columns[0]])
    recovered: dict[str, Any] = {"dropped_torn_row": dropped, "n_rows": n}
    if source == csv_path and meta.get("complete") is True:
        if not dropped and meta.get("n_rows") == n:
            raise SessionLogError(f"{csv_path}: session is already complete; use read_session()")
        recovered["claimed_n_rows"] = meta.get("n_rows")
    if dropped:
        with open(source, "r+", encoding="utf-8", newline="") as f:
            f.truncate(len(text[: text.rfind("\n") + 1].encode("utf-8")))
            f.flush()
            os.fsync(f.fileno())
    if source != csv_path:
        os.replace(source, csv_path)
    meta["n_rows"] = n
    meta["complete"] = True
    meta["recovered"] = recovered
    _atomic_write_json(json_path, meta)
    return SessionLog(meta=meta, columns=arrays, path=csv_path)
