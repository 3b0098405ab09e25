"""The web console's server side, in process: sessions started, e-stopped and stopped through the
API, bad requests refused with the field named (and nothing started), the token on non-loopback
binds, calibration pairs fitted and saved as the CLI's files, and the runtime's per-tick view."""

import math
import threading
import time

import numpy as np
import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402

from catmouse.turret import __main__ as cli  # noqa: E402
from catmouse.turret.backends import SimulatedServos  # noqa: E402
from catmouse.turret.calibration import load_calibration, save_calibration, simulated_calibration  # noqa: E402
from catmouse.turret.console import Console, is_loopback, make_app, pairs_csv_path  # noqa: E402
from catmouse.turret.policies import ScriptedDot  # noqa: E402
from catmouse.turret.runtime import FakeClock, RealClock, TurretRuntime  # noqa: E402
from catmouse.turret.safety import CatFix, SafetyLayer  # noqa: E402


class StillCat:
    """A cat sitting in the far corner (fresh fixes every read)."""

    def read(self, now):
        return [CatFix("cat_0", now, 3.6, 2.6, now)]


def _console(tmp_path, duration=None):
    cal = simulated_calibration()
    clock = RealClock()
    made = []

    def make_runtime(mode, policy, calibration, on_tick):
        rt = TurretRuntime(calibration, SimulatedServos(clock.now), StillCat(), policy or ScriptedDot("circle"),
                           SafetyLayer(calibration), clock, duration=duration, log_path=tmp_path / f"s{len(made)}",
                           on_tick=on_tick, require_fit=mode == "play", preposition_s=0.3)
        made.append((mode, rt))
        return rt

    console = Console(make_runtime, cal, cal, tmp_path / "cal.json", clock=clock.now)
    return console, made


@pytest.fixture
def running(tmp_path):
    console, made = _console(tmp_path)
    stop = threading.Event()
    th = threading.Thread(target=console.serve_sessions, args=(stop,), daemon=True)
    th.start()
    yield console, made
    if console.runtime is not None:
        console.runtime.request_stop("test_end")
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
    console, made = _console(tmp_path)
    c = TestClient(make_app(console))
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
        r = c.post(path, content=body, headers={"content-type": "application/json"})
        assert r.status_code == 422, (path, body, r.text)
        d = r.json()["detail"]
        assert d["field"] == field and field in d["error"], (path, body, d)
    assert made == [] and console.mode == "idle" and console.aim_policy.point is None
    assert console._queue.empty()  # nothing was queued: nothing reaches the servos
    # commands that do not fit the state: 409 with the reason
    r = c.post("/api/stop")
    assert r.status_code == 409 and "no session" in r.json()["detail"]["error"]
    r = c.post("/api/fit", json={"quick": True})
    assert r.status_code == 422 and r.json()["detail"]["field"] == "pairs" and "at least 4" in r.json()["detail"]["error"]
    r = c.post("/api/save")
    assert r.status_code == 409 and "fit" in r.json()["detail"]["error"]
    r = c.post("/api/jog", json={"dpan": 1.0})
    assert r.status_code == 409 and "aim session" in r.json()["detail"]["error"]


def test_token_required_off_loopback(tmp_path):
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.20")
    console, made = _console(tmp_path)
    c = TestClient(make_app(console, token="s3cret"))
    for path, body in (("/api/start", None), ("/api/estop", None), ("/api/aim", {"x": 1.0, "y": 1.0})):
        r = c.post(path, json=body)
        assert r.status_code == 401 and r.json()["detail"]["field"] == "X-Console-Token", path
        r = c.post(path, json=body, headers={"X-Console-Token": "wrong"})
        assert r.status_code == 401, path
    assert made == [] and console.mode == "idle" and console.latched is None and console._queue.empty()
    refused = [e["text"] for e in console.events if e["text"].startswith("refused")]
    assert len(refused) == 6 and "no token" in refused[0] and "wrong token" in refused[1]
    assert c.get("/api/state").status_code == 200  # reading needs no token
    assert c.get("/api/static").json()["token_required"] is True
    r = c.post("/api/estop", headers={"X-Console-Token": "s3cret"})
    assert r.status_code == 200 and console.latched == "estop:console"


