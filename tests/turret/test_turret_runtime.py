"""The runtime: sessions in simulated time end to end, the session log, refusals, failures, signals,
the host watchdog, the CLI, and that importing the turret package loads no physics."""

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catmouse.data.sessionlog import SessionLogWriter, read_session, standard_columns
from catmouse.turret import __main__ as cli
from catmouse.turret.backends import BackendError, SimulatedServos
from catmouse.turret.calibration import CalibrationError, save_calibration, simulated_calibration
from catmouse.turret.policies import ScriptedDot, load_policy
from catmouse.turret.runtime import FakeClock, HostWatchdog, LaserGuard, TurretRuntime, turret_columns
from catmouse.turret.safety import SafetyConfig, SafetyLayer
from catmouse.turret.sources import ReplaySource

ROOT = Path(__file__).resolve().parents[2]


def _cat_log(path, seconds=30.0):
    cols = standard_columns(["cat_0", "mouse_0"])
    meta = {"rates": {"physics_hz": 50, "control_hz": 10},
            "room": {"width": 4.0, "height": 3.0, "furniture": []},
            "seed": 0}
    with SessionLogWriter(path, cols, meta) as w:
        for i in range(int(seconds * 50)):
            t = i / 50
            row = dict.fromkeys(cols, 0.0)
            row.update(t=t, cat_0_x=2.0 + 1.2 * math.cos(0.3 * t),
                       cat_0_y=1.5 + 0.9 * math.sin(0.3 * t), events="")
            w.write(row)
    return Path(str(path) + ".csv")


def _runtime(tmp_path, policy="builtin:keep_away", duration=20.0, source=None, backend=None, cal=None, **kw):
    cal = cal or simulated_calibration()
    clock = FakeClock()
    src = source or ReplaySource(_cat_log(tmp_path / "cat"))
    backend = backend or SimulatedServos(clock.now, home=(cal.servos.home_pan, cal.servos.home_tilt))
    pol = policy if not isinstance(policy, str) else load_policy(policy, rng=np.random.default_rng(0))
    safety = SafetyLayer(cal, SafetyConfig())
    rt = TurretRuntime(cal, backend, src, pol, safety, clock, duration=duration,
                       log_path=tmp_path / "session", **kw)
    return rt, backend, safety


def test_session_in_simulated_time_writes_the_log(tmp_path):
    rt, backend, safety = _runtime(tmp_path, duration=20.0)
    summary = rt.run()
    assert summary.end_reason == "duration" and summary.ticks == 1000
    assert backend.closed and backend.laser_state is False and backend.commanded == (90.0, 80.0)
    log = read_session(tmp_path / "session")
    assert list(log.columns) == turret_columns(["cat_0"])
    assert log.n_rows == 1000
    assert np.allclose(log.column("t"), np.arange(1000) * 0.02, atol=1e-9)
    assert (log.meta["end_reason"] == "duration"
            and log.meta["turret_calibration"]["kind"] == "catmouse.turret.calibration")
    # the last row may show the laser on; the sidecar says when it went off, after the last tick
    assert (log.meta["laser_off_t"] == pytest.approx(20.0, abs=1e-9)
            and log.column("t")[-1] < log.meta["laser_off_t"])
    timing = log.meta["loop_timing"]
    assert timing["ticks"] == 1000 and timing["missed_deadlines"] == 0 and timing["realtime"] is False
    assert timing["max_period_s"] == pytest.approx(0.02, abs=1e-9)
    cal = simulated_calibration()  # the commanded angles respect the limits; the actual ones lag behind
    assert ((log.column("pan_cmd") >= cal.servos.pan_min).all()
            and (log.column("pan_cmd") <= cal.servos.pan_max).all())
    assert ((log.column("tilt_cmd") >= cal.servos.tilt_min).all()
            and (log.column("tilt_cmd") <= cal.servos.tilt_max).all())
    lag = np.abs(log.column("pan_cmd") - log.column("pan"))
    assert lag.max() > 0.1  # the simulated servos really lag
    assert log.column("laser_on").mean() > 0.9
    # the runaway dot keeps away from the cat; never inside the keep-out while the laser is on
    on = log.column("laser_on") == 1
    d = np.hypot(log.column("cat_0_x") - log.column("mouse_0_x"),
                 log.column("cat_0_y") - log.column("mouse_0_y"))
    assert d[on].min() >= 0.3
    reasons = {r for s in log.column("safety") for r in s.split(";") if r}
    assert reasons <= {"slew_limit", "keepout", "beam_over_head", "beam_blocked", "out_of_range",
                       "outside_arena", "hold_pan"}  # only moves and blanking: no invalid input, no stop
    assert log.column("cat_0_tracked")[0] == 1  # this tick's fix is in hand on the first row


