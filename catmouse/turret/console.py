"""The turret's web console: ``python -m catmouse.turret console``.

A local web page for a turret session, on any backend the runtime takes (``sim`` included), with
the same policy, calibration and cat-source options as ``run``. The page shows a live floor map
(arena, prohibited zones, the cats, their head keep-out circles, the dot and trails), the laser
state and the safety interventions in force, the session time and the rest time; it has start and
stop controls, an emergency stop, and calibration by clicks.

How it is built:

* :class:`Console` is the one source of state. Sessions run on the thread that calls
  :meth:`Console.serve_sessions` (the main thread, so the runtime's signal handlers work), one
  :class:`~catmouse.turret.runtime.TurretRuntime` at a time, built by the ``make_runtime``
  function the command line gives it. Each tick the runtime hands it a
  :class:`~catmouse.turret.runtime.TickView` (stored, nothing else: the loop pays for one object).
* :func:`make_app` is the web layer (FastAPI, served by uvicorn on a background thread by
  :class:`ConsoleServer`). The page only sends requests; the state goes to every connected page
  from the same :meth:`Console.snapshot` over server-sent events (``/api/events``), so two pages
  show the same thing.
* Nothing here talks to the servos. Start, stop and aim go through the runtime, whose every tick
  passes the safety layer; the emergency stop latches the runtime's safety layer
  (:meth:`TurretRuntime.estop`) and stays latched — across sessions too — until ``POST
  /api/reset`` (the page's Reset button) clears it.
* Calibration: between sessions, a click on the map starts an *aim session* (the runtime with
  :class:`~catmouse.turret.policies.AimPolicy`, through the safety layer, logged like any
  session) that moves the dot there; jog buttons nudge the servo angles. With the dot on a floor
  mark, "record pair" stores the commanded angles and the mark's coordinates; "fit" runs
  :func:`~catmouse.turret.calibration.fit_calibration` on the pairs and shows the residual; "save"
  writes the calibration file and the pairs as the CSV that ``python -m catmouse.turret calibrate``
  reads (the same command on that CSV writes the same file). An aim session ends
  :data:`AIM_HOLD_S` after the last aim command, so a lost page does not leave the laser on.
* Access: loopback only by default. On any other address every state-changing request (``POST``
  and ``DELETE``) must carry the token printed at start in the ``X-Console-Token`` header (the page
  takes it from its URL's ``?token=``); requests without it get 401 and are logged.
* Bad requests (a NaN, a point off the floor, an unknown field, a command that does not fit the
  state) get a 4xx whose message names the field or the reason; nothing reaches the servos.
"""

# No `from __future__ import annotations` here: FastAPI reads the handlers' annotations, which name
# classes local to make_app.
import asyncio
import csv
import io
import ipaddress
import json
import logging
import os
import queue
import secrets
import socket
import threading
import time
from collections import deque
from pathlib import Path
from typing import Callable

from catmouse.config import jsonable
from catmouse.data.atomic import write_text_atomic
from catmouse.turret.calibration import Calibration, CalibrationError, fit_calibration, save_calibration
from catmouse.turret.policies import AimPolicy
from catmouse.turret.runtime import TickView

__all__ = ["AIM_HOLD_S", "Console", "ConsoleConflict", "ConsoleServer", "make_app", "is_loopback", "pairs_csv_path"]

log = logging.getLogger("catmouse.turret.console")

AIM_HOLD_S = 30.0
"""An aim session ends this long (s) after the last aim, jog or pair command."""

STATIC = Path(__file__).with_name("console_static")


class ConsoleConflict(Exception):
    """A command that does not fit the console's state (HTTP 409), e.g. aiming during a session."""


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def pairs_csv_path(calibration_out: str | os.PathLike) -> Path:
    """Where the console writes the recorded pairs next to the calibration file it saves."""
    p = Path(calibration_out)
    return p.with_name(p.stem + "_pairs.csv")


