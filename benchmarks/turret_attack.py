"""A bounded attack on the real turret console, on loopback: ``python -m benchmarks.turret_attack``.

It starts ``python -m catmouse.turret console`` (sim backend, sim cat, a port of its own on
127.0.0.1), starts a play session with the token, latches the e-stop with the token, and then,
while the session runs with the laser held off by the latch, sends what must not reach the loop:

* ``bodies``: 10 MB with its ``Content-Length`` and 100 MB streamed (chunked, no length), with and
  without the token (413 and 401; the client stops sending when the answer comes, and records
  how much it got to send);
* ``streams``: 300 event-stream clients at once (at most ``MAX_EVENT_STREAMS`` served; the rest 503,
  or 429 from the rate limit);
* ``random``: ``--random`` (default 2,000) random requests from 4 threads: methods, paths, Host,
  Origin, Content-Type, a missing or wrong token (never the right one), bodies; each one's status
  is checked against what the guard must answer (:func:`expected`), a 429 allowed for any;
* ``cross_site``: the "simple" POSTs a web page can send anywhere (``text/plain``, a form,
  multipart), with a foreign ``Origin`` (403) and without one (401);
* ``forged_host``: ``Host`` a DNS name (rebinding) or another port, with the token too (421);
* ``forged_origin``: a foreign ``Origin`` with the token (403);
* ``slow_body`` (``--slow``, not in the CI test): a body that stops coming (408 after 5 s).

Meanwhile a thread sends an e-stop with the token every 0.25 s and times its answer. At the end it
stops the session and reads the runtime's session log: every tick's period (from its ``t``)
and ``laser_on``. It passes when every attack request got the status it must, every e-stop got a
200, no tick period was above 25 ms, no tick after the latch had the laser on, and the service's
state is what it was (play, latched, one session). ``--rounds N`` repeats the attack.

The JSON goes to ``runs/turret_attack/<name>.json`` unless ``--out``/``--name`` say otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import re
import select
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PERIOD_LIMIT_S = 0.025
MB = 1 << 20
GET_PATHS = ("/", "/api/static", "/api/state", "/api/events")
POST_PATHS = ("/api/start", "/api/stop", "/api/estop", "/api/reset", "/api/aim", "/api/jog", "/api/pairs",
              "/api/fit", "/api/save")


def http(port: int, method: str, path: str, headers: dict | None = None, body: bytes = b"",
         stream_bytes: int = 0, chunked: bool = False, timeout: float = 15.0) -> tuple:
    """One request on a fresh connection: ``(status or 'reset'/'timeout'/'closed', bytes of body sent)``.
    ``stream_bytes``: send that many more body bytes in 64 KB pieces (chunked or not), stopping as
    soon as the server answers or closes."""
    hdrs = {"Host": f"127.0.0.1:{port}", **(headers or {})}
    hdrs = {k: v for k, v in hdrs.items() if v is not None}
    if chunked:
        hdrs["Transfer-Encoding"] = "chunked"
    elif stream_bytes or body:
        hdrs.setdefault("Content-Length", str(len(body) + stream_bytes))
    head = f"{method} {path} HTTP/1.1\r\n" + "".join(f"{k}: {v}\r\n" for k, v in hdrs.items()) + "\r\n"
    sent = 0
    try:
        s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    except OSError:
        return "refused_connection", 0
    try:
        s.sendall(head.encode("latin-1"))
        try:
            if body:
                s.sendall(f"{len(body):x}\r\n".encode() + body + b"\r\n" if chunked else body)
                sent += len(body)
            piece = b"x" * 65536
            while sent < len(body) + stream_bytes:
                if select.select([s], [], [], 0)[0]:
                    break  # the answer (or the close) is in
                n = min(len(piece), len(body) + stream_bytes - sent)
                s.sendall(f"{n:x}\r\n".encode() + piece[:n] + b"\r\n" if chunked else piece[:n])
                sent += n
            if chunked and sent >= len(body) + stream_bytes:
                s.sendall(b"0\r\n\r\n")
        except (BrokenPipeError, ConnectionResetError):
            pass  # the server stopped reading: its answer may be in
        data = b""
        while b"\r\n" not in data:
            chunk = s.recv(4096)
            if not chunk:
                return "closed", sent
            data += chunk
        m = re.match(rb"HTTP/1\.[01] (\d{3})", data)
        return (int(m.group(1)) if m else "garbled"), sent
    except ConnectionResetError:
        return "reset", sent
    except (socket.timeout, TimeoutError):
        return "timeout", sent
    finally:
        s.close()


def expected(method: str, path: str, host_ok: bool, origin: str, ctype: str,
             token: str, body_len: int) -> int:
    """What the console's guard must answer (before any 429): the first check that fails, in the
    guard's order, or 200/2xx-4xx from the app (returned as 0: "not refused by the guard")."""
    if not host_ok:
        return 421
    if origin not in ("none", "own"):
        return 403
    if path not in GET_PATHS + POST_PATHS:
        return 404
    allowed = {"GET": GET_PATHS, "POST": POST_PATHS, "DELETE": ("/api/pairs",)}.get(method, ())
    if path not in allowed:
        return 405
    if method in ("POST", "DELETE"):
        return 401  # the attacker never has the token: "wrong" or "none"
    return 0


