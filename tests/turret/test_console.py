"""The web console's server side: the runtime service and its channel, the web app behind its guard
(in process, over real pipes), and the ``console`` command as a subprocess. Sessions started,
e-stopped and stopped through the API; bad requests refused with the field named (and nothing
started); what the guard refuses before the body is read; calibration pairs fitted and saved as
the CLI's files; the web process's death ending the session."""

import json
import math
import threading
import time

import numpy as np
import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402

from catmouse.turret import __main__ as cli  # noqa: E402
from catmouse.turret import service as service_mod  # noqa: E402
from catmouse.turret.backends import SimulatedServos  # noqa: E402
from catmouse.turret.calibration import (load_calibration, save_calibration,  # noqa: E402
                                         simulated_calibration)
from catmouse.turret.console import Guard, connect, is_loopback, make_app, pairs_csv_path  # noqa: E402
from catmouse.turret.policies import ScriptedDot  # noqa: E402
from catmouse.turret.runtime import FakeClock, RealClock, TurretRuntime  # noqa: E402
from catmouse.turret.safety import CatFix, SafetyLayer  # noqa: E402
from catmouse.turret.service import MAX_MESSAGE, TurretService, check_message  # noqa: E402

TOKEN = "s3cret-token"
BASE = "http://127.0.0.1:8765"
JSON = {"content-type": "application/json"}


class StillCat:
    """A cat sitting in the far corner (fresh fixes every read)."""

    def read(self, now):
        return [CatFix("cat_0", now, 3.6, 2.6, now)]


def _service(tmp_path, duration=None):
    cal = simulated_calibration()
    clock = RealClock()
    made = []

    def make_runtime(mode, policy, calibration, on_tick):
        rt = TurretRuntime(calibration, SimulatedServos(clock.now), StillCat(),
                           policy or ScriptedDot("circle"), SafetyLayer(calibration), clock,
                           duration=duration, log_path=tmp_path / f"s{len(made)}", on_tick=on_tick,
                           require_fit=mode == "play", preposition_s=0.3)
        made.append((mode, rt))
        return rt

    svc = TurretService(make_runtime, cal, cal, tmp_path / "cal.json", clock=clock.now)
    return svc, made


def _client(svc, token=True, **guard):
    """A test client of the app over real pipes to ``svc``, with the token (or without)."""
    app = make_app(connect(svc), token=TOKEN, host="127.0.0.1", port=8765, **guard)
    return TestClient(app, base_url=BASE, headers={**JSON, **({"X-Console-Token": TOKEN} if token else {})})


@pytest.fixture
def running(tmp_path):
    svc, made = _service(tmp_path)
    stop = threading.Event()
    th = threading.Thread(target=svc.serve_sessions, args=(stop,), daemon=True)
    th.start()
    yield svc, made
    if svc.runtime is not None:
        svc.runtime.request_stop("test_end")
    stop.set()
    th.join(5)


