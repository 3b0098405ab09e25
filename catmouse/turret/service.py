"""The turret's runtime service: the sessions, the e-stop latch and calibration, in their own process.

``python -m catmouse.turret console`` runs two processes:

* **this one**, the runtime process: :class:`TurretService` runs the sessions on its main thread
  (one :class:`~catmouse.turret.runtime.TurretRuntime` at a time, 50 Hz, with the safety layer,
  the backend, the host watchdog and the signal handlers), and holds the console's state: the
  e-stop latch, aim sessions, jog, the calibration pairs, fit and save;
* **the web process** (:mod:`catmouse.turret.console`, FastAPI on uvicorn), a client of this
  one over two local pipes carrying a small typed message set (:data:`OPS`). The web process
  never touches the runtime; what it does (a huge body, a slow parse, hundreds of clients, a
  crash) cannot delay a tick.

``python -m catmouse.turret run`` runs its one session through the same :meth:`TurretService.run_one`.

The channel: each message is one JSON object ``{"op": NAME, ...fields}`` of at most
:data:`MAX_MESSAGE` bytes (``recv_bytes(maxlength=...)``; JSON, never pickle, so a message cannot
carry code), checked against :data:`OPS` (an unknown op or field, a missing field or one of the
wrong type is an error reply naming it). Every reply is ``{"ok": bool, "data": ..., "error":
{"kind", "field", "message"} | null}``; ``kind`` is ``invalid`` (a bad message or value),
``conflict`` (a command that does not fit the state) or ``calibration`` (a fit or save refused).
Two pipes, so that a slow calibration fit never queues an e-stop behind it: :data:`SLOW_OPS` go
on the second.

When the web process goes away (its pipes close), the service ends the running session (laser
off, servos home) and :meth:`TurretService.serve_sessions` returns; the ``console`` command then
exits with status 1.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import queue
import threading
import time
from collections import deque
from pathlib import Path
from typing import Callable

from catmouse.core.config import jsonable
from catmouse.data.atomic import write_text_atomic
from catmouse.turret.calibration import Calibration, CalibrationError, fit_calibration, save_calibration
from catmouse.turret.policies import AimPolicy
from catmouse.turret.runtime import TickView

__all__ = ["AIM_HOLD_S", "MAX_MESSAGE", "OPS", "SLOW_OPS", "ConsoleConflict", "TurretService",
           "check_message", "pairs_csv_path"]

log = logging.getLogger("catmouse.turret.service")

AIM_HOLD_S = 30.0
"""An aim session ends this long (s) after the last aim, jog or pair command."""

MAX_MESSAGE = 4096
"""The largest request (bytes) the service reads from the channel."""

MAX_JOG_DEG = 10.0

OPS: dict[str, dict[str, type]] = {
    "static": {},
    "snapshot": {"since": int},
    "start": {},
    "stop": {},
    "estop": {},
    "reset": {},
    "aim": {"x": float, "y": float},
    "jog": {"dpan": float, "dtilt": float},
    "pair": {"x": float, "y": float},
    "clear_pairs": {},
    "fit": {"quick": bool},
    "save": {},
}
"""The channel's message set: each op and its fields (all required) with their types."""

SLOW_OPS = frozenset({"fit", "save"})
"""Ops that may take a while (a full calibration fit, a file write): served on the second pipe."""


class ConsoleConflict(Exception):
    """A command that does not fit the console's state (HTTP 409), e.g. aiming during a session."""