def test_estop_latches_across_sessions_until_reset(running, tmp_path):
    console, made = running
    c = TestClient(make_app(console))
    assert c.post("/api/start").status_code == 200
    _wait(lambda: console._view is not None and console._view.laser_on)
    assert c.post("/api/start").status_code == 409  # one session at a time
    assert c.post("/api/aim", json={"x": 1.0, "y": 1.0}).status_code == 409  # no aiming while playing
    assert c.post("/api/estop").status_code == 200
    seq = console._seq
    _wait(lambda: console._seq > seq + 5)
    v = console._view
    assert not v.laser_on and v.latched == "estop:console" and "estop:console" in v.reasons
    assert c.post("/api/stop").status_code == 200
    _wait(lambda: console.mode == "idle")
    assert console.latched == "estop:console"
    r = c.post("/api/start")  # still latched: refused until the reset
    assert r.status_code == 409 and "reset" in r.json()["detail"]["error"]
    assert c.post("/api/reset").status_code == 200 and console.latched is None
    assert c.post("/api/start").status_code == 200
    _wait(lambda: console.mode == "play" and console._view is not None and console._view.laser_on)
    assert c.post("/api/stop").status_code == 200
    _wait(lambda: console.mode == "idle")
    snap = c.get("/api/state").json()
    assert [s["end_reason"] for s in snap["sessions"]] == ["console_stop", "console_stop"]
    assert [m for m, _ in made] == ["play", "play"]


def test_calibration_pairs_fit_and_save_like_the_cli(running, tmp_path):
    console, made = running
    c = TestClient(make_app(console))
    points = [(1.0, 0.8), (3.0, 0.8), (2.0, 1.2), (1.4, 1.9), (2.6, 1.9), (2.0, 2.4)]
    for x, y in points:
        assert c.post("/api/aim", json={"x": x, "y": y}).status_code == 200
        _wait(lambda: console.mode == "aim" and console._view is not None and console._view.settled
              and math.dist(console._view.target, (x, y)) < 1e-9)
        time.sleep(0.1)
        r = c.post("/api/pairs", json={"x": x, "y": y})
        assert r.status_code == 200, r.text
    assert len(made) == 1 and made[0][0] == "aim"  # one aim session for all the clicks
    cal = simulated_calibration()
    for (pan, tilt, x, y), (px, py) in zip(console.pairs, points):
        assert (x, y) == (px, py)
        want = cal.angles_for(px, py)
        assert abs(pan - want[0]) < 1e-6 and abs(tilt - want[1]) < 1e-6
    fit = c.post("/api/fit", json={"quick": False}).json()["fit"]
    assert fit["n_points"] == 6 and fit["rms_m"] < 1e-3
    saved = c.post("/api/save").json()
    assert saved["in_use"] is True
    # the CLI on the pairs the console wrote writes the same calibration file, byte for byte
    guess = tmp_path / "guess.json"
    save_calibration(simulated_calibration(), guess)
    out = tmp_path / "cli.json"
    code = cli.main(["calibrate", str(pairs_csv_path(tmp_path / "cal.json")), "--initial", str(guess), "--out", str(out)])
    assert code == 0
    assert out.read_bytes() == (tmp_path / "cal.json").read_bytes()
    assert load_calibration(out).fit.rms_m == fit["rms_m"]
    c.post("/api/stop")


def test_aim_session_ends_after_the_hold(monkeypatch, tmp_path):
    import catmouse.turret.console as mod

    monkeypatch.setattr(mod, "AIM_HOLD_S", 0.5)
    console, made = _console(tmp_path)
    stop = threading.Event()
    th = threading.Thread(target=console.serve_sessions, args=(stop,), daemon=True)
    th.start()
    try:
        console.aim(1.0, 1.0)
        _wait(lambda: console.sessions, timeout=10)
        assert console.sessions[0]["end_reason"] == "aim_hold_timeout" and console.mode == "idle"
    finally:
        stop.set()
        th.join(5)