def test_replay_end_ends_the_session(tmp_path):
    src = ReplaySource(_cat_log(tmp_path / "short", seconds=2.0))
    rt, backend, _ = _runtime(tmp_path, source=src, duration=30.0)
    summary = rt.run()
    assert summary.end_reason == "source_finished" and 95 <= summary.ticks <= 102
    assert backend.laser_state is False


def test_refuses_to_run_uncalibrated(tmp_path):
    cal = replace(simulated_calibration(), fit=None)
    with pytest.raises(CalibrationError, match="uncalibrated"):
        _runtime(tmp_path, cal=cal)


class _Boom:
    def __init__(self, after):
        self.n, self.after = 0, after

    def act(self, obs):
        self.n += 1
        if self.n > self.after:
            raise RuntimeError("policy bug")
        return (0.0, 0.0)


def test_policy_exception_stops_with_the_laser_off(tmp_path):
    rt, backend, safety = _runtime(tmp_path, policy=_Boom(after=50))
    summary = rt.run()
    assert summary.end_reason == "policy_error"
    assert safety.latched == "estop:policy_error" and backend.laser_state is False
    log = read_session(tmp_path / "session")
    assert log.column("laser_on")[-1] == 0 and "estop:policy_error" in log.column("safety")[-1]


class _NaN:
    def act(self, obs):
        return (float("nan"), 0.0) if obs.t > 1.0 else (0.1, 0.0)


def test_non_finite_action_latches_and_keeps_the_laser_off(tmp_path):
    rt, backend, safety = _runtime(tmp_path, policy=_NaN(), duration=3.0)
    rt.run()
    log = read_session(tmp_path / "session")
    t, on = log.column("t"), log.column("laser_on")
    assert on[t < 1.0].mean() > 0.9 and (on[t > 1.0 + 1e-9] == 0).all()
    assert safety.latched == "non_finite_input"
    assert any("non_finite_input" in s for s in log.column("safety"))


class _FailingServos(SimulatedServos):
    def __init__(self, clock, fail_at):
        super().__init__(clock)
        self.calls, self.fail_at, self.laser_calls = 0, fail_at, []

    def _write_angles(self, pan, tilt):
        self.calls += 1
        if self.calls == self.fail_at:
            raise OSError("I2C bus error")
        super()._write_angles(pan, tilt)

    def _write_laser(self, on):
        self.laser_calls.append(on)


def test_backend_failure_raises_clearly_and_turns_the_laser_off(tmp_path):
    clock = FakeClock()
    cal = simulated_calibration()
    backend = _FailingServos(clock.now, fail_at=30)
    src = ReplaySource(_cat_log(tmp_path / "cat"))
    rt = TurretRuntime(cal, backend, src, ScriptedDot("circle"), SafetyLayer(cal), clock, duration=10.0,
                       log_path=tmp_path / "session", preposition_s=0.0)
    with pytest.raises(BackendError, match="sim: OSError: I2C bus error"):
        rt.run()
    assert backend.laser_calls[-1] is False and backend.laser_state is False
    log = read_session(tmp_path / "session")  # the log is finalised all the same
    assert log.meta["ended_by"] == "BackendError" and log.n_rows == 29  # ticks 1-29; tick 30 failed


