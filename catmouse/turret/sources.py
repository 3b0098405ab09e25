"""Cat position sources for the runtime: ``CatSource.read(now) -> list[CatFix]``.

* :class:`ReplaySource` (``replay:FILE``): the cats of a recorded session log (§6 format), in
  the log's own time, starting at the first read.
* :class:`UdpSource` (``udp:PORT``): one JSON object per datagram on loopback from a tracker
  bridge: ``{"t": <s>, "x": <m>, "y": <m>}`` plus ``"id"`` when there are several cats (a string,
  or an integer k meaning ``cat_k``) and optionally ``"heading"`` (rad). Anything else — not JSON,
  not an object, a missing or non-numeric field, an unknown key, an oversized datagram — becomes a
  :class:`~catmouse.turret.safety.CatFix` with ``problem`` set, an invalid input for the safety
  layer, never an exception.
* :class:`ViveSource` (``vive:PORT``): the datagrams of triad_openvr's ``udp_emitter.py``
  (PlayMeow's tracker bridge): seven native doubles ``x, y, z, qw, qx, qy, qz`` per datagram,
  SteamVR's Y-up frame in metres, one port per tracker, mapped to the floor by the calibration's
  :class:`~catmouse.turret.calibration.RoomTransform`. The datagram has no timestamp: the time of
  arrival is used.
* ``sim``: the simulator, see :mod:`catmouse.turret.sim_source` (imports the env lazily).

Sources may also implement ``on_dot(now, dot, laser_on)`` (told where the dot really is, for
simulated cats), ``cat_state(cat_id) -> dict | None`` (tiredness, interest, engaged, for the log),
``finished`` (no more data will come) and ``close()``.
"""

from __future__ import annotations

import json
import math
import socket
import struct
from pathlib import Path
from typing import Protocol, Sequence

import numpy as np

from catmouse.turret.calibration import RoomTransform
from catmouse.turret.safety import CatFix

__all__ = ["CatSource", "ReplaySource", "UdpSource", "ViveSource", "parse_json_fix", "parse_vive_datagram",
           "VIVE_FORMAT", "MAX_DATAGRAM"]

VIVE_FORMAT = "d" * 7  # native byte order, as udp_emitter.py packs it
MAX_DATAGRAM = 2048
_JSON_KEYS = frozenset({"t", "x", "y", "id", "heading"})


class CatSource(Protocol):
    def read(self, now: float) -> list[CatFix]: ...


def _cat_id(v, default: str) -> str | None:
    if v is None:
        return default
    if isinstance(v, bool):
        return None
    if isinstance(v, int) and v >= 0:
        return f"cat_{v}"
    if isinstance(v, str) and 0 < len(v) <= 32:
        return v
    return None


def parse_json_fix(data: bytes, received: float, default_id: str = "cat_0") -> CatFix:
    """One UDP JSON datagram → a :class:`CatFix` (with ``problem`` set when it is not a valid fix)."""
    def bad(why: str) -> CatFix:
        return CatFix(default_id, math.nan, math.nan, math.nan, received, problem=why)

    if len(data) > MAX_DATAGRAM:
        return bad(f"datagram of {len(data)} bytes is too long")
    try:
        obj = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return bad(f"not a JSON datagram: {data[:40]!r}")
    if not isinstance(obj, dict):
        return bad(f"JSON datagram is not an object: {type(obj).__name__}")
    unknown = set(obj) - _JSON_KEYS
    if unknown:
        return bad(f"unknown key {sorted(unknown)[0]!r} in datagram")
    cid = _cat_id(obj.get("id"), default_id)
    if cid is None:
        return bad(f"bad cat id {obj.get('id')!r}")
    vals = []
    for k in ("t", "x", "y"):
        v = obj.get(k)
        if v is None:
            return CatFix(cid, math.nan, math.nan, math.nan, received, problem=f"missing {k!r}")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return CatFix(cid, math.nan, math.nan, math.nan, received,
                          problem=f"{k!r} is not a number: {v!r}"[:80])
        try:
            vals.append(float(v))
        except OverflowError:
            return CatFix(cid, math.nan, math.nan, math.nan, received, problem=f"{k!r} is too large")
    heading = obj.get("heading")
    if heading is not None:
        if isinstance(heading, bool) or not isinstance(heading, (int, float)):
            return CatFix(cid, math.nan, math.nan, math.nan, received,
                          problem=f"'heading' is not a number: {heading!r}"[:80])
        try:
            heading = float(heading)
        except OverflowError:
            return CatFix(cid, math.nan, math.nan, math.nan, received, problem="'heading' is too large")
    # non-finite numbers (json accepts NaN/Infinity) pass through: the safety layer stops on them
    return CatFix(cid, vals[0], vals[1], vals[2], received, heading)