def test_tick_view_matches_the_log(tmp_path):
    """The view handed to on_tick is the tick the log row records."""
    from catmouse.data.sessionlog import read_session

    cal = simulated_calibration()
    clock = FakeClock()
    views = []
    rt = TurretRuntime(cal, SimulatedServos(clock.now), StillCat(), ScriptedDot("circle"), SafetyLayer(cal), clock,
                       duration=2.0, log_path=tmp_path / "s", on_tick=views.append)
    rt.run()
    log = read_session(tmp_path / "s")
    assert len(views) == log.n_rows == 100
    assert np.array_equal([v.t for v in views], log.column("t"))
    assert np.array_equal([int(v.laser_on) for v in views], log.column("laser_on"))
    assert np.array_equal([v.pan for v in views], log.column("pan_cmd"))
    assert [v.cats[0][1] for v in views[:1]] == [(3.6, 2.6)]
    assert views[-1].keepout and views[-1].keepout[0][2] == pytest.approx(0.2 + 0.15)  # no heading: widened
    assert views[-1].duration == 2.0 and views[-1].session_limit_s == 1200.0 and views[-1].rest_left_s == 0.0


def test_the_console_command_stops_on_sigint_even_when_started_with_it_ignored(tmp_path):
    """A shell starts background jobs with SIGINT ignored; the console still stops on it between
    sessions, and says so (during a session the runtime's LaserGuard handles it, as in `run`)."""
    import os
    import re
    import signal
    import subprocess
    import sys
    import urllib.request
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "out.txt"
    proc = subprocess.Popen(
        [sys.executable, "-m", "catmouse.turret", "console", "--policy", "builtin:runaway", "--backend", "sim",
         "--cat-source", "sim", "--port", "0", "--log", str(tmp_path), "--name", "c",
         "--calibration-out", str(tmp_path / "cal.json")],
        cwd=root, stdout=out.open("w"), stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"},
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        _wait(lambda: "http://" in out.read_text(), timeout=60)
        url = re.search(r"(http://\S+)", out.read_text()).group(1)
        urllib.request.urlopen(urllib.request.Request(url + "api/start", method="POST", data=b""), timeout=10)
        _wait(lambda: b'"mode": "play"' in urllib.request.urlopen(url + "api/state", timeout=10).read(), timeout=30)
        urllib.request.urlopen(urllib.request.Request(url + "api/stop", method="POST", data=b""), timeout=10)
        _wait(lambda: b'"mode": "idle"' in urllib.request.urlopen(url + "api/state", timeout=10).read(), timeout=30)
        proc.send_signal(signal.SIGINT)  # between sessions: the console's own handler
        assert proc.wait(30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    from catmouse.data.sessionlog import read_session

    assert read_session(tmp_path / "c_play1").meta["end_reason"] == "console_stop"
    assert "console stopped: laser off, servos home" in out.read_text()


def test_console_command_refuses_bad_options_before_serving(tmp_path, capsys):
    base = ["console", "--backend", "sim", "--cat-source", "sim", "--calibration-out", str(tmp_path / "c.json")]
    assert cli.main([*base, "--policy", "builtin:runaway", "--port", "99999"]) == 2
    assert "cannot listen on 127.0.0.1:99999" in capsys.readouterr().err
    assert cli.main([*base, "--policy", "nope:x", "--port", "0"]) == 2
    assert "policy nope:x" in capsys.readouterr().err


def test_snapshot_is_strict_json_with_an_infinite_residual(tmp_path):
    """A fit whose residual is infinite (a pair's beam misses the floor) must not break the pushes."""
    import json
    from dataclasses import replace

    from catmouse.turret.calibration import FitReport

    console, _ = _console(tmp_path)
    cal = simulated_calibration()
    console.fitted = replace(cal, fit=FitReport("full", 6, math.inf, math.inf, 1.0, 2.0))
    console._changed()
    _, text = console.snapshot_json()
    fit = json.loads(text)["calibration"]["fit"]
    assert fit["rms_m"] == "inf" and fit["n_points"] == 6
