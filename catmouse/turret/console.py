"""The turret's web console: ``python -m catmouse.turret console``.

A local web page for a turret session, on any backend the runtime takes (``sim`` included), with
the same policy, calibration and cat-source options as ``run``. The page shows a live floor map
(arena, prohibited zones, the cats, their head keep-out circles, the dot and trails), the laser
state and the safety interventions in force, the session time and the rest time; it has start and
stop controls, an emergency stop, and calibration by clicks.

How it is built (two processes; see :mod:`catmouse.turret.service` for the other one):

* The runtime process (the ``console`` command itself) runs the sessions, the safety layer and
  the backend in :class:`~catmouse.turret.service.TurretService`, and holds all the state.
* The web process (:class:`WebProcess`, started with multiprocessing's ``spawn``, at a lower CPU
  priority) serves the page and the API with FastAPI on uvicorn. It is a client of the runtime
  process over two pipes (:class:`ServiceClient`); it never touches the runtime. The state goes
  to every page from one cached snapshot over server-sent events (``/api/events``), so two pages
  show the same thing and hundreds of readers cost the runtime nothing.
* In front of FastAPI, :class:`Guard` (plain ASGI) refuses what must not reach the runtime, in
  this order, before reading a byte of the body: a ``Host`` other than the bound address (or
  ``localhost`` on loopback; any IP literal on a wildcard bind) — DNS rebinding; an ``Origin``,
  when sent, other than the console's own — cross-site requests; an unknown path (404) or method
  (405); a state-changing request (``POST``/``DELETE``) without the token in ``X-Console-Token``
  (401), on loopback too; more requests than the per-client rate limit (429; an e-stop with the
  token is never limited); a ``POST`` that is not ``application/json`` (415) — a cross-site
  "simple" request; a body over :data:`BODY_LIMIT` (413, from ``Content-Length`` or counted while
  reading); a body not in within :data:`BODY_TIMEOUT_S` (408); more than :data:`MAX_EVENT_STREAMS`
  event streams (503). Refusals are counted apart (``refused`` in the snapshot, and logged at most
  once a second), not added to the page's event list.
* Bad requests past the guard (a NaN, a point off the floor, an unknown field, a command that
  does not fit the state) get a 4xx whose message names the field or the reason; the service
  checks every message again.
"""

# No `from __future__ import annotations` here: FastAPI reads the handlers' annotations, which name
# classes local to make_app.
import asyncio
import ipaddress
import json
import logging
import multiprocessing
import os
import secrets
import signal
import socket
import threading
import time
from collections import OrderedDict
from multiprocessing.connection import Pipe
from pathlib import Path

from catmouse.turret.service import AIM_HOLD_S, MAX_MESSAGE, SLOW_OPS, ConsoleConflict, pairs_csv_path

__all__ = ["AIM_HOLD_S", "BODY_LIMIT", "MAX_EVENT_STREAMS", "ConsoleConflict", "Guard", "Refusals",
           "ServiceClient", "ServiceUnavailable", "WebProcess", "connect", "is_loopback", "make_app",
           "new_token", "pairs_csv_path"]

log = logging.getLogger("catmouse.turret.console")

STATIC = Path(__file__).with_name("console_static")

BODY_LIMIT = 4096
"""The largest request body (bytes) the console reads."""
BODY_TIMEOUT_S = 5.0
"""A request body must arrive within this many seconds."""
MAX_EVENT_STREAMS = 16
"""Event-stream (``/api/events``) clients served at once; more get 503."""
RATE = (30.0, 60.0)
"""Per-client token bucket: requests a second, burst."""
MAX_CONNECTIONS = 512
"""uvicorn's ``limit_concurrency``: a backstop on open connections and tasks."""

GET_PATHS = frozenset({"/", "/api/static", "/api/state", "/api/events"})
POST_PATHS = frozenset({"/api/start", "/api/stop", "/api/estop", "/api/reset", "/api/aim", "/api/jog",
                        "/api/pairs", "/api/fit", "/api/save"})