def test_realtime_setup_refused_changes_nothing(monkeypatch):
    """When the OS refuses SCHED_FIFO, realtime_on returns None and leaves the GC as it was (it
    froze it first), since realtime_off(None) restores nothing."""
    import gc

    from catmouse.turret.runtime import realtime_off, realtime_on

    def refuse(*args):
        raise PermissionError("no real-time priority here")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    before = gc.get_freeze_count()
    assert realtime_on(10) is None and gc.get_freeze_count() == before
    realtime_off(None)
    assert gc.get_freeze_count() == before


def test_laser_guard_signals():
    class B:
        laser_calls = []

        def laser(self, on):
            self.laser_calls.append(on)

    b = B()
    stops, estops = [], []
    g = LaserGuard(b, threading.Lock(), on_stop=stops.append, on_estop=estops.append)
    g._handle(signal.SIGTERM, None)
    g._handle(signal.SIGUSR1, None)
    assert stops == ["SIGTERM"] and estops == ["SIGUSR1"] and b.laser_calls == [False, False]
    before = signal.getsignal(signal.SIGINT)  # Python's default, or SIG_IGN when started in the background
    g.install()
    try:
        assert signal.getsignal(signal.SIGINT) == g._handle
    finally:
        g.uninstall()
    assert signal.getsignal(signal.SIGINT) is before


def test_host_watchdog_turns_the_laser_off_when_the_loop_stalls():
    clock = FakeClock()
    b = SimulatedServos(clock.now)
    b.set_angles(30.0, 40.0)
    b.laser(True)
    tripped = threading.Event()
    wd = HostWatchdog(b, threading.Lock(), timeout_s=0.05, on_trip=tripped.set)
    wd.start()
    try:
        assert tripped.wait(5.0)  # the loop never fed it
    finally:
        wd.stop()
    assert wd.trips == 1 and b.laser_state is False and b.commanded == b.home_angles