def _wait(cond, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    raise AssertionError("condition not reached in time")


def test_bad_requests_name_the_field_and_start_nothing(tmp_path):
    svc, made = _service(tmp_path)
    c = _client(svc)
    cases = [
        ("/api/aim", '{"x": NaN, "y": 1.0}', "x"),
        ("/api/aim", '{"x": 1.0, "y": Infinity}', "y"),
        ("/api/aim", '{"x": 9.0, "y": 1.0}', "x"),         # off the 4 m floor
        ("/api/aim", '{"x": 1.0, "y": -0.5}', "y"),
        ("/api/aim", '{"x": 1.0, "y": 1.0, "z": 0}', "z"),  # unknown field
        ("/api/aim", '{"x": "1.0", "y": 1.0}', "x"),        # a string is not a number
        ("/api/aim", '{"y": 1.0}', "x"),                    # missing
        ("/api/jog", '{"dpan": 45.0}', "dpan"),             # beyond ±10°
        ("/api/pairs", '{"x": 1.0, "y": NaN}', "y"),
        ("/api/fit", '{"quick": "yes"}', "quick"),
        ("/api/start", '{"now": true}', "now"),
    ]
    for path, body, field in cases:
        r = c.post(path, content=body)
        assert r.status_code == 422, (path, body, r.text)
        d = r.json()["detail"]
        assert d["field"] == field and field in d["error"], (path, body, d)
    assert made == [] and svc.mode == "idle" and svc.aim_policy.point is None
    assert svc._queue.empty()  # nothing was queued: nothing reaches the servos
    # commands that do not fit the state: 409 with the reason
    r = c.post("/api/stop")
    assert r.status_code == 409 and "no session" in r.json()["detail"]["error"]
    r = c.post("/api/fit", json={"quick": True})
    assert (r.status_code == 422 and r.json()["detail"]["field"] == "pairs"
            and "at least 4" in r.json()["detail"]["error"])
    r = c.post("/api/save")
    assert r.status_code == 409 and "fit" in r.json()["detail"]["error"]
    r = c.post("/api/jog", json={"dpan": 1.0})
    assert r.status_code == 409 and "aim session" in r.json()["detail"]["error"]


def test_the_channel_checks_every_message(tmp_path):
    svc, made = _service(tmp_path)
    cases = [
        ([1, 2], "message", "JSON object"),
        ({"op": "launch"}, "op", "unknown op 'launch'"),
        ({"op": "aim", "x": 1.0}, "y", "missing field 'y'"),
        ({"op": "aim", "x": 1.0, "y": 1.0, "z": 2}, "z", "unknown field 'z'"),
        ({"op": "aim", "x": True, "y": 1.0}, "x", "finite number"),
        ({"op": "aim", "x": float("nan"), "y": 1.0}, "x", "finite number"),
        ({"op": "aim", "x": 9.0, "y": 1.0}, "x", "off the floor"),
        ({"op": "jog", "dpan": 11.0, "dtilt": 0.0}, "dpan", "at most 10"),
        ({"op": "fit", "quick": 1}, "quick", "true or false"),
        ({"op": "snapshot", "since": 1.5}, "since", "integer"),
    ]
    for msg, field, text in cases:
        reply = svc.handle(msg)
        assert reply["ok"] is False and reply["error"]["kind"] == "invalid", msg
        assert reply["error"]["field"] == field and text in reply["error"]["message"], (msg, reply)
    assert made == [] and svc._queue.empty() and svc.aim_policy.point is None
    assert check_message({"op": "aim", "x": 1, "y": 2.5}) == ("aim", {"x": 1.0, "y": 2.5})
    assert svc.handle({"op": "stop"})["error"] == {"kind": "conflict", "field": None,
                                                   "message": "no session is running"}
    # over a real pipe: a message over MAX_MESSAGE is not read; the channel is given up (as a lost web
    # process)
    client = connect(svc)
    assert client.call("estop")["data"] == {"latched": "estop:console"}
    conn = client._ends[False][0]
    conn.send_bytes(json.dumps({"op": "start", "pad": "x" * MAX_MESSAGE}).encode())
    _wait(lambda: svc.web_lost.is_set())
    assert "went away" in svc.events[-1]["text"]


def test_the_guard_refuses_before_the_body_and_counts_refusals_apart(tmp_path):
    svc, made = _service(tmp_path)
    c = _client(svc, token=False)
    tok = {"X-Console-Token": TOKEN}
    cases = [  # (method, path, headers, body, status, field)
        ("POST", "/api/start", {}, None, 401, "X-Console-Token"),                          # loopback too
        ("POST", "/api/estop", {"X-Console-Token": "wrong"}, None, 401, "X-Console-Token"),
        ("POST", "/api/start", {**tok, "content-type": "text/plain"}, "{}", 415, "Content-Type"),
        ("POST", "/api/start", {**tok, "content-type": "application/x-www-form-urlencoded"}, "a=1", 415,
         "Content-Type"),
        ("POST", "/api/start", {**tok, "host": "evil.example"}, None, 421, "Host"),         # DNS rebinding
        ("GET", "/api/state", {"host": "evil.example:8765"}, None, 421, "Host"),
        ("GET", "/api/state", {"host": "127.0.0.1:9999"}, None, 421, "Host"),
        ("POST", "/api/start", {**tok, "origin": "http://evil.example"}, None, 403, "Origin"),  # cross-site
        ("GET", "/api/state", {"origin": "null"}, None, 403, "Origin"),
        ("POST", "/api/aim", tok, "x" * 5000, 413, "body"),                                 # Content-Length
        ("PUT", "/api/start", tok, None, 405, "method"),
        ("GET", "/api/nope", {}, None, 404, "path"),
    ]
    for method, path, headers, body, status, field in cases:
        r = c.request(method, path, headers=headers, content=body)
        assert r.status_code == status, (method, path, headers, r.text)
        assert r.json()["detail"]["field"] == field and r.headers["connection"] == "close"
    # a body streamed without a length: counted while read (that the rest is not read is shown
    # on a real socket by test_console_attack.py)
    r = c.post("/api/aim", headers=tok, content=(b"x" * 1024 for _ in range(100)))
    assert r.status_code == 413 and "over the 4096 limit" in r.json()["detail"]["error"]
    assert made == [] and svc.mode == "idle" and svc.latched is None and svc._queue.empty()
    assert svc.events == type(svc.events)(maxlen=30)  # refusals do not push the page's events out
    snap = c.get("/api/state").json()
    assert snap["refused"]["total"] == len(cases) + 1
    assert snap["refused"]["by_status"] == {"401": 2, "415": 2, "421": 3, "403": 2,
                                            "413": 2, "405": 1, "404": 1}
    # the page's own origin is fine, and localhost on a loopback bind
    r = c.post("/api/estop", headers={**tok, "origin": "http://localhost:8765", "host": "localhost:8765"})
    assert r.status_code == 200 and svc.latched == "estop:console"
    assert c.get("/api/static").json()["token_required"] is True


def test_the_rate_limit_spares_the_estop(tmp_path):
    svc, made = _service(tmp_path)
    c = _client(svc, rate=(1.0, 5.0))
    codes = [c.get("/api/state").status_code for _ in range(8)]
    assert codes[:5] == [200] * 5 and codes[5:] == [429] * 3
    assert c.post("/api/start").status_code == 429  # even with the token
    assert ([c.post("/api/estop").status_code for _ in range(5)] == [200] * 5
            and svc.latched == "estop:console")
    assert c.post("/api/estop", headers={"X-Console-Token": "wrong"}).status_code == 429


def test_wildcard_binds_take_ip_literals_only():
    g = Guard(None, token="t", host="0.0.0.0", port=8765)
    assert g.host_ok("192.168.1.20:8765") and g.host_ok("127.0.0.1:8765") and g.host_ok("localhost:8765")
    assert not g.host_ok("turret.example:8765") and not g.host_ok("192.168.1.20:80") and not g.host_ok(None)
    g = Guard(None, token="t", host="192.168.1.20", port=80)
    assert g.host_ok("192.168.1.20") and not g.host_ok("localhost") and not g.host_ok("10.0.0.1")
    g = Guard(None, token="t", host="::1", port=8765)
    assert g.host_ok("[::1]:8765") and g.host_ok("localhost:8765") and not g.host_ok("[::2]:8765")
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.20")
    with pytest.raises(ValueError, match="non-empty token"):
        Guard(None, token="", host="127.0.0.1", port=1)


def test_estop_latches_across_sessions_until_reset(running, tmp_path):
    svc, made = running
    c = _client(svc)
    assert c.post("/api/start").status_code == 200
    _wait(lambda: svc._view is not None and svc._view.laser_on)
    assert c.post("/api/start").status_code == 409  # one session at a time
    assert c.post("/api/aim", json={"x": 1.0, "y": 1.0}).status_code == 409  # no aiming while playing
    r = c.post("/api/estop")
    assert r.status_code == 200 and r.json() == {"ok": True, "latched": "estop:console"}
    seq = svc._seq
    _wait(lambda: svc._seq > seq + 5)
    v = svc._view
    assert not v.laser_on and v.latched == "estop:console" and "estop:console" in v.reasons
    assert c.post("/api/stop").status_code == 200
    _wait(lambda: svc.mode == "idle")
    assert svc.latched == "estop:console"
    r = c.post("/api/start")  # still latched: refused until the reset
    assert r.status_code == 409 and "reset" in r.json()["detail"]["error"]
    assert c.post("/api/reset").status_code == 200 and svc.latched is None
    assert c.post("/api/start").status_code == 200
    _wait(lambda: svc.mode == "play" and svc._view is not None and svc._view.laser_on)
    assert c.post("/api/stop").status_code == 200
    _wait(lambda: svc.mode == "idle")
    snap = c.get("/api/state").json()
    assert [s["end_reason"] for s in snap["sessions"]] == ["console_stop", "console_stop"]
    assert [m for m, _ in made] == ["play", "play"]


def test_calibration_pairs_fit_and_save_like_the_cli(running, tmp_path):
    svc, made = running
    c = _client(svc)
    # spread: a fit that passes
    points = [(0.5, 0.5), (3.6, 0.5), (2.0, 1.5), (0.5, 2.7), (3.8, 1.9), (2.9, 2.9)]
    for x, y in points:
        assert c.post("/api/aim", json={"x": x, "y": y}).status_code == 200
        _wait(lambda: svc.mode == "aim" and svc._view is not None and svc._view.settled
              and math.dist(svc._view.target, (x, y)) < 1e-9)
        time.sleep(0.1)
        r = c.post("/api/pairs", json={"x": x, "y": y})
        assert r.status_code == 200, r.text
    assert len(made) == 1 and made[0][0] == "aim"  # one aim session for all the clicks
    cal = simulated_calibration()
    for (pan, tilt, x, y), (px, py) in zip(svc.pairs, points):
        assert (x, y) == (px, py)
        want = cal.angles_for(px, py)
        assert abs(pan - want[0]) < 1e-6 and abs(tilt - want[1]) < 1e-6
    r = c.post("/api/fit", json={"quick": False})
    assert r.status_code == 200, r.text
    fit = r.json()["fit"]
    assert fit["n_points"] == 6 and fit["rms_m"] < 1e-3
    saved = c.post("/api/save").json()
    assert saved["in_use"] is True
    # the CLI on the pairs the console wrote writes the same calibration file, byte for byte
    guess = tmp_path / "guess.json"
    save_calibration(simulated_calibration(), guess)
    out = tmp_path / "cli.json"
    code = cli.main(["calibrate", str(pairs_csv_path(tmp_path / "cal.json")), "--initial",
                     str(guess), "--out", str(out)])
    assert code == 0
    assert out.read_bytes() == (tmp_path / "cal.json").read_bytes()
    assert load_calibration(out).fit.rms_m == fit["rms_m"]
    c.post("/api/stop")


def test_a_fit_the_calibration_refuses_is_a_422_naming_why(tmp_path, monkeypatch):
    from catmouse.turret.calibration import CalibrationError

    def refuse(*a, **k):
        raise CalibrationError("the marks are collinear: the pose is not determined")

    monkeypatch.setattr(service_mod, "fit_calibration", refuse)
    svc, _ = _service(tmp_path)
    svc.pairs = [(10.0, -30.0, 1.0, 1.0)] * 6
    r = _client(svc).post("/api/fit", json={"quick": False})
    assert r.status_code == 422
    assert r.json()["detail"] == {"field": "pairs", "error": "the marks are collinear: the pose is "
                                  "not determined"}
    assert svc.fitted is None


def test_identical_pairs_are_refused_by_fit_and_nothing_is_saved(tmp_path):
    svc, _ = _service(tmp_path)
    pan, tilt = simulated_calibration().angles_for(2.0, 1.5)
    svc.pairs = [(pan, tilt, 2.0, 1.5)] * 6  # six recordings of one mark
    c = _client(svc)
    r = c.post("/api/fit", json={"quick": False})
    assert r.status_code == 422 and r.json()["detail"]["field"] == "pairs"
    assert "pairs 1 and 2 are the same mark" in r.json()["detail"]["error"]
    r = c.post("/api/save")
    assert r.status_code == 409 and "fit the pairs first" in r.json()["detail"]["error"]
    assert svc.fitted is None and not (tmp_path / "cal.json").exists()


def test_aim_session_ends_after_the_hold(monkeypatch, tmp_path):
    monkeypatch.setattr(service_mod, "AIM_HOLD_S", 0.5)
    svc, made = _service(tmp_path)
    stop = threading.Event()
    th = threading.Thread(target=svc.serve_sessions, args=(stop,), daemon=True)
    th.start()
    try:
        svc.aim(1.0, 1.0)
        _wait(lambda: svc.sessions, timeout=10)
        assert svc.sessions[0]["end_reason"] == "aim_hold_timeout" and svc.mode == "idle"
    finally:
        stop.set()
        th.join(5)


def test_tick_view_matches_the_log(tmp_path):
    """The view handed to on_tick is the tick the log row records."""
    from catmouse.data.sessionlog import read_session

    cal = simulated_calibration()
    clock = FakeClock()
    views = []
    rt = TurretRuntime(cal, SimulatedServos(clock.now), StillCat(), ScriptedDot("circle"), SafetyLayer(cal),
                       clock, duration=2.0, log_path=tmp_path / "s", on_tick=views.append)
    rt.run()
    log = read_session(tmp_path / "s")
    assert len(views) == log.n_rows == 100
    assert np.array_equal([v.t for v in views], log.column("t"))
    assert np.array_equal([int(v.laser_on) for v in views], log.column("laser_on"))
    assert np.array_equal([v.pan for v in views], log.column("pan_cmd"))
    assert [v.cats[0][1] for v in views[:1]] == [(3.6, 2.6)]
    assert views[-1].keepout and views[-1].keepout[0][2] == pytest.approx(0.2 + 0.15)  # no heading: widened
    assert views[-1].duration == 2.0 and views[-1].session_limit_s == 1200.0 and views[-1].rest_left_s == 0.0


class _Command:
    """``python -m catmouse.turret console`` as a subprocess; its URL and token from what it prints."""

    def __init__(self, tmp_path, *extra, preexec_fn=None):
        import os
        import re
        import subprocess
        import sys
        from pathlib import Path

        root = Path(__file__).resolve().parents[2]
        self.out = tmp_path / "out.txt"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "catmouse.turret", "console", "--policy", "builtin:keep_away", "--backend",
             "sim", "--cat-source", "sim", "--port", "0", "--log", str(tmp_path), "--name", "c",
             "--calibration-out", str(tmp_path / "cal.json"), *extra],
            cwd=root, stdout=self.out.open("w"), stderr=subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"}, preexec_fn=preexec_fn)
        _wait(lambda: "web process" in self.out.read_text() or self.proc.poll() is not None, timeout=60)
        text = self.out.read_text()
        self.url = re.search(r"(http://\S+)\?token=", text).group(1)
        self.token = re.search(r"token: (\S+)", text).group(1)
        self.web_pid = int(re.search(r"web process (\d+)", text).group(1))

    def post(self, path):
        import urllib.request

        req = urllib.request.Request(self.url + path, method="POST", data=b"",
                                     headers={"X-Console-Token": self.token, **JSON})
        return json.loads(urllib.request.urlopen(req, timeout=10).read())

    def mode(self):
        import urllib.request

        return json.loads(urllib.request.urlopen(self.url + "api/state", timeout=10).read())["mode"]

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def test_the_console_command_stops_on_sigint_even_when_started_with_it_ignored(tmp_path):
    """A shell starts background jobs with SIGINT ignored; the console still stops on it between
    sessions, and says so (during a session the runtime's LaserGuard handles it, as in `run`)."""
    import signal

    from catmouse.data.sessionlog import read_session

    cmd = _Command(tmp_path, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        assert cmd.post("api/start") == {"ok": True}
        _wait(lambda: cmd.mode() == "play", timeout=30)
        assert cmd.post("api/stop") == {"ok": True}
        _wait(lambda: cmd.mode() == "idle", timeout=30)
        cmd.proc.send_signal(signal.SIGINT)  # between sessions: the console's own handler
        assert cmd.proc.wait(30) == 0
    finally:
        cmd.kill()
    assert read_session(tmp_path / "c_play1").meta["end_reason"] == "console_stop"
    assert "console stopped: laser off, servos home" in cmd.out.read_text()


def test_the_web_process_dying_ends_the_session_and_the_command(tmp_path):
    import os
    import signal

    from catmouse.data.sessionlog import read_session

    cmd = _Command(tmp_path)
    try:
        assert cmd.post("api/start") == {"ok": True}
        _wait(lambda: cmd.mode() == "play", timeout=30)
        os.kill(cmd.web_pid, signal.SIGKILL)
        assert cmd.proc.wait(30) == 1
    finally:
        cmd.kill()
    log = read_session(tmp_path / "c_play1")
    assert log.meta["end_reason"] == "web_process_exit" and log.meta["laser_off_t"] is not None
    assert "the console's web process ended (exit code -9)" in cmd.out.read_text()


def test_console_command_refuses_bad_options_before_serving(tmp_path, capsys):
    base = ["console", "--backend", "sim", "--cat-source", "sim", "--calibration-out",
            str(tmp_path / "c.json")]
    assert cli.main([*base, "--policy", "builtin:keep_away", "--port", "99999"]) == 2
    assert "cannot listen on 127.0.0.1:99999" in capsys.readouterr().err
    assert cli.main([*base, "--policy", "nope:x", "--port", "0"]) == 2
    assert "policy nope:x" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        cli.main([*base, "--policy", "builtin:keep_away", "--token", ""])
    assert e.value.code == 2 and "argument --token: must not be empty" in capsys.readouterr().err


def test_snapshot_is_strict_json_with_an_infinite_residual(tmp_path):
    """A fit whose residual is infinite (a pair's beam misses the floor) must not break the pushes."""
    from dataclasses import replace

    from catmouse.turret.calibration import FitReport

    svc, _ = _service(tmp_path)
    cal = simulated_calibration()
    svc.fitted = replace(cal, fit=FitReport("full", 6, math.inf, math.inf, 1.0, 2.0))
    svc._changed()
    _, text = svc.snapshot_json()
    fit = json.loads(text)["calibration"]["fit"]
    assert fit["rms_m"] == "inf" and fit["n_points"] == 6
    assert _client(svc).get("/api/state").json()["calibration"]["fit"]["rms_m"] == "inf"