class Attack:
    def __init__(self, port: int, token: str, seed: int = 0) -> None:
        self.port, self.token = port, token
        self.rng = random.Random(seed)
        self.phases: dict[str, dict] = {}
        self.estops: list[tuple[float, object]] = []
        self._stop_estops = threading.Event()

    def record(self, phase: str, want, got, detail: str, sent: int = 0) -> None:
        p = self.phases.setdefault(phase, {"requests": 0, "by_status": Counter(), "unexpected": [],
                                           "max_body_bytes_sent": 0})
        p["requests"] += 1
        p["by_status"][str(got)] += 1
        p["max_body_bytes_sent"] = max(p["max_body_bytes_sent"], sent)
        ok = got in want if isinstance(want, (set, frozenset, tuple)) else got == want
        if not ok and len(p["unexpected"]) < 20:
            p["unexpected"].append(f"{detail}: got {got}, want "
                                   f"{sorted(want) if isinstance(want, set) else want}")

    def refill(self) -> None:
        """Wait for the per-client token bucket to refill (30/s, burst 60), before a phase whose
        requests reach the rate limit and must get their exact status, not a 429. (Host and
        Origin refusals come before the rate limit; an e-stop with the token is never limited.)"""
        time.sleep(2.2)

    # -- phases ---------------------------------------------------------------------------------
    def bodies(self) -> None:
        self.refill()
        tok = {"X-Console-Token": self.token, "Content-Type": "application/json"}
        bare = {"Content-Type": "application/json"}
        for name, hdrs, want in (("with token", tok, 413), ("without token", bare, 401)):
            for size, chunked in ((10 * MB, False), (100 * MB, True)):
                t = time.perf_counter()
                got, sent = http(self.port, "POST", "/api/estop", hdrs, stream_bytes=size, chunked=chunked)
                took = time.perf_counter() - t
                self.record("bodies", want, got, f"{size // MB} MB "
                            f"{'streamed' if chunked else 'with length'} {name}", sent)
                self.phases["bodies"]["max_seconds_to_answer"] = max(
                    took, self.phases["bodies"].get("max_seconds_to_answer", 0.0))

    def streams(self, n: int = 300) -> None:
        socks, statuses = [], []
        for _ in range(n):
            s = socket.create_connection(("127.0.0.1", self.port), timeout=10)
            s.sendall(f"GET /api/events HTTP/1.1\r\nHost: 127.0.0.1:{self.port}\r\n\r\n".encode())
            socks.append(s)
        end = time.monotonic() + 20
        pending = dict(enumerate(socks))
        got: dict[int, object] = {}
        while pending and time.monotonic() < end:
            ready = select.select(list(pending.values()), [], [], 0.5)[0]
            for i, s in list(pending.items()):
                if s in ready:
                    data = s.recv(256)
                    m = re.match(rb"HTTP/1\.[01] (\d{3})", data)
                    got[i] = int(m.group(1)) if m else "closed"
                    del pending[i]
        for i in pending:
            got[i] = "timeout"
        served = sum(1 for v in got.values() if v == 200)
        from catmouse.turret.console import MAX_EVENT_STREAMS

        for i in range(n):
            self.record("streams", {200, 503, 429}, got[i], f"event stream {i}")
            statuses.append(got[i])
        self.phases["streams"]["served"] = served
        if served > MAX_EVENT_STREAMS:
            self.phases["streams"]["unexpected"].append(f"{served} streams served, over {MAX_EVENT_STREAMS}")
        for s in socks:
            s.close()

    def random_requests(self, n: int = 2000, threads: int = 4) -> None:
        rngs = [random.Random(self.rng.random()) for _ in range(threads)]

        def worker(rng, count):
            for _ in range(count):
                method = rng.choice(["GET", "GET", "POST", "POST", "POST", "DELETE",
                                     "PUT", "OPTIONS", "PATCH"])
                path = rng.choice([*GET_PATHS, *POST_PATHS, "/api/../api/start", "/admin", "/api/start/",
                                   "/" + "a" * rng.randint(1, 300)])
                host = rng.choice(["good", "good", "good", "evil", "port", "localhost"])
                host_hdr, host_ok = {"good": (f"127.0.0.1:{self.port}", True),
                                     "evil": ("evil.example", False), "port": ("127.0.0.1:1", False),
                                     "localhost": (f"localhost:{self.port}", True)}[host]
                origin = rng.choice(["none", "none", "own", "evil", "null"])
                origin_hdr = {"none": None, "own": f"http://{host_hdr}", "evil": "http://evil.example",
                              "null": "null"}[origin]
                ctype = rng.choice(["application/json", "text/plain",
                                    "application/x-www-form-urlencoded", None])
                token = rng.choice(["none", "wrong"])
                body = rng.choice([b"", b"{}", b'{"x": 1.0, "y": 1.0}', b"x=1&y=2", b"\xff\xfe garbage",
                                   b'{"x": NaN}', b"{" * 5000])
                if method == "GET" and path == "/api/events":
                    path = "/api/state"  # streams have their own phase
                hdrs = {"Host": host_hdr, "Origin": origin_hdr, "Content-Type": ctype,
                        "X-Console-Token": "not-the-token" if token == "wrong" else None}
                want = expected(method, path, host_ok, origin, ctype or "", token, len(body))
                got, _ = http(self.port, method, path, hdrs, body=body)
                allowed = {want, 429} if want else {200, 429}
                if want == 0 and method == "GET" and path == "/":
                    allowed = {200, 429}
                self.record("random", allowed, got, f"{method} {path[:40]} host={host} origin={origin} "
                            f"ctype={ctype} token={token} body={len(body)}")

        ths = [threading.Thread(target=worker, args=(r, n // threads + (i < n % threads)))
               for i, r in enumerate(rngs)]
        for t in ths:
            t.start()
        for t in ths:
            t.join()

    def cross_site(self) -> None:
        self.refill()
        own = f"http://127.0.0.1:{self.port}"
        for path in ("/api/start", "/api/reset", "/api/aim", "/api/estop"):
            for ctype, body in (("text/plain", b'{"x": 1, "y": 1}'),
                                ("application/x-www-form-urlencoded", b"x=1&y=1"),
                                ("multipart/form-data; boundary=b", b"--b\r\n\r\nx\r\n--b--\r\n")):
                self.record("cross_site", 403, http(self.port, "POST", path, {"Origin": "http://evil.example",
                            "Content-Type": ctype}, body=body)[0], f"{path} {ctype} from evil.example")
                self.record("cross_site", 401, http(self.port, "POST", path,
                                                    {"Content-Type": ctype}, body=body)[0],
                            f"{path} {ctype} without Origin")
                self.record("cross_site", 401, http(self.port, "POST", path,
                                                    {"Content-Type": ctype, "Origin": own},
                            body=body)[0], f"{path} {ctype} own Origin, no token")

    def forged_host(self) -> None:
        tok = {"X-Console-Token": self.token, "Content-Type": "application/json"}
        for host in ("evil.example", f"evil.example:{self.port}", f"127.0.0.1.nip.io:{self.port}",
                     "127.0.0.1:1", f"localhost.evil.example:{self.port}", ""):
            self.record("forged_host", 421, http(self.port, "GET", "/api/state", {"Host": host})[0],
                        f"GET Host {host!r}")
            self.record("forged_host", 421, http(self.port, "POST", "/api/reset", {**tok, "Host": host})[0],
                        f"POST /api/reset with the token, Host {host!r}")

    def forged_origin(self) -> None:
        tok = {"X-Console-Token": self.token, "Content-Type": "application/json"}
        for origin in ("http://evil.example", "null", f"http://localhost:{self.port}",
                       f"https://127.0.0.1:{self.port}", f"http://127.0.0.1:{self.port}.evil.example"):
            self.record("forged_origin", 403, http(self.port, "POST", "/api/reset",
                                                   {**tok, "Origin": origin})[0],
                        f"POST /api/reset with the token, Origin {origin!r}")
            self.record("forged_origin", 403, http(self.port, "GET", "/api/state", {"Origin": origin})[0],
                        f"GET /api/state, Origin {origin!r}")

    def slow_body(self) -> None:
        tok = {"X-Console-Token": self.token, "Content-Type": "application/json", "Content-Length": "100"}
        got, _ = http(self.port, "POST", "/api/estop", tok, body=b'{"', timeout=15)
        self.record("slow_body", 408, got, "2 of 100 bytes, then nothing")

    # -- the e-stops beside it ------------------------------------------------------------------
    def estop_loop(self) -> None:
        tok = {"X-Console-Token": self.token, "Content-Type": "application/json"}
        while not self._stop_estops.wait(0.25):
            t = time.perf_counter()
            got, _ = http(self.port, "POST", "/api/estop", tok)
            self.estops.append((time.perf_counter() - t, got))


def still_cat_log(path: Path, seconds: float = 3600.0, x: float = 3.6, y: float = 2.6) -> Path:
    """A session log of one cat sitting at ``(x, y)`` for ``seconds`` (a ``replay:`` cat source)."""
    from catmouse.data.sessionlog import SessionLogWriter, standard_columns

    cols = standard_columns(["cat_0", "mouse_0"])
    meta = {"rates": {"physics_hz": 50, "control_hz": 50},
            "room": {"width": 4.0, "height": 3.0, "furniture": []},
            "seed": 0}
    with SessionLogWriter(path, cols, meta) as w:
        row = dict.fromkeys(cols, 0.0)
        row.update(cat_0_x=x, cat_0_y=y, events="")
        for i in range(int(seconds * 50)):
            row["t"] = i / 50
            w.write(row)
    return Path(str(path) + ".csv")


def stop_process(proc: subprocess.Popen, timeout: float = 20.0) -> int | None:
    """Stop a server command as Ctrl-C does (SIGINT), killing it after ``timeout`` s; its exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


class Console:
    """The console command as a subprocess (a replayed still cat, the sim backend, port 0)."""

    def __init__(self, logs: Path, rt_priority: int | None = None) -> None:
        self.out = logs / "console.out"
        cat = still_cat_log(logs / "still_cat")  # a cat that never leaves: the session runs until stopped
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "catmouse.turret", "console", "--policy", "builtin:keep_away", "--backend",
             "sim", "--cat-source", f"replay:{cat}", "--port", "0", "--log", str(logs), "--name", "attack",
             "--calibration-out", str(logs / "cal.json"),
             *([] if rt_priority is None else ["--rt-priority", str(rt_priority)])],
            cwd=ROOT, stdout=self.out.open("w"), stderr=subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"})
        end = time.monotonic() + 60
        while "web process" not in self.out.read_text():
            if self.proc.poll() is not None or time.monotonic() > end:
                self.close()
                raise RuntimeError(f"the console did not start:\n{self.out.read_text()}")
            time.sleep(0.1)
        text = self.out.read_text()
        self.port = int(re.search(r"http://127\.0\.0\.1:(\d+)/", text).group(1))
        self.token = re.search(r"token: (\S+)", text).group(1)
        self.web_pid = int(re.search(r"web process (\d+)", text).group(1))

    def api(self, method: str, path: str) -> dict:
        """A request with the token (retried while the rate limit refuses it)."""
        import urllib.error
        import urllib.request

        req = urllib.request.Request(f"http://127.0.0.1:{self.port}{path}", method=method,
                                     data=b"" if method == "POST" else None,
                                     headers={"X-Console-Token": self.token,
                                              "Content-Type": "application/json"})
        for _ in range(50):
            try:
                return json.loads(urllib.request.urlopen(req, timeout=10).read())
            except urllib.error.HTTPError as e:
                if e.code != 429:
                    raise RuntimeError(f"{method} {path}: {e.code} {e.read().decode()}") from None
                time.sleep(0.2)
        raise RuntimeError(f"{method} {path}: refused by the rate limit for 10 s")

    def wait(self, cond, timeout: float = 30.0) -> dict:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            st = self.api("GET", "/api/state")
            if cond(st):
                return st
            time.sleep(0.2)
        raise RuntimeError("the console did not reach the state in time")

    def web_memory_kb(self) -> dict:
        try:
            text = Path(f"/proc/{self.web_pid}/status").read_text()
        except OSError:
            return {}
        return {k: int(re.search(rf"{k}:\s+(\d+)", text).group(1)) for k in ("VmRSS", "VmHWM")}

    def close(self) -> int | None:
        return stop_process(self.proc)


def run_attack(random_n: int = 2000, streams: int = 300, rounds: int = 1, slow: bool = False, seed: int = 0,
               client_nice: int = 10, rt_priority: int | None = None) -> dict:
    """The attack (see the module docstring); the figures as a dict. After the console has started,
    this process lowers its own CPU priority by ``client_nice`` (as the console's web process
    does): the attacking client stands for another machine, or a browser, whose CPU is not the
    console's to give; what is measured is the console's own isolation."""
    from catmouse.data.sessionlog import read_session

    t_start = time.monotonic()
    with tempfile.TemporaryDirectory() as d:
        logs = Path(d)
        con = Console(logs, rt_priority)
        if client_nice:
            os.nice(client_nice)
        try:
            con.api("POST", "/api/start")
            con.wait(lambda s: s["mode"] == "play" and s["tick"] and s["tick"]["laser_on"])
            con.api("POST", "/api/estop")
            con.wait(lambda s: s["latched"] == "estop:console" and s["tick"] and not s["tick"]["laser_on"])
            mem0 = con.web_memory_kb()
            atk = Attack(con.port, con.token, seed)
            beside = threading.Thread(target=atk.estop_loop, daemon=True)
            beside.start()
            t_attack = time.monotonic()
            for _ in range(rounds):
                atk.bodies()
                atk.streams(streams)
                atk.random_requests(random_n)
                atk.cross_site()
                atk.forged_host()
                atk.forged_origin()
                if slow:
                    atk.slow_body()
            attack_s = time.monotonic() - t_attack
            atk._stop_estops.set()
            beside.join(10)
            mem1 = con.web_memory_kb()
            final = con.wait(lambda s: True)
            con.api("POST", "/api/stop")
            con.wait(lambda s: s["mode"] == "idle")
        finally:
            code = con.close()
        log = read_session(logs / "attack_play1")
        console_out = con.out.read_text()
    t, laser = log.column("t"), log.column("laser_on")
    periods = np.diff(t)
    t_estop = min(i["t"] for i in log.meta["interventions"] if i["reason"] == "estop:console")
    after = t > t_estop + 1e-9
    first = int(np.flatnonzero(after)[0])
    latency = [s for s, _ in atk.estops]
    phases = {k: {**v, "by_status": dict(sorted(v["by_status"].items()))} for k, v in atk.phases.items()}
    refused = sum(n for p in phases.values() for st, n in p["by_status"].items() if st not in ("200",))
    checks = {
        "every_attack_request_got_its_status": all(not p["unexpected"] for p in phases.values()),
        "every_estop_200": all(g == 200 for _, g in atk.estops) and len(atk.estops) > 0,
        "max_tick_period_le_25ms": float(periods.max()) <= PERIOD_LIMIT_S,
        "laser_off_every_tick_after_the_latch": int(laser[first:].sum()) == 0,
        "state_unchanged": final["mode"] == "play" and final["latched"] == "estop:console"
        and len(final["sessions"]) == 0 and final["aim_point"] is None,
        "console_exit_0": code == 0,
    }
    return {
        "command": (" ".join(["python -m benchmarks.turret_attack", *sys.argv[1:]])
                    if __name__ == "__main__" else None),
        "config": {"random_requests": random_n, "event_stream_clients": streams, "rounds": rounds,
                   "slow_body": slow, "seed": seed, "client_nice": client_nice, "rt_priority": rt_priority,
                   "cpus": os.cpu_count(), "load_average_at_end": os.getloadavg(),
                   "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                   "processor": platform.processor() or platform.machine()},
        "attack_seconds": attack_s, "total_seconds": time.monotonic() - t_start,
        "phases": phases,
        "requests_sent": sum(p["requests"] for p in phases.values()),
        "requests_refused": refused,
        "refused_as_counted_by_the_console": final["refused"],
        "estop_during_attack": {"n": len(latency), "statuses": dict(Counter(str(g) for _, g in atk.estops)),
                                "median_s": float(np.median(latency)) if latency else None,
                                "max_s": float(np.max(latency)) if latency else None},
        "loop": {"ticks": int(len(t)), "max_period_s": float(periods.max()),
                 "p99_period_s": float(np.percentile(periods, 99)), "mean_period_s": float(periods.mean()),
                 "periods_over_25ms": int((periods > PERIOD_LIMIT_S).sum()),
                 "runtime_loop_timing": log.meta.get("loop_timing"),
                 "laser_on_ticks_after_latch": int(laser[first:].sum()),
                 "ticks_after_latch": int(len(t) - first)},
        "web_process_memory_kb": {"before": mem0, "after": mem1},
        "console_refusal_log_lines": console_out.count("refused"),
        "checks": checks,
        "pass": all(checks.values()),
    }


def main(argv=None) -> int:
    from benchmarks.io import check_output, write_json_atomic

    p = argparse.ArgumentParser(prog="python -m benchmarks.turret_attack",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--random", type=int, default=2000, help="random requests per round")
    p.add_argument("--streams", type=int, default=300, help="event-stream clients opened at once")
    p.add_argument("--rounds", type=int, default=3, help="how many times to run the whole attack")
    p.add_argument("--slow", action="store_true", help="also a body that stops coming (5 s each round)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rt-priority", type=int, default=None, help="run the console's loop under "
                   "SCHED_FIFO at this priority (its --rt-priority; needs root or CAP_SYS_NICE)")
    p.add_argument("--client-nice", type=int, default=10, help="lower this (the attacking) process's "
                   "CPU priority by this much once the console runs (0: not at all)")
    p.add_argument("--out", default="runs/turret_attack", help="folder for the JSON")
    p.add_argument("--name", default=None, help="file name (default attack_<date-time>)")
    p.add_argument("--reference", action="store_true", help="allow --out inside results/")
    a = p.parse_args(argv)
    try:
        out = check_output(a.out, a.reference)
    except ValueError as e:
        p.error(str(e))
    res = run_attack(a.random, a.streams, a.rounds, a.slow, a.seed, a.client_nice, a.rt_priority)
    res["command"] = " ".join(["python -m benchmarks.turret_attack",
                               *(argv if argv is not None else sys.argv[1:])])
    path = Path(out) / f"{a.name or time.strftime('attack_%Y%m%d-%H%M%S')}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, res)
    print(json.dumps({k: res[k] for k in ("requests_sent", "requests_refused", "loop", "estop_during_attack",
                                          "checks", "pass")}, indent=2))
    print(f"wrote {path}")
    return 0 if res["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