def test_cli_fast_run_and_refusals(tmp_path, capsys):
    cat = _cat_log(tmp_path / "cat")
    rc = cli.main(["run", "--policy", "scripted:figure8", "--backend", "sim", "--cat-source", f"replay:{cat}",
                   "--duration", "5", "--fast", "--log", str(tmp_path / "logs"), "--name", "s"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["ticks"] == 250 and summary["end_reason"] == "duration"
    assert read_session(tmp_path / "logs" / "s").n_rows == 250
    rc = cli.main(["run", "--policy", "scripted:circle", "--backend", "servokit", "--cat-source", "udp:0"])
    assert rc == 2 and "refusing to run uncalibrated" in capsys.readouterr().err
    save_calibration(simulated_calibration(), tmp_path / "cal.json")
    rc = cli.main(["run", "--policy", "scripted:circle", "--backend", "servokit", "--cat-source", "udp:0",
                   "--calibration", str(tmp_path / "cal.json"), "--state", str(tmp_path / "state.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "servokit: " in err and "Traceback" not in err  # no board here (or no library)
    rc = cli.main(["run", "--policy", "scripted:nope", "--backend", "sim", "--cat-source", "udp:0"])
    assert rc == 2 and "unknown scripted policy 'nope'" in capsys.readouterr().err
    rc = cli.main(["run", "--policy", "scripted:circle", "--backend", "sim", "--cat-source", "udp:0",
                   "--fast", "--duration", "1"])
    assert rc == 2 and "--fast runs in simulated time" in capsys.readouterr().err


def test_cli_calibrate(tmp_path, capsys):
    truth = simulated_calibration()
    pts = [(0.5, 0.8), (3.5, 0.8), (0.6, 2.6), (3.4, 2.6), (2.0, 1.5), (1.2, 2.0), (2.8, 1.1)]
    rows = ["pan,tilt,x,y"] + [f"{a[0]!r},{a[1]!r},{x},{y}" for (x, y) in pts
                               for a in [truth.angles_for(x, y)]]
    (tmp_path / "pairs.csv").write_text("\n".join(rows) + "\n")
    save_calibration(replace(truth, fit=None), tmp_path / "guess.json")
    rc = cli.main(["calibrate", str(tmp_path / "pairs.csv"), "--initial", str(tmp_path / "guess.json"),
                   "--out", str(tmp_path / "cal.json")])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["fit"]["method"] == "full" and out["fit"]["rms_m"] < 1e-6


def test_policy_file(tmp_path):
    (tmp_path / "pol.py").write_text(
        "class P:\n    def act(self, obs):\n        return (0.5, 0.0)\n\n"
        "def make_policy(dot_speed, rng):\n    assert dot_speed == 4.0\n    return P()\n")
    p = load_policy(str(tmp_path / "pol.py"), rng=np.random.default_rng(0))
    assert p.act(None) == (0.5, 0.0)
    with pytest.raises(ValueError, match="defines no make_policy"):
        (tmp_path / "empty.py").write_text("x = 1\n")
        load_policy(str(tmp_path / "empty.py"), rng=np.random.default_rng(0))


def test_sigterm_ends_a_real_time_session_cleanly(tmp_path):
    """A real-time run (udp source, no tracker: laser off) ended by SIGTERM finalises its log."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "catmouse.turret", "run", "--policy", "scripted:circle", "--backend", "sim",
         "--cat-source", "udp:0", "--duration", "30", "--log", str(tmp_path), "--name", "rt"],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL)
    deadline = time.monotonic() + 30
    partial = tmp_path / "rt.csv.partial"  # rows are flushed every 50 ticks: wait for the first batch
    while time.monotonic() < deadline and not (partial.exists() and partial.read_text().count("\n") >= 3):
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err.decode()
    summary = json.loads(out)
    assert summary["end_reason"] == "signal_SIGTERM" and summary["laser_on_fraction"] == 0.0
    log = read_session(tmp_path / "rt")
    assert log.meta["end_reason"] == "signal_SIGTERM" and (log.column("laser_on") == 0).all()
    assert "cat_unseen" in log.column("safety")[0]


def test_importing_the_turret_loads_no_physics_env_or_hardware():
    code = ("import sys, catmouse.turret, catmouse.turret.__main__, catmouse.turret.sim_source, "
            "catmouse.turret.runtime, catmouse.turret.sources; "
            "bad = [m for m in ('pymunk', 'catmouse.envs.single', 'pettingzoo', 'torch', 'board', "
            "'adafruit_servokit', 'pigpio', 'gpiozero', 'serial') if m in sys.modules]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_loading_a_learned_toy_loads_no_physics_env_learners_or_runner():
    run = ROOT / "results" / "toy_vs_stalker-v0" / "qlearning" / "seed_0"
    code = ("import sys; from catmouse.turret.policies import LearnedToy; "
            f"toy = LearnedToy({str(run)!r}); toy.prepare((4.0, 3.0), 1, 0.1); "
            "bad = [m for m in ('pymunk', 'catmouse.envs.single', 'catmouse.core.physics', 'pettingzoo', "
            "'torch', 'agents', 'benchmarks') if m in sys.modules]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("cat", ["stalker", "greedy"])
def test_hardware_in_the_loop_with_the_simulator(tmp_path, cat):
    pytest.importorskip("pymunk")
    from catmouse.turret.sim_source import make_sim_source

    cal = simulated_calibration()
    clock = FakeClock()
    src = make_sim_source(50.0, arena=(4.0, 3.0), seed=3, cat=cat, max_seconds=10.0)
    start = src.toy_start
    env_dots = []  # where the env's dot is at each tick, after the source stepped the env
    read = src.read

    def read_and_note(now):
        fixes = read(now)
        env_dots.append((src.env.world.x[-1], src.env.world.y[-1]))
        return fixes

    src.read = read_and_note
    backend = SimulatedServos(clock.now)
    policy = load_policy("scripted:run_away", rng=np.random.default_rng(3))
    rt = TurretRuntime(cal, backend, src, policy, SafetyLayer(cal), clock, duration=10.0,
                       log_path=tmp_path / "hil")
    summary = rt.run()
    log = read_session(tmp_path / "hil")
    assert summary.ticks == log.n_rows > 10
    assert summary.end_reason == "duration" or summary.end_reason.startswith("source_finished:")
    # the beam was pre-positioned on the env's dot with the laser off: the session starts there
    assert math.hypot(log.column("mouse_0_x")[0] - start[0], log.column("mouse_0_y")[0] - start[1]) < 0.02
    assert log.column("laser_on")[0] == 1
    assert "unobserved_columns" not in log.meta  # the simulator knows the cat's tiredness and interest
    assert (log.column("cat_0_interest") > 0).any()
    # the env's dot follows the real beam (where the simulated servos put it, a tick before) while
    # the laser is on; its acceleration limit lets it lag after the safety layer moves the beam, most
    # when the beam leaves a wall it was held at (lit there: up to ~0.7 m behind for a few ticks)
    beam = np.stack([log.column("mouse_0_x"), log.column("mouse_0_y")], axis=1)
    gap = np.hypot(*(np.array(env_dots[1:]) - beam[:-1]).T)[log.column("laser_on")[:-1] == 1]
    # a dot left behind: metres
    assert len(gap) > 100 and np.median(gap) < 0.25 and np.quantile(gap, 0.9) < 0.75


def test_behaviour_toy_adapter_and_builtin_prefix():
    pytest.importorskip("catmouse.behaviours")
    from catmouse.turret.policies import BehaviourToy, TurretObservation

    toy = load_policy("scripted:run_away", rng=np.random.default_rng(0), dot_speed=4.0)
    assert isinstance(toy, BehaviourToy)
    assert isinstance(load_policy("builtin:circle", rng=np.random.default_rng(0)), ScriptedDot)
    obs = TurretObservation(t=0.0, dt=0.02, dot=(2.0, 1.5), target=(2.0, 1.5), laser_on=True,
                            cats={"cat_0": (2.3, 1.5, -1.0, 0.0)}, arena=(4.0, 3.0), dot_speed=4.0)
    ax, ay = toy.act(obs)
    assert math.hypot(ax, ay) <= 1.0 + 1e-9
    assert ax < 0  # the cat comes from +x: the toy moves away from it
    with pytest.raises(ValueError, match="unknown scripted policy 'zzz'"):
        load_policy("scripted:zzz", rng=np.random.default_rng(0))


def test_no_global_rng_in_the_turret_or_the_session_log():
    import re

    files = (list((ROOT / "catmouse" / "turret").rglob("*.py"))
             + [ROOT / "catmouse" / "data" / "sessionlog.py"])
    pat = re.compile(r"np\.random\.(?!default_rng|Generator)\w+|^\s*import random|^\s*from "
                     r"random import", re.M)
    hits = [f"{f.name}: {m.group(0)}" for f in files for m in pat.finditer(f.read_text())]
    assert hits == []


def test_cli_aim_and_room_transform(tmp_path, capsys):
    rc = cli.main(["aim", "--backend", "sim", "--pan", "90", "--tilt", "45", "--laser", "--hold", "0.05"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["laser"] is True
    assert out["predicted_floor_point"] == pytest.approx(simulated_calibration().floor_point(90, 45))
    assert cli.main(["aim", "--backend", "sim", "--pan", "90", "--tilt", "45", "--hold", "99"]) == 2
    assert "--hold must be within" in capsys.readouterr().err
    save_calibration(simulated_calibration(), tmp_path / "cal.json")
    (tmp_path / "vr.csv").write_text("vr_x,vr_y,vr_z,x,y\n0,0.01,0,1,1\n1,0.01,0,2,1\n0,0.01,-1,1,2\n")
    rc = cli.main(["room-transform", str(tmp_path / "vr.csv"), "--calibration", str(tmp_path / "cal.json")])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["max_error_m"] < 1e-9
    from catmouse.turret.calibration import load_calibration

    tf = load_calibration(tmp_path / "cal.json").room_transform
    assert ((tf.theta, tf.tx, tf.ty) == pytest.approx((0.0, 1.0, 1.0), abs=1e-9)
            and tf.floor_y == pytest.approx(0.01))


# ---- the e-stop always wins; the watchdog on missed ticks; actions that are not numbers ----------


def test_estop_always_wins_over_the_tick_in_flight():
    """E-stop cycles against a real-clock loop at 500 Hz whose policy wants the laser on, through a
    backend that records every laser write: no laser-on write after estop() returned (the full
    figure: python -m benchmarks.turret_estop --cycles 10000)."""
    from benchmarks.turret_estop import estop_cycles

    res = estop_cycles(150, hz=500.0, seed=1)
    assert res["laser_on_writes_after_return"] == 0
    assert res["estop_lock_timeouts"] == 0 and res["cycles_never_lit"] == 0


def test_estop_waits_for_the_write_in_progress_and_refuses_it(tmp_path):
    rt, backend, safety = _runtime(tmp_path, policy=ScriptedDot("circle"))
    backend.add_interlock("latched", lambda: safety.latched)  # as run() does
    with backend.lock:
        backend.laser(True)
    writes = []
    backend._write_laser = writes.append
    in_write, returned = threading.Event(), []

    def tick():  # a tick that decided "laser on" before the stop and writes now
        with backend.lock:
            in_write.set()
            assert _wait_until(lambda: safety.latched is not None)
            backend.laser(True)
            writes.append("tick done")

    th = threading.Thread(target=tick)
    th.start()
    assert in_write.wait(5.0)
    returned.append(rt.estop("test"))
    th.join(5.0)
    assert returned == [True] and writes == [False, "tick done", False]
    assert backend.laser_state is False and backend.laser_refusals == 1
    assert backend.last_refusal == "latched: estop:test"


def _wait_until(pred, timeout=5.0):
    end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > end:
            return False
        time.sleep(0.001)
    return True


def test_estop_with_the_lock_held_too_long_still_refuses_the_next_write(tmp_path, caplog):
    rt, backend, safety = _runtime(tmp_path, policy=ScriptedDot("circle"))
    backend.add_interlock("latched", lambda: safety.latched)
    backend.lock.acquire()  # another thread would hold it; BackendLock.held() is per thread
    holder = threading.get_ident()
    try:
        res = []
        th = threading.Thread(target=lambda: res.append(rt.estop("test", timeout_s=0.05)))
        th.start()
        th.join(5.0)
        assert res == [False] and safety.latched == "estop:test" and backend.lock.held()
        assert threading.get_ident() == holder
        backend.laser(True)
        assert backend.laser_state is False and backend.laser_refusals == 1
    finally:
        backend.lock.release()
    assert "the backend lock was not free within 0.05 s" in caplog.text


def test_keys_latch_reset_and_quit(monkeypatch, tmp_path):
    import io

    rt, backend, safety = _runtime(tmp_path, policy=ScriptedDot("circle"))
    backend.laser(True)
    monkeypatch.setattr(sys, "stdin", io.StringIO("e\n"))
    rt._keys_thread()
    assert safety.latched == "estop:key" and backend.laser_state is False  # off before it returns
    monkeypatch.setattr(sys, "stdin", io.StringIO("r\nq\n"))
    rt._keys_thread()
    assert safety.latched is None and rt._stop_reason == "key_q"


def test_stop_signal_refuses_every_later_laser_on_without_waiting_for_the_lock():
    b = SimulatedServos(FakeClock().now)
    g = LaserGuard(b, b.lock, on_stop=lambda s: None)
    b.add_interlock("signal", g.refusal)
    b.laser(True)
    b.lock.acquire()  # the handler interrupted the thread that holds the lock: it must not block
    try:
        g._handle(signal.SIGTERM, None)
        assert b.laser_state is True  # no write from the handler
        b.laser(True)  # the write in progress: refused
        assert b.laser_state is False and b.last_refusal == "signal: SIGTERM: the session is ending"
    finally:
        b.lock.release()


def test_watchdog_turns_off_a_laser_left_on_under_a_latch():
    b = SimulatedServos(FakeClock().now)
    b.laser(True)
    latch = []
    wd = HostWatchdog(b, b.lock, timeout_s=60.0, latched=lambda: latch[0] if latch else None)
    wd.start()
    try:
        time.sleep(0.1)
        assert b.laser_state is True  # nothing latched
        latch.append("estop:signal_SIGUSR1")
        assert _wait_until(lambda: b.laser_state is False)
    finally:
        wd.stop()
    assert wd.trips == 0


class _Blocks:
    """Holds the dot; once, at t >= 0.5 s, blocks for 0.2 s (real time)."""

    def __init__(self):
        self.block = None

    def act(self, obs):
        if self.block is None and obs.t >= 0.5:
            t0 = time.perf_counter()
            time.sleep(0.2)
            self.block = (t0, time.perf_counter())
        return (0.0, 0.0)


class _Writes(SimulatedServos):
    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.writes = []

    def _write_laser(self, on):
        self.writes.append((time.perf_counter(), on))


def test_a_late_loop_has_the_laser_off_until_a_tick_runs_on_time(tmp_path):
    from benchmarks.turret_estop import StillCat
    from catmouse.turret.runtime import RealClock

    cal = simulated_calibration()
    clock = RealClock()
    backend = _Writes(clock.now, home=(cal.servos.home_pan, cal.servos.home_tilt))
    pol = _Blocks()
    safety = SafetyLayer(cal)
    rt = TurretRuntime(cal, backend, StillCat(), pol, safety, clock, hz=50.0, duration=1.2,
                       log_path=tmp_path / "session", preposition_s=1.0)
    summary = rt.run()
    b0, b1 = pol.block
    period = 0.02
    late_s = safety.cfg.late_periods * period
    last_on_before = max(t for t, on in backend.writes if on and t < b0)
    offs = [t for t, on in backend.writes if not on and b0 < t < b1]
    assert offs  # the watchdog's, while the loop was blocked in the policy
    assert late_s - 0.005 <= offs[0] - last_on_before <= late_s + 0.1  # fed just before that write
    assert not any(on for t, on in backend.writes if b0 < t <= b1 + 0.5 * period)
    log = read_session(tmp_path / "session")
    on, safety_col = log.column("laser_on"), log.column("safety")
    k = int(np.argmax(log.column("t") >= 0.5))  # the blocked tick
    assert on[k] == 0 and "laser_refused" in safety_col[k]  # it decided "on"; refused at the backend
    assert on[k + 1] == 0  # started late: not on time either
    assert on[k + 2:].max() == 1  # a tick on time again: lit
    assert summary.loop_timing["late_loop_trips"] >= 1 and summary.host_watchdog_trips == 0
    assert safety.latched is None  # the 500 ms trip (home + latch) did not fire


@pytest.mark.parametrize("action, named", [(("0.5", True), "'0.5' is a str"), ((True, 0), "True is a bool"),
                                           ((np.float32(0.1), np.bool_(True)), "True_ is a bool")])
def test_an_action_that_is_not_numbers_is_refused_like_a_non_finite_one(tmp_path, action, named):
    class P:
        def act(self, obs):
            return action if obs.t > 1.0 else (0.1, 0.0)

    rt, backend, safety = _runtime(tmp_path, policy=P(), duration=2.0)
    rt.run()
    log = read_session(tmp_path / "session")
    t, on = log.column("t"), log.column("laser_on")
    assert on[t < 1.0].mean() > 0.9 and (on[t > 1.0 + 1e-9] == 0).all()
    assert safety.latched == "non_finite_input"
    detail = [i.detail for i in safety.interventions if i.reason == "non_finite_input"]
    assert len(detail) == 1 and named in detail[0] and detail[0].startswith("policy action")