DELETE_PATHS = frozenset({"/api/pairs"})


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    return secrets.token_urlsafe(18)


# ------------------------------------------------------------------------------------------------
# The channel to the runtime process
# ------------------------------------------------------------------------------------------------


class ServiceUnavailable(RuntimeError):
    """The runtime process did not answer (HTTP 503)."""


class ServiceClient:
    """Calls on :class:`~catmouse.turret.service.TurretService` over its two pipe ends (thread-safe)."""

    MAX_REPLY = 1 << 20

    def __init__(self, fast, slow, timeout_s: float = 5.0, slow_timeout_s: float = 120.0) -> None:
        self._ends = {False: (fast, threading.Lock(), timeout_s),
                      True: (slow, threading.Lock(), slow_timeout_s)}
        self.broken: str | None = None

    def call(self, op: str, **fields) -> dict:
        """The service's reply ``{"ok", "data", "error"}`` to ``op``; :class:`ServiceUnavailable`
        when the channel is closed or the reply is late (the channel is then given up)."""
        conn, lock, timeout = self._ends[op in SLOW_OPS]
        raw = json.dumps({"op": op, **fields}, allow_nan=False).encode()
        if len(raw) > MAX_MESSAGE:
            raise ValueError(f"{op}: message of {len(raw)} bytes is over the channel's {MAX_MESSAGE}")
        with lock:
            if self.broken:
                raise ServiceUnavailable(self.broken)
            try:
                conn.send_bytes(raw)
                if not conn.poll(timeout):
                    self.broken = f"the runtime process did not answer {op} within {timeout} s"
                    raise ServiceUnavailable(self.broken)
                return json.loads(conn.recv_bytes(maxlength=self.MAX_REPLY))
            except (EOFError, OSError) as e:
                self.broken = f"the runtime process is gone ({type(e).__name__})"
                raise ServiceUnavailable(self.broken) from None

    def close(self) -> None:
        for conn, lock, _ in self._ends.values():
            conn.close()


def connect(service) -> ServiceClient:
    """A client of ``service`` in this process (its channel served on two threads here): what the
    web process gets, for tests and in-process use."""
    fast_s, fast_c = Pipe()
    slow_s, slow_c = Pipe()
    service.attach(fast_s, slow_s)
    return ServiceClient(fast_c, slow_c)


# ------------------------------------------------------------------------------------------------
# The guard in front of the app
# ------------------------------------------------------------------------------------------------


class Refusals:
    """Counts of refused requests by status, the last one, and a log line at most once a second."""

    def __init__(self) -> None:
        self.total = 0
        self.by_status: dict[str, int] = {}
        self.last: str | None = None
        self.last_short: str | None = None
        self._logged_at = 0.0
        self._unlogged = 0

    def add(self, status: int, why: str, method: str, path: str, who: str) -> None:
        self.total += 1
        self.by_status[str(status)] = self.by_status.get(str(status), 0) + 1
        self.last = f"refused {method} {path[:80]} from {who}: {status} {why}"
        self.last_short = f"{status} {method} {path[:40]}"
        now = time.monotonic()
        if now - self._logged_at >= 1.0:
            more = f" (and {self._unlogged} more since the last line)" if self._unlogged else ""
            log.warning("console: %s%s; %d refused in all", self.last, more, self.total)
            self._logged_at, self._unlogged = now, 0
        else:
            self._unlogged += 1

    def summary(self) -> dict:
        return {"total": self.total, "by_status": dict(self.by_status), "last": self.last,
                "last_short": self.last_short}