def parse_vive_datagram(data: bytes, received: float, transform: RoomTransform,
                        cat_id: str = "cat_0") -> CatFix:
    """One ``udp_emitter.py`` datagram (7 native doubles) → a room-frame :class:`CatFix`."""
    size = struct.calcsize(VIVE_FORMAT)
    if len(data) != size:
        return CatFix(cat_id, math.nan, math.nan, math.nan, received,
                      problem=f"vive datagram of {len(data)} bytes, expected {size}")
    x, y, z, qw, qx, qy, qz = struct.unpack(VIVE_FORMAT, data)
    vals = (x, y, z, qw, qx, qy, qz)
    if not all(math.isfinite(v) for v in vals):
        return CatFix(cat_id, received, math.nan, math.nan, received)  # non-finite: the safety layer stops
    qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if not 0.9 <= qn <= 1.1:
        return CatFix(cat_id, math.nan, math.nan, math.nan, received,
                      problem=f"tracker reports no valid pose (quaternion norm {qn:.3g})")
    rx, ry, _h = transform.apply(x, y, z)
    return CatFix(cat_id, received, rx, ry, received)


class _UdpBase:
    def __init__(self, port: int, host: str = "127.0.0.1", max_per_read: int = 256) -> None:
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"UDP port must be an integer in 0..65535, got {port!r}")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError as e:
            self.sock.close()
            raise ValueError(f"cannot listen on UDP {host}:{port}: {e}") from None
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.max_per_read = max_per_read
        self.finished = False

    def _drain(self) -> list[bytes]:
        out = []
        for _ in range(self.max_per_read):
            try:
                data, _addr = self.sock.recvfrom(MAX_DATAGRAM + 1)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            out.append(data)
        return out

    def close(self) -> None:
        self.sock.close()


class UdpSource(_UdpBase):
    """JSON fixes over UDP (see the module docstring)."""

    def __init__(self, port: int, host: str = "127.0.0.1", default_id: str = "cat_0",
                 max_per_read: int = 256) -> None:
        super().__init__(port, host, max_per_read)
        self.default_id = default_id

    def read(self, now: float) -> list[CatFix]:
        return [parse_json_fix(d, now, self.default_id) for d in self._drain()]


class ViveSource(_UdpBase):
    """triad_openvr ``udp_emitter.py`` datagrams (see the module docstring)."""

    def __init__(self, port: int, transform: RoomTransform | None, host: str = "127.0.0.1",
                 cat_id: str = "cat_0", max_per_read: int = 256) -> None:
        if transform is None:
            raise ValueError("vive: the calibration has no room_transform (SteamVR -> room); fit one with "
                             "catmouse.turret.calibration.fit_room_transform and save it in the calibration")
        super().__init__(port, host, max_per_read)
        self.transform, self.cat_id = transform, cat_id

    def read(self, now: float) -> list[CatFix]:
        return [parse_vive_datagram(d, now, self.transform, self.cat_id) for d in self._drain()]


class ReplaySource:
    """The cats of a recorded session log, replayed in the log's time from the first ``read``.

    Each read returns, per cat, the latest row whose ``t`` has passed (a fix only when the row
    is new). :attr:`finished` turns true after the last row.
    """

    def __init__(self, path: str | Path, cat_ids: Sequence[str] | None = None) -> None:
        from catmouse.data.sessionlog import read_session

        log = read_session(path)
        names = [c[: -len("_x")] for c in log.columns if c.startswith("cat_") and c.endswith("_x")]
        if cat_ids is None:
            cat_ids = names
        missing = [c for c in cat_ids if c not in names]
        if missing or not cat_ids:
            raise ValueError(f"replay: {path} has no columns for cat {missing[0] if missing else '(any)'!r}")
        self.cat_ids = tuple(cat_ids)
        self.t = log.column("t")
        if len(self.t) == 0:
            raise ValueError(f"replay: {path} has no rows")
        if np.any(np.diff(self.t) <= 0):
            i = int(np.flatnonzero(np.diff(self.t) <= 0)[0]) + 2
            raise ValueError(f"replay: {path}: column 't' does not increase at row {i}")
        self.xy = {c: (log.column(f"{c}_x"), log.column(f"{c}_y")) for c in self.cat_ids}
        self.state = {c: {k: log.column(f"{c}_{k}") for k in ("tiredness", "interest", "engaged")
                          if f"{c}_{k}" in log.columns} for c in self.cat_ids}
        self._t0: float | None = None
        self._i = -1
        self.finished = False

    def read(self, now: float) -> list[CatFix]:
        if self._t0 is None:
            self._t0 = now - float(self.t[0])
        i = int(np.searchsorted(self.t, now - self._t0, side="right")) - 1
        if i >= len(self.t) - 1 and now - self._t0 > float(self.t[-1]):
            self.finished = True
        if i <= self._i or i < 0:
            return []
        self._i = i
        t = float(self.t[i])
        return [CatFix(c, t, float(self.xy[c][0][i]), float(self.xy[c][1][i]), now) for c in self.cat_ids]

    def cat_state(self, cat_id: str) -> dict | None:
        st = self.state.get(cat_id)
        if not st or self._i < 0:
            return None
        return {k: float(v[self._i]) for k, v in st.items()}