class MessageError(ValueError):
    """A channel message that does not fit :data:`OPS`; ``field`` names the part that is wrong."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


def pairs_csv_path(calibration_out: str | os.PathLike) -> Path:
    """Where the console writes the recorded pairs next to the calibration file it saves."""
    p = Path(calibration_out)
    return p.with_name(p.stem + "_pairs.csv")


def check_message(msg) -> tuple[str, dict]:
    """``(op, fields)`` of a decoded channel message, or :class:`MessageError` naming what is wrong."""
    if not isinstance(msg, dict):
        raise MessageError("message", f"a message must be a JSON object, got {type(msg).__name__}")
    op = msg.get("op")
    if not isinstance(op, str) or op not in OPS:
        raise MessageError("op", f"unknown op {op!r}; one of {sorted(OPS)}")
    spec = OPS[op]
    extra = sorted(set(msg) - set(spec) - {"op"})
    if extra:
        raise MessageError(extra[0], f"{op}: unknown field {extra[0]!r}; its fields are {sorted(spec)}")
    fields = {}
    for name, kind in spec.items():
        if name not in msg:
            raise MessageError(name, f"{op}: missing field {name!r}")
        v = msg[name]
        if kind is float:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise MessageError(name, f"{op}: {name} must be a finite number, got {v!r}")
            v = float(v)
        elif kind is int:
            if isinstance(v, bool) or not isinstance(v, int):
                raise MessageError(name, f"{op}: {name} must be an integer, got {v!r}")
        elif kind is bool and not isinstance(v, bool):
            raise MessageError(name, f"{op}: {name} must be true or false, got {v!r}")
        fields[name] = v
    return op, fields


class TurretService:
    """The console's state and commands (thread-safe), the session loop, and the channel.

    Args:
        make_runtime: ``make_runtime(mode, policy, calibration, on_tick) -> TurretRuntime`` builds
            one session: ``mode`` is ``"play"`` (``policy`` None: the command line's policy) or
            ``"aim"`` (``policy`` the console's :class:`AimPolicy`).
        calibration: the calibration sessions run with (play and aim; aim sessions also run on
            an unfitted guess).
        initial: the guess every calibration fit starts from (``--calibration``, or the simulated
            turret's), so that ``calibrate PAIRS --initial`` that file writes what "save" wrote.
        calibration_out: where "save" writes the fitted calibration (and its pairs CSV).
        max_residual_m: a saved fit at most this good becomes the sessions' calibration.
        clock: the runtime's clock function (for the times of commands).
        static: what the page shows of the setup (arena, zones, turret, options), as given.
    """

    def __init__(self, make_runtime: Callable, calibration: Calibration, initial: Calibration,
                 calibration_out: str | os.PathLike, *, max_residual_m: float = 0.05,
                 clock: Callable[[], float] = time.perf_counter, static: dict | None = None) -> None:
        self._make_runtime = make_runtime
        self.calibration, self.initial = calibration, initial
        self.calibration_out = Path(calibration_out)
        self.max_residual_m = float(max_residual_m)
        self.clock = clock
        arena = calibration.arena
        self.static_info = {"arena": [arena.width, arena.height], **dict(static or {})}
        self.aim_policy = AimPolicy()
        self._lock = threading.RLock()
        self._queue: queue.Queue[str] = queue.Queue()
        self.mode = "idle"  # idle | starting | play | aim
        self.runtime = None
        self.latched: str | None = None
        self._view: TickView | None = None
        self._seq = 0
        self._snap_seq, self._snap = -1, ""
        self._aim_last = 0.0
        self.pairs: list[tuple[float, float, float, float]] = []
        self.fitted: Calibration | None = None
        self.saved: str | None = None
        self.sessions: list[dict] = []
        self.last_summary = None  # the RunSummary of the last session that ran to its end
        self.events: deque = deque(maxlen=30)
        self.web_lost = threading.Event()  # set when the web process's channel closed
        self._detaching = False

    # -- bookkeeping --------------------------------------------------------------------------
    def _changed(self) -> None:
        self._seq += 1

    def event(self, text: str, level: int = logging.INFO) -> None:
        """Log ``text`` and add it to the page's event list (the last 30)."""
        log.log(level, "turret service: %s", text)
        with self._lock:
            self.events.append({"wall": time.time(), "text": text})
            self._changed()

    def on_tick(self, view: TickView) -> None:
        """The runtime's per-tick hook (on the loop's thread): store the view, end a held aim."""
        self._view = view
        self._seq += 1
        if self.mode == "aim" and self.clock() - self._aim_last > AIM_HOLD_S and self.runtime is not None:
            self.runtime.request_stop("aim_hold_timeout")

    # -- commands -----------------------------------------------------------------------------
    def start(self) -> None:
        with self._lock:
            if self.mode != "idle":
                raise ConsoleConflict(f"cannot start: a {self.mode} session is running; stop it first")
            if self.latched:
                raise ConsoleConflict(f"cannot start: the emergency stop is latched ({self.latched}); "
                                      "reset it first")
            self.mode = "starting"
            self._queue.put("play")
            self._changed()
        self.event("start requested")

    def stop(self) -> None:
        with self._lock:
            if self.runtime is None:
                raise ConsoleConflict("no session is running")
            self.runtime.request_stop("console_stop")
        self.event("stop requested")

    def estop(self) -> None:
        """Latch the emergency stop: the running session's next tick has the laser off, and no
        tick has it on until :meth:`reset`, in this session or the next."""
        with self._lock:
            self.latched = "estop:console"
            if self.runtime is not None:
                self.runtime.estop("console")
            t = self.clock()
            self._changed()
        self.event(f"EMERGENCY STOP latched (clock {t:.3f})", logging.WARNING)

    def reset(self) -> None:
        with self._lock:
            was = self.latched
            if self.runtime is not None:
                was = was or self.runtime.safety.latched
                self.runtime.safety.reset()
            self.latched = None
            self._changed()
        self.event(f"reset (cleared {was})" if was else "reset (nothing latched)")

    def _on_floor(self, x: float, y: float) -> None:
        w, h = self.static_info["arena"]
        for name, v, hi in (("x", x, w), ("y", y, h)):
            if not 0.0 <= v <= hi:
                raise MessageError(name, f"{name}={v!r} is off the floor (0..{hi} m)")

    def aim(self, x: float, y: float) -> None:
        """Move the dot to the floor point ``(x, y)`` (an aim session, started if none runs)."""
        self._on_floor(x, y)
        with self._lock:
            if self.mode in ("play", "starting"):
                raise ConsoleConflict("cannot aim during a play session: stop it first")
            self.aim_policy.point = (float(x), float(y))
            self._aim_last = self.clock()
            if self.mode == "idle":
                self.mode = "starting"
                self._queue.put("aim")
            self._changed()

    def jog(self, dpan: float, dtilt: float) -> tuple[float, float]:
        """Nudge the aim by servo degrees: the new aim point is where the current calibration puts
        the commanded angles plus the nudge."""
        for name, v in (("dpan", dpan), ("dtilt", dtilt)):
            if not -MAX_JOG_DEG <= v <= MAX_JOG_DEG:
                raise MessageError(name, f"{name}={v!r}: a jog is at most {MAX_JOG_DEG}°")
        with self._lock:
            v = self._view
            if self.mode != "aim" or v is None:
                raise ConsoleConflict("jog needs an aim session: click the map first")
            cal = self.runtime.cal
            p = cal.floor_point(v.pan + dpan, v.tilt + dtilt)
            if p is None:
                raise ValueError(f"jog to pan {v.pan + dpan:.2f}, tilt {v.tilt + dtilt:.2f}: the beam "
                                 "misses the floor")
            self.aim_policy.point = p
            self._aim_last = self.clock()
            self._changed()
            return p

    def record_pair(self, x: float, y: float) -> tuple[float, float, float, float]:
        """Store (commanded pan, tilt, mark x, mark y): the dot sits on the floor mark at ``(x, y)``."""
        self._on_floor(x, y)
        with self._lock:
            v = self._view
            if self.mode != "aim" or v is None:
                raise ConsoleConflict("record a pair in an aim session: click the map to aim the dot first")
            if not v.settled:
                raise ConsoleConflict("the servos are still moving: wait until the dot stops")
            pair = (float(v.pan), float(v.tilt), float(x), float(y))
            self.pairs.append(pair)
            self.fitted = None  # a fit of the earlier pairs is not a fit of these
            self._aim_last = self.clock()
            self._changed()
        self.event(f"pair {len(self.pairs)}: pan {pair[0]:.2f} tilt {pair[1]:.2f} -> ({x:.3f}, {y:.3f}) m")
        return pair

    def clear_pairs(self) -> None:
        with self._lock:
            self.pairs.clear()
            self.fitted = None
            self._changed()
        self.event("pairs cleared")

    def fit(self, quick: bool) -> dict:
        """Fit the recorded pairs (:class:`CalibrationError` when they cannot be fitted; then there
        is nothing to save until a fit succeeds)."""
        with self._lock:
            pairs = list(self.pairs)
            self.fitted = None
            self._changed()
        cal = fit_calibration([p[:2] for p in pairs], [p[2:] for p in pairs], self.initial, level=quick)
        with self._lock:
            if list(self.pairs) != pairs:
                raise ConsoleConflict("the pairs changed during the fit: fit again")
            self.fitted = cal
            self._changed()
        promise = cal.fit.floor_error_m
        self.event(f"fit of {len(pairs)} pairs ({cal.fit.method}): rms {cal.fit.rms_m * 1000:.1f} mm, "
                   f"max {cal.fit.max_m * 1000:.1f} mm"
                   + ("" if promise is None else f", worst floor error {promise * 100:.1f} cm"))
        return cal.fit.to_dict()

    def save(self) -> dict:
        """Write the fitted calibration and its pairs CSV; a fit within ``max_residual_m`` becomes
        the calibration of the sessions that follow."""
        with self._lock:
            if self.fitted is None:
                raise ConsoleConflict("nothing to save: fit the pairs first")
            cal, pairs = self.fitted, list(self.pairs)
            out = self.calibration_out
            out.parent.mkdir(parents=True, exist_ok=True)
            buf = io.StringIO()
            w = csv.writer(buf, lineterminator="\n")
            w.writerow(["pan", "tilt", "x", "y"])
            w.writerows([[repr(v) for v in p] for p in pairs])
            write_text_atomic(pairs_csv_path(out), buf.getvalue())
            save_calibration(cal, out)
            self.saved = str(out)
            used = cal.fit.rms_m <= self.max_residual_m
            if used:
                self.calibration = cal
            self._changed()
        self.event(f"saved {out} and {pairs_csv_path(out).name}"
                   + ("; sessions now use it" if used else "; residual too large to run with"))
        return {"calibration": str(out), "pairs": str(pairs_csv_path(out)), "in_use": used}

    # -- the session loop ---------------------------------------------------------------------
    def serve_sessions(self, stop: threading.Event, max_sessions: int | None = None) -> None:
        """Run the sessions the page asks for, one at a time, until ``stop`` is set, the web
        process goes away, a session ends on a signal (Ctrl-C, SIGTERM), or ``max_sessions`` have run."""
        n = 0
        while not stop.is_set() and not self.web_lost.is_set() and (max_sessions is None or n < max_sessions):
            try:
                mode = self._queue.get(timeout=0.1)
            except queue.Empty:
                continue
            n += 1
            if self.run_one(mode).startswith("signal_"):
                return

    def run_one(self, mode: str, *, raise_errors: bool = False) -> str:
        """Run one session (``play`` or ``aim``) on this thread; its end reason. With
        ``raise_errors`` a session that cannot start or fails raises (``run`` does)."""
        try:
            with self._lock:
                rt = self._make_runtime(mode, self.aim_policy if mode == "aim" else None, self.calibration,
                                        self.on_tick)
                if self.latched:
                    rt.safety.estop(self.latched.split(":", 1)[-1])
                self.runtime, self.mode, self._view = rt, mode, None
                self._aim_last = self.clock()
                self._changed()
        except Exception as e:
            with self._lock:
                self.mode = "idle"
            if raise_errors:  # the caller reports it
                raise
            self.event(f"{mode} session could not start: {type(e).__name__}: {e}", logging.ERROR)
            return "not_started"
        self.event(f"{mode} session started" + (f", log {rt.log_path}" if rt.log_path else ""))
        if self.web_lost.is_set():  # lost while it was being built
            rt.request_stop("web_process_exit")
        summary, error = None, None
        try:
            summary = rt.run()
        except Exception as e:  # the runtime has turned the laser off and closed the backend
            error = f"{type(e).__name__}: {e}"
            if raise_errors:
                raise
        finally:
            self.last_summary = summary
            with self._lock:
                latched = rt.safety.latched
                if latched and latched.startswith("estop:"):
                    self.latched = self.latched or latched
                end = summary.end_reason if summary else f"error: {error}"
                self.sessions.append({"mode": mode, "end_reason": end,
                                      "log": None if summary is None else summary.log_path,
                                      "seconds": None if summary is None else summary.seconds})
                self.runtime, self.mode = None, "idle"
                self._changed()
            self.event(f"{mode} session ended: {end}", logging.ERROR if error else logging.INFO)
        return end

    # -- state for the pages ------------------------------------------------------------------
    def snapshot(self) -> dict:
        with self._lock:
            v = self._view
            tick = None
            if v is not None:
                tick = jsonable(v)
                tick["cats"] = [{"id": c, "pos": p, "tracked": tr} for c, p, tr in v.cats]
                tick["time_left"] = None if v.duration is None else max(0.0, v.duration - v.t)
            fit = None if self.fitted is None else self.fitted.fit.to_dict()
            return {
                "seq": self._seq,
                "mode": self.mode,
                "latched": self.latched or (self.runtime.safety.latched
                                            if self.runtime is not None else None),
                "tick": tick,
                "aim_point": self.aim_policy.point if self.mode == "aim" else None,
                "calibration": {"pairs": [list(p) for p in self.pairs], "fit": fit, "saved": self.saved,
                                "in_use": self.calibration.fit.to_dict() if self.calibration.fit else None},
                "sessions": self.sessions[-10:],
                "events": list(self.events),
            }

    def snapshot_json(self) -> tuple[int, str]:
        """The snapshot as JSON, encoded once per state change whoever asks."""
        seq = self._seq
        with self._lock:
            if seq != self._snap_seq:
                # jsonable: an infinite fit residual (a pair whose beam misses the floor) is "inf",
                # not a value that strict JSON refuses
                self._snap_seq, self._snap = seq, json.dumps(jsonable(self.snapshot()), allow_nan=False)
            return self._snap_seq, self._snap

    # -- the channel --------------------------------------------------------------------------
    def handle(self, msg) -> dict:
        """One decoded channel message → its reply (never raises)."""
        try:
            op, f = check_message(msg)
            if op == "static":
                data = self.static_info
            elif op == "snapshot":
                seq, text = self.snapshot_json()
                data = {"seq": seq, "text": None if seq == f["since"] else text}
            elif op == "start":
                data = self.start()
            elif op == "stop":
                data = self.stop()
            elif op == "estop":
                self.estop()
                data = {"latched": self.latched}
            elif op == "reset":
                data = self.reset()
            elif op == "aim":
                self.aim(f["x"], f["y"])
                data = {"point": [f["x"], f["y"]]}
            elif op == "jog":
                data = {"point": list(self.jog(f["dpan"], f["dtilt"]))}
            elif op == "pair":
                data = {"pair": list(self.record_pair(f["x"], f["y"])), "count": len(self.pairs)}
            elif op == "clear_pairs":
                data = self.clear_pairs()
            elif op == "fit":
                data = {"fit": self.fit(f["quick"])}
            else:  # save
                data = self.save()
            return {"ok": True, "data": data, "error": None}
        except MessageError as e:
            return _error("invalid", e.field, str(e))
        except ConsoleConflict as e:
            return _error("conflict", None, str(e))
        except CalibrationError as e:
            return _error("calibration", "pairs", str(e))
        except ValueError as e:
            return _error("invalid", None, str(e))
        except Exception as e:  # a bug here must not end the channel
            log.exception("console command failed")
            return _error("internal", None, f"{type(e).__name__}: {e}")

    def serve_channel(self, conn) -> None:
        """Answer the messages of one pipe end until it closes (run on its own thread)."""
        try:
            while True:
                raw = conn.recv_bytes(maxlength=MAX_MESSAGE)
                try:
                    msg = json.loads(raw)
                except (ValueError, UnicodeDecodeError) as e:
                    reply = _error("invalid", "message", f"not JSON: {e}")
                else:
                    reply = self.handle(msg)
                conn.send_bytes(json.dumps(jsonable(reply), allow_nan=False).encode())
        except (EOFError, OSError) as e:  # closed, or a message over MAX_MESSAGE (the stream is then lost)
            if not self._detaching:
                self._lose_web(f"{type(e).__name__}: {e}" if str(e) else type(e).__name__)
        finally:
            conn.close()

    def attach(self, *conns) -> list[threading.Thread]:
        """Serve each of ``conns`` (pipe ends to the web process) on a daemon thread."""
        self._detaching = False
        threads = [threading.Thread(target=self.serve_channel, args=(c,),
                                    name=f"turret-channel-{i}", daemon=True)
                   for i, c in enumerate(conns)]
        for t in threads:
            t.start()
        return threads

    def detach(self) -> None:
        """The web process is being stopped on purpose: its channel closing is not a loss."""
        self._detaching = True

    def _lose_web(self, why: str) -> None:
        if self.web_lost.is_set():
            return
        self.web_lost.set()
        with self._lock:
            rt = self.runtime
            if rt is not None:
                rt.request_stop("web_process_exit")
        self.event(f"the web process went away ({why}): "
                   + ("ending the session: laser off, servos home" if rt is not None
                      else "no session running"),
                   logging.ERROR)


def _error(kind: str, field: str | None, message: str) -> dict:
    return {"ok": False, "data": None, "error": {"kind": kind, "field": field, "message": message}}
