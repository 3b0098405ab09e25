"""``python -m catmouse.turret``: run a turret session, fit a calibration.

Run a session::

    python -m catmouse.turret run --policy scripted:circle --backend sim --cat-source replay:FILE \\
        --hz 50 --duration 60 --log runs/turret --calibration cal.json

``--policy``      ``scripted:NAME`` (the scripted toys of catmouse.behaviours: still, random_walk,
                  circle, figure8, run_away), ``builtin:NAME`` (still, circle, figure8, runaway,
                  wander), ``run:DIR`` (a toy learned by ``python -m benchmarks.run --algo
                  qlearning|mc_control``: its run directory, e.g.
                  results/toy_vs_stalker-v0/mc_control/seed_2, or a .npz in it), a ``.py`` file
                  with ``make_policy()``, or ``module:factory``.
``--backend``     ``sim``, ``servokit`` (PCA9685), ``pigpio``, ``gpiozero``, ``serial``.
``--cat-source``  ``sim`` (the simulator with a scripted cat, ``--sim-cat``), ``replay:FILE`` (a
                  session log), ``udp:PORT`` (JSON datagrams),
                  ``vive:PORT`` (triad_openvr udp_emitter.py datagrams).
``--calibration`` the calibration JSON; required for real backends (the runtime refuses to run
                  uncalibrated); with ``--backend sim`` the simulated turret's own is the default.
``--fast``        simulated time, as fast as the CPU allows (``sim`` backend with a ``sim`` or
                  ``replay:`` source only).

Serve the web console (live map, start/stop, emergency stop, calibration by clicks; see
catmouse.turret.console) with the same options as ``run``, plus ``--host``, ``--port``, ``--token``
and ``--calibration-out``::

    python -m catmouse.turret console --policy scripted:run_away --backend sim --cat-source sim \\
        --log runs/turret

Fit a calibration from measured pairs (a CSV with columns ``pan,tilt,x,y``: the servo angles at
which the dot sat on a floor mark, and the mark's room coordinates)::

    python -m catmouse.turret calibrate pairs.csv --initial guess.json --out cal.json [--quick]

``guess.json`` is a calibration file with a tape-measured pose (see docs/turret.md);
``python -m catmouse.turret sim-calibration --out guess.json`` writes a template.
``python -m catmouse.turret aim --backend B --pan P --tilt T [--laser]`` points the turret while
you measure; ``python -m catmouse.turret room-transform samples.csv --calibration cal.json`` adds
the SteamVR → room transform for ``vive:`` trackers.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from catmouse.turret.backends import BACKENDS, BackendError
from catmouse.turret.calibration import (
    MAX_FLOOR_ERROR_M,
    CalibrationError,
    fit_calibration,
    load_calibration,
    save_calibration,
    simulated_calibration,
)


def _state_path(args) -> Path | None:
    if args.state:
        return Path(args.state)
    if args.backend == "sim":
        return None
    base = Path(os.environ.get("XDG_STATE_HOME", Path.home() / ".local" / "state")) / "catmouse"
    base.mkdir(parents=True, exist_ok=True)
    return base / "turret_session.json"


def _make_backend(args, cal, clock):
    home = (cal.servos.home_pan, cal.servos.home_tilt)
    kw = dict(home=home, actuation_range=args.actuation_range)
    if args.backend == "sim":
        from catmouse.turret.backends import SimulatedServos
        return SimulatedServos(clock.now, **kw)
    pulse = dict(min_us=args.min_us, max_us=args.max_us)
    if args.backend == "servokit":
        return BACKENDS["servokit"](args.pan_channel, args.tilt_channel, args.laser_channel,
                                    address=int(args.i2c_address, 0), **kw, **pulse)
    if args.backend == "pigpio":
        return BACKENDS["pigpio"](args.pan_pin, args.tilt_pin, args.laser_pin, host=args.pigpio_host,
                                  port=args.pigpio_port, **kw, **pulse)
    if args.backend == "gpiozero":
        return BACKENDS["gpiozero"](args.pan_pin, args.tilt_pin, args.laser_pin, **kw, **pulse)
    if args.backend == "serial":
        return BACKENDS["serial"](args.serial_port, args.baud, **kw)
    raise ValueError(f"--backend must be one of {sorted(BACKENDS)}, got {args.backend!r}")


def _make_source(spec: str, args, cal, cat_ids):
    kind, _, rest = spec.partition(":")
    if kind == "sim" and not rest:
        from catmouse.turret.sim_source import make_sim_source
        return make_sim_source(args.hz, arena=(cal.arena.width, cal.arena.height),
                               prohibited=cal.arena.prohibited, seed=args.seed, n_cats=len(cat_ids),
                               cat=args.sim_cat, layout=args.sim_layout,
                               max_seconds=(args.duration or 3600.0) + 10)
    if kind == "replay" and rest:
        from catmouse.turret.sources import ReplaySource
        return ReplaySource(rest, cat_ids)
    if kind in ("udp", "vive") and rest:
        try:
            port = int(rest)
        except ValueError:
            raise ValueError(f"--cat-source {spec!r}: the port must be an integer") from None
        from catmouse.turret.sources import UdpSource, ViveSource
        if kind == "udp":
            return UdpSource(port, default_id=cat_ids[0])
        return ViveSource(port, cal.room_transform, cat_id=cat_ids[0])
    raise ValueError(f"--cat-source must be sim, replay:FILE, udp:PORT or vive:PORT, got {spec!r}")


def _calibration(args):
    if args.calibration:
        return load_calibration(args.calibration)
    if args.backend == "sim":
        return simulated_calibration()
    raise CalibrationError(f"--backend {args.backend}: refusing to run uncalibrated; pass --calibration FILE "
                           "(fit one with `python -m catmouse.turret calibrate`)")


def _session_parts(args):
    """What every session of a command shares: the safety config, the cat ids, the clock and the
    session budget (one budget, so that rest is enforced across the console's sessions too)."""
    from catmouse.turret.runtime import FakeClock, RealClock
    from catmouse.turret.safety import SafetyConfig, SessionBudget

    cfg = SafetyConfig.from_dict(json.loads(Path(args.safety).read_text())) if args.safety else SafetyConfig()
    cat_ids = tuple(f"cat_{i}" for i in range(args.cats))
    clock = FakeClock() if getattr(args, "fast", False) else RealClock()
    budget = SessionBudget(cfg.session_limit_s, cfg.rest_s, state_path=_state_path(args))
    return cfg, cat_ids, clock, budget


def _build_runtime(args, cal, parts, policy=None, *, log_name=None, keys=False, duration="args", **kw):
    """One session's runtime: a fresh safety layer (sharing ``parts``' budget), backend, cat source
    and policy (``args.policy`` unless ``policy`` is given), and the session log."""
    from catmouse.turret.policies import load_policy
    from catmouse.turret.runtime import TurretRuntime
    from catmouse.turret.safety import SafetyLayer

    cfg, cat_ids, clock, budget = parts
    if policy is None:
        policy = load_policy(args.policy, rng=np.random.default_rng(args.seed), dot_speed=args.dot_speed)
    safety = SafetyLayer(cal, cfg, cat_ids, budget)
    backend = _make_backend(args, cal, clock)
    try:
        source = _make_source(args.cat_source, args, cal, cat_ids)
    except BaseException:
        backend.close()
        raise
    log_path = None
    if args.log:
        d = Path(args.log)
        d.mkdir(parents=True, exist_ok=True)
        log_path = d / (log_name or time.strftime("turret_%Y%m%d-%H%M%S"))
    return TurretRuntime(cal, backend, source, policy, safety, clock, hz=args.hz,
                         duration=args.duration if duration == "args" else duration,
                         dot_speed=args.dot_speed, log_path=log_path, keys=keys,
                         max_residual_m=args.max_residual, rt_priority=args.rt_priority,
                         meta={"seed": args.seed, "policy": args.policy, "cat_source": args.cat_source,
                               "command": " ".join(sys.argv)}, **kw)


def _service(args, cal, initial, *, keys: bool, static: dict | None = None, name: str | None = None):
    """The runtime service (catmouse.turret.service) both ``run`` and ``console`` run their
    sessions in: sessions ``<name>_play1``, ``<name>_aim1``, ... (``run``: its ``--name``)."""
    from catmouse.turret.service import TurretService

    parts = _session_parts(args)
    count = {"play": 0, "aim": 0}

    def make_runtime(mode, policy, calibration, on_tick):
        count[mode] += 1
        log_name = args.name if name is None else f"{name}_{mode}{count[mode]}"
        return _build_runtime(args, calibration, parts, policy, log_name=log_name, keys=keys,
                              duration=None if mode == "aim" else args.duration, on_tick=on_tick,
                              require_fit=mode == "play")

    return TurretService(make_runtime, cal, initial,
                         getattr(args, "calibration_out", "turret_calibration.json"),
                         max_residual_m=args.max_residual, clock=parts[2].now, static=static)


def cmd_run(args) -> int:
    cal = _calibration(args)
    cal.require_fitted(args.max_residual)
    if args.fast:
        if args.backend != "sim" or not (args.cat_source == "sim" or args.cat_source.startswith("replay:")):
            raise ValueError("--fast runs in simulated time: it needs --backend sim and a sim or "
                             "replay: cat source")
        if args.duration is None:
            raise ValueError("--fast needs --duration")
    service = _service(args, cal, cal, keys=not args.fast)
    service.run_one("play", raise_errors=True)
    print(json.dumps(service.last_summary.to_dict(), indent=2))
    return 0


def cmd_console(args) -> int:
    """Serve the web console until Ctrl-C: this process runs the sessions (the runtime service);
    the web server is a child process, a client of it (catmouse.turret.console). When the web
    process dies, the running session ends (laser off, servos home) and the command exits with 1."""
    import signal
    import threading

    from catmouse.turret.console import WebProcess
    from catmouse.turret.policies import load_policy
    from catmouse.turret.service import AIM_HOLD_S

    cal = initial = _calibration(args)
    # fail now, not at Start
    load_policy(args.policy, rng=np.random.default_rng(args.seed), dot_speed=args.dot_speed)
    w, h = cal.arena.width, cal.arena.height
    static = {"arena": [w, h], "prohibited": [[list(p) for p in poly] for poly in cal.arena.prohibited],
              "turret": [cal.pose.x, cal.pose.y], "hz": args.hz,
              "cats": [f"cat_{i}" for i in range(args.cats)], "policy": args.policy, "backend": args.backend,
              "cat_source": args.cat_source, "duration": args.duration,
              "calibration_out": args.calibration_out, "aim_hold_s": AIM_HOLD_S}
    service = _service(args, cal, initial, keys=False, static=static,
                       name=args.name or time.strftime("console_%Y%m%d-%H%M%S"))
    web = WebProcess(service, args.host, args.port, args.token)
    web.start()
    print(f"turret console on {web.page_url}", flush=True)
    print(f"token: {web.token}  (every state-changing request needs it in X-Console-Token; the URL above "
          f"carries it)  web process {web.proc.pid}", flush=True)
    stop = threading.Event()

    def interrupted(signum, frame):  # between sessions; during one the runtime's LaserGuard handles it
        raise KeyboardInterrupt

    # Installed explicitly, SIGINT too: a process started in the background by a shell inherits
    # SIGINT ignored, and the console must still stop on it.
    old = {s: signal.signal(s, interrupted) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        service.serve_sessions(stop)
    except KeyboardInterrupt:
        pass
    finally:
        stop.set()
        if service.runtime is not None:
            service.runtime.request_stop("console_exit")
        lost = service.web_lost.is_set()
        web.stop()
        for s, h in old.items():
            signal.signal(s, h)
    if lost:
        print(f"error: the console's web process ended (exit code {web.exitcode}); the session "
              "ended: laser off, servos home", file=sys.stderr)
        return 1
    print("console stopped: laser off, servos home", file=sys.stderr)
    return 0


def cmd_calibrate(args) -> int:
    initial = load_calibration(args.initial) if args.initial else simulated_calibration()
    rows = list(csv.DictReader(Path(args.pairs).read_text().splitlines()))
    for k in ("pan", "tilt", "x", "y"):
        if rows and k not in rows[0]:
            raise CalibrationError(f"{args.pairs}: needs columns pan,tilt,x,y; missing {k!r}")
    try:
        angles = [[float(r["pan"]), float(r["tilt"])] for r in rows]
        points = [[float(r["x"]), float(r["y"])] for r in rows]
    except ValueError as e:
        raise CalibrationError(f"{args.pairs}: {e}") from None
    try:
        cal = fit_calibration(angles, points, initial, level=args.quick,
                              max_floor_error_m=args.max_floor_error)
    except CalibrationError as e:
        raise CalibrationError(f"{args.pairs}: no calibration written: {e}") from None
    save_calibration(cal, args.out)
    print(json.dumps({"out": args.out, "fit": cal.fit.to_dict(), "pose": cal.pose.to_dict(),
                      "tilt_zero": cal.servos.tilt_zero}, indent=2))
    ok = cal.fit.rms_m <= args.max_residual
    if not ok:
        print(f"residual {cal.fit.rms_m:.3f} m is above {args.max_residual} m: the runtime will refuse this "
              "calibration; re-measure the points", file=sys.stderr)
    return 0 if ok else 1


def cmd_aim(args) -> int:
    """Point the turret at servo angles (for calibration); the laser only with --laser, for --hold s."""
    from catmouse.turret.runtime import LaserGuard, RealClock

    if not 0 < args.hold <= 30:
        raise ValueError(f"--hold must be within (0, 30] s, got {args.hold!r}")
    cal = load_calibration(args.calibration) if args.calibration else simulated_calibration()
    clock = RealClock()
    backend = _make_backend(args, cal, clock)
    guard = LaserGuard(backend, backend.lock)
    backend.add_interlock("signal", guard.refusal)  # Ctrl-C refuses the laser from then on
    guard.install()
    try:
        backend.set_angles(args.pan, args.tilt)
        backend.laser(bool(args.laser))
        hit = cal.floor_point(args.pan, args.tilt)
        print(json.dumps({"pan": args.pan, "tilt": args.tilt, "laser": bool(args.laser),
                          "predicted_floor_point": hit}))
        end = time.monotonic() + args.hold
        while time.monotonic() < end and not guard.signals_seen:
            time.sleep(0.05)
    finally:
        try:
            backend.laser(False)
        finally:
            backend.close()
            guard.uninstall()
    return 0


def cmd_room_transform(args) -> int:
    """Fit the SteamVR → room transform from a CSV vr_x,vr_y,vr_z,x,y and store it in a calibration."""
    from dataclasses import replace

    from catmouse.turret.calibration import fit_room_transform

    rows = list(csv.DictReader(Path(args.samples).read_text().splitlines()))
    try:
        vr = [[float(r["vr_x"]), float(r["vr_y"]), float(r["vr_z"])] for r in rows]
        room = [[float(r["x"]), float(r["y"])] for r in rows]
    except (KeyError, ValueError) as e:
        raise CalibrationError(f"{args.samples}: needs columns vr_x,vr_y,vr_z,x,y ({e})") from None
    tf = fit_room_transform(vr, room)
    cal = replace(load_calibration(args.calibration), room_transform=tf)
    save_calibration(cal, args.out or args.calibration)
    res = [math.dist(tf.apply(*v)[:2], r) for v, r in zip(vr, room)]
    print(json.dumps({"room_transform": tf.to_dict(), "max_error_m": max(res)}, indent=2))
    return 0


def cmd_sim_calibration(args) -> int:
    save_calibration(simulated_calibration(), args.out)
    print(args.out)
    return 0


def _backend_args(r: argparse.ArgumentParser) -> None:
    g = r.add_argument_group("backend wiring")
    g.add_argument("--actuation-range", type=float, default=180.0,
                   help="servo travel (deg) for min-us..max-us (default: %(default)s)")
    g.add_argument("--min-us", type=float, default=500.0,
                   help="servo pulse (us) at one end of the travel (default: %(default)s)")
    g.add_argument("--max-us", type=float, default=2500.0,
                   help="servo pulse (us) at the other end (default: %(default)s)")
    g.add_argument("--pan-channel", type=int, default=0,
                   help="servokit: PCA9685 channel of the pan servo (default: %(default)s)")
    g.add_argument("--tilt-channel", type=int, default=1,
                   help="servokit: PCA9685 channel of the tilt servo (default: %(default)s)")
    g.add_argument("--laser-channel", type=int, default=2,
                   help="servokit: PCA9685 channel switching the laser (default: %(default)s)")
    g.add_argument("--i2c-address", default="0x40", help="servokit: the PCA9685's I2C address "
                   "(default: %(default)s)")
    g.add_argument("--pan-pin", type=int, default=17,
                   help="pigpio/gpiozero: BCM GPIO of the pan servo (default: %(default)s)")
    g.add_argument("--tilt-pin", type=int, default=18,
                   help="pigpio/gpiozero: BCM GPIO of the tilt servo (default: %(default)s)")
    g.add_argument("--laser-pin", type=int, default=27,
                   help="pigpio/gpiozero: BCM GPIO switching the laser (default: %(default)s)")
    g.add_argument("--pigpio-host", default="localhost", help="pigpio: the pigpiod host "
                   "(default: %(default)s)")
    g.add_argument("--pigpio-port", type=int, default=8888, help="pigpio: the pigpiod port "
                   "(default: %(default)s)")
    g.add_argument("--serial-port", default="/dev/ttyUSB0", help="serial: the ESP32's device "
                   "(default: %(default)s)")
    g.add_argument("--baud", type=int, default=115200, help="serial: baud rate (default: %(default)s)")


def _session_args(r: argparse.ArgumentParser, console: bool) -> None:
    """The options of a session, shared by ``run`` and ``console``."""
    from catmouse.turret.policies import policy_help

    r.add_argument("--policy", required=True, help=f"(required) {policy_help()}")
    r.add_argument("--backend", required=True, choices=sorted(BACKENDS), help="(required) the servo driver: "
                   "sim (simulated servos), servokit (PCA9685), pigpio, gpiozero, serial (ESP32)")
    r.add_argument("--cat-source", required=True, help="(required) where the cats' positions come from: sim "
                   "(the simulator, --sim-cat), replay:FILE (a session log), udp:PORT (JSON "
                   "datagrams), vive:PORT")
    r.add_argument("--hz", type=float, default=50.0, help="control loop rate (Hz) (default: %(default)s)")
    r.add_argument("--duration", type=float, default=None, help="session length in seconds (default: "
                   "until stopped)")
    r.add_argument("--log", default=None, help="directory for the session logs (default: none written)")
    r.add_argument("--name", default=None, help="session log name (default: turret_<date-time>; "
                   "the console's sessions are <name>_play1, <name>_aim1, ...)")
    r.add_argument("--calibration", default=None, help="the calibration JSON (the console's fits "
                   "start from it; default: the simulated turret's with --backend sim, else required)")
    r.add_argument("--max-residual", type=float, default=0.05,
                   help="refuse a calibration worse than this (m) (default: %(default)s)")
    r.add_argument("--safety", default=None, help="JSON file overriding SafetyConfig fields (default: none, "
                   "SafetyConfig's defaults)")
    r.add_argument("--state", default=None, help="session-budget state file (rest enforcement across runs; "
                   "default: none with --backend sim, else $XDG_STATE_HOME/catmouse/turret_session.json)")
    r.add_argument("--cats", type=int, default=1, help="number of cats tracked, cat_0 ... "
                   "(default: %(default)s)")
    r.add_argument("--seed", type=int, default=0,
                   help="seed of the policy's and the simulated cat's draws (default: %(default)s)")
    r.add_argument("--dot-speed", type=float, default=4.0,
                   help="dot speed (m/s) at action magnitude 1 (default: %(default)s)")
    if not console:
        r.add_argument("--fast", action="store_true", help="simulated time (sim backend, sim/replay source; "
                       "default: real time)")
    r.add_argument("--rt-priority", type=int, default=None, help="run the loop under SCHED_FIFO at "
                   "this priority (1-99, needs root/CAP_SYS_NICE) for less jitter (default: "
                   "normal scheduling)")
    r.add_argument("--sim-cat", default="stalker", help="the scripted cat of --cat-source sim "
                   "(stalker, chaser, playmeow, greedy)" + " (default: %(default)s)")
    r.add_argument("--sim-layout", default="empty", choices=("empty", "living_room"),
                   help="the simulated room's furniture for --cat-source sim (the cat walks around it; the "
                   "turret knows none): living_room is the room the playmeow_dot-v1 dots trained in "
                   "(default: %(default)s)")
    _backend_args(r)


def _token(value: str) -> str:
    if not value.strip():
        raise argparse.ArgumentTypeError("must not be empty (leave --token out for a random one)")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m catmouse.turret", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a turret session")
    _session_args(r, console=False)
    r.set_defaults(func=cmd_run)
    w = sub.add_parser("console", help="serve the web console: live map, start/stop, e-stop, "
                       "calibration by clicks")
    _session_args(w, console=True)
    w.add_argument("--host", default="127.0.0.1", help="address to bind (default loopback; plain HTTP: bind "
                   "another only on a trusted network)")
    w.add_argument("--port", type=int, default=8765, help="TCP port (0: a free one, printed)")
    w.add_argument("--token", default=None, type=_token, help="the access token every state-changing request "
                   "needs, loopback too (default: a random one, printed with the URL)")
    w.add_argument("--calibration-out", default="turret_calibration.json",
                   help="where the page's Save writes the fitted calibration (and <stem>_pairs.csv)")
    w.set_defaults(func=cmd_console)
    c = sub.add_parser("calibrate", help="fit a calibration to measured (angles, floor point) pairs")
    c.add_argument("pairs")
    c.add_argument("--initial", default=None, help="calibration JSON with the tape-measured pose")
    c.add_argument("--out", required=True)
    c.add_argument("--quick", action="store_true", help="4-point quick fit (level mount)")
    c.add_argument("--max-residual", type=float, default=0.05)
    c.add_argument("--max-floor-error", type=float, default=MAX_FLOOR_ERROR_M,
                   help="refuse a fit whose promised worst floor error over the arena exceeds this (m)")
    c.set_defaults(func=cmd_calibrate)
    a = sub.add_parser("aim", help="point the turret at servo angles (calibration); laser only with --laser")
    a.add_argument("--backend", required=True, choices=sorted(BACKENDS))
    a.add_argument("--pan", type=float, required=True)
    a.add_argument("--tilt", type=float, required=True)
    a.add_argument("--laser", action="store_true", help="switch the laser on while holding (never at people)")
    a.add_argument("--hold", type=float, default=10.0, help="seconds to hold (at most 30), then "
                   "laser off and home")
    a.add_argument("--calibration", default=None, help="to print where the dot should land")
    _backend_args(a)
    a.set_defaults(func=cmd_aim)
    t = sub.add_parser("room-transform", help="fit the SteamVR -> room transform (vive:) into a calibration")
    t.add_argument("samples", help="CSV with columns vr_x,vr_y,vr_z,x,y: tracker on >= 2 known floor points")
    t.add_argument("--calibration", required=True)
    t.add_argument("--out", default=None, help="default: update --calibration in place")
    t.set_defaults(func=cmd_room_transform)
    s = sub.add_parser("sim-calibration", help="write the simulated turret's calibration (a template)")
    s.add_argument("--out", required=True)
    s.set_defaults(func=cmd_sim_calibration)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "cats", 1) < 1:
        print("error: --cats must be >= 1", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except (BackendError, CalibrationError, ValueError, RuntimeError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: laser off, servos home", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