class Console:
    """The console's state and commands (thread-safe), and the session loop.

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
        self.static_info = dict(static or {})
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

    # -- bookkeeping --------------------------------------------------------------------------
    def _changed(self) -> None:
        self._seq += 1

    def event(self, text: str, level: int = logging.INFO) -> None:
        log.log(level, "console: %s", text)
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
                raise ConsoleConflict(f"cannot start: the emergency stop is latched ({self.latched}); reset it first")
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

    def aim(self, x: float, y: float) -> None:
        """Move the dot to the floor point ``(x, y)`` (an aim session, started if none runs)."""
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
        with self._lock:
            v = self._view
            if self.mode != "aim" or v is None:
                raise ConsoleConflict("jog needs an aim session: click the map first")
            cal = self.runtime.cal
            p = cal.floor_point(v.pan + dpan, v.tilt + dtilt)
            if p is None:
                raise ValueError(f"jog to pan {v.pan + dpan:.2f}, tilt {v.tilt + dtilt:.2f}: the beam misses the floor")
            self.aim_policy.point = p
            self._aim_last = self.clock()
            self._changed()
            return p

    def record_pair(self, x: float, y: float) -> tuple[float, float, float, float]:
        """Store (commanded pan, tilt, mark x, mark y): the dot sits on the floor mark at ``(x, y)``."""
        with self._lock:
            v = self._view
            if self.mode != "aim" or v is None:
                raise ConsoleConflict("record a pair in an aim session: click the map to aim the dot first")
            if not v.settled:
                raise ConsoleConflict("the servos are still moving: wait until the dot stops")
            pair = (float(v.pan), float(v.tilt), float(x), float(y))
            self.pairs.append(pair)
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
        with self._lock:
            pairs = list(self.pairs)
        cal = fit_calibration([p[:2] for p in pairs], [p[2:] for p in pairs], self.initial, level=quick)
        with self._lock:
            self.fitted = cal
            self._changed()
        self.event(f"fit of {len(pairs)} pairs ({cal.fit.method}): rms {cal.fit.rms_m * 1000:.1f} mm, "
                   f"max {cal.fit.max_m * 1000:.1f} mm")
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
        """Run the sessions the page asks for, one at a time, until ``stop`` is set, a session
        ends on a signal (Ctrl-C, SIGTERM), or ``max_sessions`` have run."""
        n = 0
        while not stop.is_set() and (max_sessions is None or n < max_sessions):
            try:
                mode = self._queue.get(timeout=0.1)
            except queue.Empty:
                continue
            n += 1
            if self._run_one(mode).startswith("signal_"):
                return

    def _run_one(self, mode: str) -> str:
        """Run one session; its end reason."""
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
            self.event(f"{mode} session could not start: {type(e).__name__}: {e}", logging.ERROR)
            return "not_started"
        self.event(f"{mode} session started" + (f", log {rt.log_path}" if rt.log_path else ""))
        summary, error = None, None
        try:
            summary = rt.run()
        except Exception as e:  # the runtime has turned the laser off and closed the backend
            error = f"{type(e).__name__}: {e}"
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
                "latched": self.latched or (self.runtime.safety.latched if self.runtime is not None else None),
                "tick": tick,
                "aim_point": self.aim_policy.point if self.mode == "aim" else None,
                "calibration": {"pairs": [list(p) for p in self.pairs], "fit": fit, "saved": self.saved,
                                "in_use": self.calibration.fit.to_dict() if self.calibration.fit else None},
                "sessions": self.sessions[-10:],
                "events": list(self.events),
            }

    def snapshot_json(self) -> tuple[int, str]:
        """The snapshot as JSON, encoded once per state change whichever page asks."""
        seq = self._seq
        with self._lock:
            if seq != self._snap_seq:
                # jsonable: an infinite fit residual (a pair whose beam misses the floor) is "inf",
                # not a value that strict JSON refuses
                self._snap_seq, self._snap = seq, json.dumps(jsonable(self.snapshot()), allow_nan=False)
            return self._snap_seq, self._snap


# ------------------------------------------------------------------------------------------------
# The web layer
# ------------------------------------------------------------------------------------------------


def make_app(console: Console, token: str | None = None, push_hz: float = 10.0):
    """The FastAPI app over ``console``; with ``token``, state-changing requests must carry it."""
    from fastapi import Depends, FastAPI, HTTPException, Request
    from fastapi.exceptions import RequestValidationError
    from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse
    from pydantic import BaseModel, ConfigDict, Field

    app = FastAPI(title="catmouse turret console", docs_url=None, redoc_url=None)
    app.state.closing = threading.Event()  # set by ConsoleServer.stop: the event streams end
    w, h = console.calibration.arena.width, console.calibration.arena.height

    class Body(BaseModel):
        model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)

    class Empty(Body):
        pass

    class Point(Body):
        x: float = Field(description="floor x (m), 0..room width")
        y: float = Field(description="floor y (m), 0..room height")

    class Jog(Body):
        dpan: float = Field(0.0, ge=-10.0, le=10.0, description="servo degrees")
        dtilt: float = Field(0.0, ge=-10.0, le=10.0, description="servo degrees")

    class Fit(Body):
        quick: bool = False

    def on_floor(p: Point) -> Point:
        for name, v, hi in (("x", p.x, w), ("y", p.y, h)):
            if not 0.0 <= v <= hi:
                raise HTTPException(422, {"field": name, "error": f"{name}={v!r} is off the floor (0..{hi} m)"})
        return p

    def authorised(request: Request) -> None:
        if token is None:
            return
        got = request.headers.get("x-console-token", "")
        if not secrets.compare_digest(got.encode(), token.encode()):
            who = request.client.host if request.client else "?"
            console.event(f"refused {request.method} {request.url.path} from {who}: "
                          f"{'wrong' if got else 'no'} token", logging.WARNING)
            raise HTTPException(401, {"field": "X-Console-Token", "error": "missing or wrong console token "
                                      "(the one printed when the console started)"})

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError):
        errs = exc.errors()
        fields = [".".join(str(p) for p in e["loc"] if p != "body") or "body" for e in errs]
        msg = "; ".join(f"{f}: {e['msg']}" for f, e in zip(fields, errs))
        return JSONResponse({"detail": {"field": fields[0] if fields else "body", "error": msg}}, status_code=422)

    @app.exception_handler(ConsoleConflict)
    async def conflict(request: Request, exc: ConsoleConflict):
        return JSONResponse({"detail": {"error": str(exc)}}, status_code=409)

    @app.exception_handler(ValueError)
    async def bad_value(request: Request, exc: ValueError):  # CalibrationError and jogs off the floor
        return JSONResponse({"detail": {"error": str(exc)}}, status_code=422)

    guard = [Depends(authorised)]

    @app.get("/")
    def index():
        return FileResponse(STATIC / "index.html", media_type="text/html")

    @app.get("/api/static")
    def static():
        return {**console.static_info, "token_required": token is not None}

    @app.get("/api/state")
    def state():
        return Response(console.snapshot_json()[1], media_type="application/json")

    @app.get("/api/events")
    async def events(request: Request):
        async def stream():
            last = -1
            while not app.state.closing.is_set() and not await request.is_disconnected():
                seq, text = console.snapshot_json()
                if seq != last:
                    last = seq
                    yield f"data: {text}\n\n"
                await asyncio.sleep(1.0 / push_hz)

        return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})

    @app.post("/api/start", dependencies=guard)
    def start(body: Empty | None = None):
        console.start()
        return {"ok": True}

    @app.post("/api/stop", dependencies=guard)
    def stop(body: Empty | None = None):
        console.stop()
        return {"ok": True}

    @app.post("/api/estop", dependencies=guard)
    def estop(body: Empty | None = None):
        console.estop()
        return {"ok": True, "latched": console.latched}

    @app.post("/api/reset", dependencies=guard)
    def reset(body: Empty | None = None):
        console.reset()
        return {"ok": True}

    @app.post("/api/aim", dependencies=guard)
    def aim(p: Point):
        on_floor(p)
        console.aim(p.x, p.y)
        return {"ok": True, "point": [p.x, p.y]}

    @app.post("/api/jog", dependencies=guard)
    def jog(j: Jog):
        return {"ok": True, "point": list(console.jog(j.dpan, j.dtilt))}

    @app.post("/api/pairs", dependencies=guard)
    def pair(p: Point):
        on_floor(p)
        return {"ok": True, "pair": list(console.record_pair(p.x, p.y)), "count": len(console.pairs)}

    @app.delete("/api/pairs", dependencies=guard)
    def clear_pairs():
        console.clear_pairs()
        return {"ok": True}

    @app.post("/api/fit", dependencies=guard)
    def fit(f: Fit):
        try:
            return {"ok": True, "fit": console.fit(f.quick)}
        except CalibrationError as e:
            raise HTTPException(422, {"field": "pairs", "error": str(e)}) from None

    @app.post("/api/save", dependencies=guard)
    def save(body: Empty | None = None):
        return {"ok": True, **console.save()}

    return app


class ConsoleServer:
    """uvicorn serving ``app`` on a background thread; ``port`` 0 picks a free port."""

    def __init__(self, app, host: str = "127.0.0.1", port: int = 8765) -> None:
        import uvicorn

        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind((host, port))
        except (OSError, OverflowError) as e:
            self.sock.close()
            raise ValueError(f"cannot listen on {host}:{port}: {e}") from None
        self.host, self.port = host, self.sock.getsockname()[1]
        self.app = app
        self.server = uvicorn.Server(uvicorn.Config(app, log_level="warning", timeout_graceful_shutdown=1,
                                                    access_log=False))
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]},
                                       name="turret-console-http", daemon=True)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self, timeout: float = 10.0) -> None:
        self.thread.start()
        end = time.monotonic() + timeout
        while not self.server.started:
            if time.monotonic() > end or not self.thread.is_alive():
                raise RuntimeError(f"the console's web server did not start on {self.url}")
            time.sleep(0.02)

    def stop(self) -> None:
        closing = getattr(self.app.state, "closing", None)
        if closing is not None:
            closing.set()
        self.server.should_exit = True
        self.thread.join(timeout=5.0)
        self.sock.close()


def new_token() -> str:
    return secrets.token_urlsafe(18)