class RateLimit:
    """A token bucket per client address (at most ``max_clients`` remembered)."""

    def __init__(self, rate: float, burst: float, max_clients: int = 256) -> None:
        self.rate, self.burst, self.max_clients = rate, burst, max_clients
        self._buckets: OrderedDict[str, tuple[float, float]] = OrderedDict()

    def allow(self, who: str) -> bool:
        now = time.monotonic()
        level, t = self._buckets.pop(who, (self.burst, now))
        level = min(self.burst, level + (now - t) * self.rate)
        ok = level >= 1.0
        self._buckets[who] = (level - 1.0 if ok else level, now)
        while len(self._buckets) > self.max_clients:
            self._buckets.popitem(last=False)
        return ok


def _split_host(value: str) -> tuple[str, int | None] | None:
    """``host[:port]`` (``[v6]:port`` too) → (host, port or None); None when malformed."""
    value = value.strip().lower()
    if value.startswith("["):
        end = value.find("]")
        if end < 0:
            return None
        host, rest = value[1:end], value[end + 1:]
        if rest and not rest.startswith(":"):
            return None
        port = rest[1:] if rest else None
    else:
        host, _, port = value.partition(":")
        port = port if ":" in value else None
    if port is not None and not port.isdigit():
        return None
    return host, None if port is None else int(port)


class Guard:
    """Plain-ASGI middleware: refuses what must not reach the app (see the module docstring) before
    reading the body, then reads the body counting bytes and refuses it past ``body_limit``."""

    def __init__(self, app, *, token: str, host: str, port: int, refusals: Refusals | None = None,
                 body_limit: int = BODY_LIMIT, max_streams: int = MAX_EVENT_STREAMS,
                 rate: tuple[float, float] = RATE) -> None:
        if not token:
            raise ValueError("the console needs a non-empty token")
        self.app, self.token = app, token.encode()
        self.host, self.port = host.lower(), int(port)
        try:
            addr = ipaddress.ip_address(self.host)
        except ValueError:
            addr = None
        self.bound = addr
        self.wildcard = addr is not None and addr.is_unspecified
        self.loopback = is_loopback(self.host)
        self.refusals = refusals or Refusals()
        self.body_limit, self.max_streams = body_limit, max_streams
        self.limiter = RateLimit(*rate)
        self.streams = 0

    def host_ok(self, value: str | None) -> bool:
        if value is None:
            return False
        parts = _split_host(value)
        if parts is None:
            return False
        name, port = parts
        if (port if port is not None else 80) != self.port:
            return False
        if name == "localhost":
            return self.loopback or self.wildcard
        try:
            addr = ipaddress.ip_address(name)
        except ValueError:
            return False  # a DNS name: what a rebinding attack sends
        return self.wildcard or addr == self.bound

    async def _refuse(self, send, status: int, field: str | None, error: str, scope, who: str) -> None:
        self.refusals.add(status, error, scope.get("method", "?"), scope.get("path", "?"), who)
        body = json.dumps({"detail": {"field": field, "error": error}}).encode()
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"),
                                (b"content-length", str(len(body)).encode()), (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope, receive, send):
        if scope["type"] == "lifespan":
            return await self.app(scope, receive, send)
        if scope["type"] != "http":  # websockets: none here
            return await send({"type": "websocket.close", "code": 1008})
        headers: dict[bytes, list[bytes]] = {}
        for k, v in scope.get("headers", ()):
            headers.setdefault(k.lower(), []).append(v)

        def one(name: bytes) -> str | None:
            vals = headers.get(name)
            return vals[0].decode("latin-1") if vals and len(vals) == 1 else None

        who = (scope.get("client") or ("?",))[0]
        method, path = scope["method"], scope["path"]

        def refuse(status, field, error):
            return self._refuse(send, status, field, error, scope, who)

        if len(headers.get(b"host", ())) != 1 or not self.host_ok(one(b"host")):
            return await refuse(421, "Host", f"Host {one(b'host')!r} is not this console's address")
        origin = headers.get(b"origin")
        if origin is not None:
            want = "http://" + one(b"host").lower()
            if len(origin) != 1 or origin[0].decode("latin-1").lower() != want:
                return await refuse(403, "Origin", "a request from another site (Origin "
                                    f"{origin[0].decode('latin-1')[:80]!r}, not {want!r})")
        mutating = method in ("POST", "DELETE")
        paths = {"GET": GET_PATHS, "POST": POST_PATHS, "DELETE": DELETE_PATHS}
        if path not in GET_PATHS | POST_PATHS:
            return await refuse(404, "path", f"no such path {path[:80]!r}")
        if path not in paths.get(method, ()):
            return await refuse(405, "method", f"{method} is not allowed on {path}")
        got = one(b"x-console-token")
        authorised = got is not None and secrets.compare_digest(got.encode("latin-1"), self.token)
        if not (authorised and path == "/api/estop") and not self.limiter.allow(who):
            return await refuse(429, None, "too many requests: slow down")
        if mutating and not authorised:
            return await refuse(401, "X-Console-Token", f"{'wrong' if got else 'no'} token: state-changing "
                                "requests need the console token (the one printed when the console started)")
        if method == "POST":
            ctype = (one(b"content-type") or "").split(";")[0].strip().lower()
            if ctype != "application/json":
                return await refuse(415, "Content-Type", "Content-Type must be application/json, "
                                    f"got {ctype!r}")
        if mutating:
            length = one(b"content-length")
            if b"content-length" in headers and (length is None or not length.isdigit()):
                return await refuse(400, "Content-Length", "a malformed Content-Length")
            if length is not None and int(length) > self.body_limit:
                return await refuse(413, "body", f"a body of {length} bytes is over the "
                                    f"{self.body_limit} limit")
            chunks, n = [], 0
            end = time.monotonic() + BODY_TIMEOUT_S
            while True:
                try:
                    msg = await asyncio.wait_for(receive(), max(0.0, end - time.monotonic()))
                except asyncio.TimeoutError:
                    return await refuse(408, "body", f"the body did not arrive within {BODY_TIMEOUT_S} s")
                if msg["type"] == "http.disconnect":
                    return
                n += len(msg.get("body", b""))
                if n > self.body_limit:
                    return await refuse(413, "body", f"a body over the {self.body_limit} limit")
                chunks.append(msg.get("body", b""))
                if not msg.get("more_body"):
                    break
            body, replayed = b"".join(chunks), False

            async def replay():
                nonlocal replayed
                if not replayed:
                    replayed = True
                    return {"type": "http.request", "body": body, "more_body": False}
                return await receive()

            return await self.app(scope, replay, send)
        if path == "/api/events":
            if self.streams >= self.max_streams:
                return await refuse(503, None, f"already {self.max_streams} event streams open")
            self.streams += 1
            try:
                return await self.app(scope, receive, send)
            finally:
                self.streams -= 1
        return await self.app(scope, receive, send)


# ------------------------------------------------------------------------------------------------
# The app
# ------------------------------------------------------------------------------------------------


def make_app(client: ServiceClient, *, token: str, host: str, port: int, push_hz: float = 10.0, **guard):
    """The console's ASGI app over ``client``: FastAPI behind :class:`Guard` (``guard``: its options)."""
    from fastapi import FastAPI, HTTPException, Request
    from fastapi.exceptions import RequestValidationError
    from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse
    from pydantic import BaseModel, ConfigDict, Field

    api = FastAPI(title="catmouse turret console", docs_url=None, redoc_url=None, openapi_url=None)
    closing = threading.Event()  # set when the server stops: the event streams and the poller end
    refusals = Refusals()
    static_info = call(client, "static")
    w, h = static_info["arena"]
    cache = {"seq": -1, "text": "", "service_seq": -1, "service_text": None, "refused": -1}
    cache_lock = threading.Lock()

    def page_state(text: str) -> tuple[int, str]:
        d = json.loads(text)
        d["seq"] = d["seq"] + refusals.total  # changes when either does
        d["refused"] = refusals.summary()
        return d["seq"], json.dumps(d, allow_nan=False)

    def refresh() -> None:
        """Fetch the snapshot if it changed, and rebuild the page's copy if it or the refusals did."""
        with cache_lock:
            reply = client.call("snapshot", since=cache["service_seq"])
            if reply["data"]["text"] is not None:
                cache["service_seq"], cache["service_text"] = reply["data"]["seq"], reply["data"]["text"]
            elif cache["refused"] == refusals.total:
                return
            cache["refused"] = refusals.total
            cache["seq"], cache["text"] = page_state(cache["service_text"])

    def poll() -> None:
        while not closing.wait(1.0 / push_hz):
            try:
                refresh()
            except ServiceUnavailable:
                return

    poller = threading.Thread(target=poll, name="console-snapshot-poller", daemon=True)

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
                raise HTTPException(422, {"field": name, "error": f"{name}={v!r} is off the "
                                          f"floor (0..{hi} m)"})
        return p

    def do(op: str, **fields) -> dict:
        reply = call(client, op, **fields)
        return {"ok": True, **(reply or {})}

    @api.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError):
        errs = exc.errors()
        fields = [".".join(str(p) for p in e["loc"] if p != "body") or "body" for e in errs]
        msg = "; ".join(f"{f}: {e['msg']}" for f, e in zip(fields, errs))
        return JSONResponse({"detail": {"field": fields[0] if fields else "body", "error": msg}},
                            status_code=422)

    @api.get("/")
    def index():
        return FileResponse(STATIC / "index.html", media_type="text/html")

    @api.get("/api/static")
    def static():
        return {**static_info, "token_required": True}

    @api.get("/api/state")
    def state():
        text = call(client, "snapshot", since=-1)["text"]
        return Response(page_state(text)[1], media_type="application/json")

    @api.get("/api/events")
    async def events(request: Request):
        if not poller.is_alive() and not closing.is_set():
            try:
                poller.start()
            except RuntimeError:  # started by another request meanwhile
                pass
        try:
            await asyncio.to_thread(refresh)
        except ServiceUnavailable as e:
            raise HTTPException(503, {"field": None, "error": str(e)}) from None

        async def stream():
            last = -1
            while not closing.is_set() and not await request.is_disconnected():
                seq, text = cache["seq"], cache["text"]
                if seq != last and text:
                    last = seq
                    yield f"data: {text}\n\n"
                await asyncio.sleep(1.0 / push_hz)

        return StreamingResponse(stream(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-cache"})

    @api.post("/api/start")
    def start(body: Empty | None = None):
        return do("start")

    @api.post("/api/stop")
    def stop(body: Empty | None = None):
        return do("stop")

    @api.post("/api/estop")
    def estop(body: Empty | None = None):
        return do("estop")

    @api.post("/api/reset")
    def reset(body: Empty | None = None):
        return do("reset")

    @api.post("/api/aim")
    def aim(p: Point):
        on_floor(p)
        return do("aim", x=p.x, y=p.y)

    @api.post("/api/jog")
    def jog(j: Jog):
        return do("jog", dpan=j.dpan, dtilt=j.dtilt)

    @api.post("/api/pairs")
    def pair(p: Point):
        on_floor(p)
        return do("pair", x=p.x, y=p.y)

    @api.delete("/api/pairs")
    def clear_pairs():
        return do("clear_pairs")

    @api.post("/api/fit")
    def fit(f: Fit):
        return do("fit", quick=f.quick)

    @api.post("/api/save")
    def save(body: Empty | None = None):
        return do("save")

    app = Guard(api, token=token, host=host, port=port, refusals=refusals, **guard)
    app.closing = closing
    return app


_STATUS = {"invalid": 422, "calibration": 422, "conflict": 409, "internal": 500}


def call(client: ServiceClient, op: str, **fields):
    """The data of the service's reply, or the HTTP error its error maps to."""
    from fastapi import HTTPException

    try:
        reply = client.call(op, **fields)
    except ServiceUnavailable as e:
        raise HTTPException(503, {"field": None, "error": str(e)}) from None
    if not reply["ok"]:
        err = reply["error"]
        detail = {"error": err["message"]}
        if err["field"] is not None:
            detail["field"] = err["field"]
        raise HTTPException(_STATUS.get(err["kind"], 500), detail)
    return reply["data"]


# ------------------------------------------------------------------------------------------------
# The web process
# ------------------------------------------------------------------------------------------------


def _uvicorn_config(app):
    import uvicorn

    return uvicorn.Config(app, log_level="warning", access_log=False, timeout_graceful_shutdown=1, http="h11",
                          lifespan="off", limit_concurrency=MAX_CONNECTIONS, timeout_keep_alive=5,
                          h11_max_incomplete_event_size=16 * 1024)


def web_main(sock, fast, slow, host: str, port: int, token: str, push_hz: float,
             ready, parent_pid: int) -> None:
    """The web process: uvicorn on ``sock``, a client of the runtime process over ``fast``/``slow``.
    Ctrl-C is the runtime process's to handle (it then ends this one); this one ends on SIGTERM,
    when the runtime process is gone, or when the channel breaks."""
    import uvicorn

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        os.nice(10)  # the runtime process comes first on a busy machine
    except OSError:
        pass
    client = ServiceClient(fast, slow)
    app = make_app(client, token=token, host=host, port=port, push_hz=push_hz)
    server = uvicorn.Server(_uvicorn_config(app))

    def terminate(signum, frame):
        app.closing.set()
        server.should_exit = True

    signal.signal(signal.SIGTERM, terminate)
    th = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, name="console-http", daemon=True)
    th.start()
    while not server.started and th.is_alive():
        time.sleep(0.02)
    if server.started:
        ready.set()
    while th.is_alive():
        th.join(0.25)
        if os.getppid() != parent_pid or client.broken:
            terminate(None, None)
    client.close()


class WebProcess:
    """The console's web server in a child process (``spawn``), served by ``service``'s channel.

    ``port`` 0 picks a free port. The socket is bound here, so a bad address fails at once."""

    def __init__(self, service, host: str = "127.0.0.1", port: int = 8765, token: str | None = None,
                 push_hz: float = 10.0) -> None:
        if token is not None and not token:
            raise ValueError("--token must not be empty")
        self.service, self.token = service, token or new_token()
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind((host, port))
            self.sock.listen(128)
        except (OSError, OverflowError) as e:
            self.sock.close()
            raise ValueError(f"cannot listen on {host}:{port}: {e}") from None
        self.host, self.port = host, self.sock.getsockname()[1]
        ctx = multiprocessing.get_context("spawn")
        self._ready = ctx.Event()
        fast_s, self._fast_c = Pipe()
        slow_s, self._slow_c = Pipe()
        self._service_ends = (fast_s, slow_s)
        self.proc = ctx.Process(target=web_main, name="turret-console-web", daemon=True,
                                args=(self.sock, self._fast_c, self._slow_c, host, self.port, self.token,
                                      push_hz, self._ready, os.getpid()))

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    @property
    def page_url(self) -> str:
        """The URL with the token, as printed: the page keeps the token for its requests."""
        return f"{self.url}?token={self.token}"

    @property
    def exitcode(self) -> int | None:
        return self.proc.exitcode

    def start(self, timeout: float = 60.0) -> None:
        self.service.attach(*self._service_ends)
        self.proc.start()
        self._fast_c.close()
        self._slow_c.close()
        self.sock.close()  # the child has its own copy
        end = time.monotonic() + timeout
        while not self._ready.wait(0.05):
            if time.monotonic() > end or not self.proc.is_alive():
                self.stop()
                raise RuntimeError(f"the console's web server did not start on {self.url}")

    def stop(self, timeout: float = 5.0) -> None:
        self.service.detach()
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(timeout)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(timeout)
