"""The e-stop always wins: ``python -m benchmarks.turret_estop --cycles 10000``.

A real-clock :class:`~catmouse.turret.runtime.TurretRuntime` (default 500 Hz, the fastest it
allows, so that many ticks are in flight when the stop comes) runs a policy that wants the laser on
(the dot held in the middle of the room, the cat in a far corner) against
:class:`RecordingServos`, simulated servos that record every laser write with its
``time.perf_counter()`` time. Each cycle waits until the laser is on, waits a random fraction of
a period, calls :meth:`TurretRuntime.estop` from this (another) thread, notes when it returned,
holds the latch for ``--hold`` periods (the tick in flight and the next ones write meanwhile), counts
the laser-on writes after the return, and resets.

The figure that matters: ``laser_on_writes_after_return`` (must be 0). Also reported: how long
``estop()`` took, how many laser-on writes the backend refused (a tick in flight whose decision came
before the latch), and cycles whose estop() could not take the lock in time.

The servos take ``--write-ms`` (default 0.5 ms, an I2C transaction) to accept a command, inside
the backend lock, so that a stop often comes while a tick is writing.

``--baseline`` runs the e-stop as it was before the backend gate: latch, then laser off only if the
lock happens to be free, and no interlocks at the backend (the tick in flight writes its laser-on
after the latch): it shows that the harness sees the race it is there to catch. The result goes to
``<out>/turret_estop.json`` (``turret_estop_baseline.json``; ``runs/`` by default), written
atomically.
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from benchmarks.io import check_output
from catmouse.data.atomic import write_json_atomic
from catmouse.turret.backends import SimulatedServos
from catmouse.turret.calibration import simulated_calibration
from catmouse.turret.runtime import RealClock, TurretRuntime
from catmouse.turret.safety import CatFix, SafetyLayer

__all__ = ["RecordingServos", "StillCat", "HoldDot", "estop_cycles", "main"]


class RecordingServos(SimulatedServos):
    """Simulated servos that record every laser write as ``(perf_counter time, on)``.

    ``write_s``: how long a servo command takes (slept before it is taken). ``unguarded=True``
    answers every interlock with "allowed" (the ``--baseline`` run)."""

    def __init__(self, *args, write_s: float = 0.0, unguarded: bool = False, **kw) -> None:
        super().__init__(*args, **kw)
        self.writes: list[tuple[float, bool]] = []
        self.write_s, self.unguarded = write_s, unguarded

    def laser_refused(self):
        return None if self.unguarded else super().laser_refused()

    def _write_angles(self, pan: float, tilt: float) -> None:
        if self.write_s > 0:
            time.sleep(self.write_s)
        super()._write_angles(pan, tilt)

    def _write_laser(self, on: bool) -> None:
        self.writes.append((time.perf_counter(), bool(on)))


class StillCat:
    """One cat sitting still at ``(x, y)``, a fresh fix every read."""

    def __init__(self, x: float = 3.6, y: float = 2.6, cat_id: str = "cat_0") -> None:
        self.x, self.y, self.cat_id = x, y, cat_id

    def read(self, now: float) -> list[CatFix]:
        return [CatFix(self.cat_id, now, self.x, self.y, now)]


class HoldDot:
    """Holds the dot where it is (action (0, 0)); the runtime always asks for the laser on."""

    def act(self, obs):
        return (0.0, 0.0)


def _wait(pred, timeout_s: float) -> bool:
    end = time.perf_counter() + timeout_s
    while not pred():
        if time.perf_counter() > end:
            return False
        time.sleep(0.0002)
    return True


def _old_estop(rt: TurretRuntime, reason: str) -> bool:
    """The e-stop before the backend gate: latch, then laser off only if the lock is free."""
    rt.safety.estop(reason)
    if rt.lock.acquire(blocking=False):
        try:
            rt.backend.laser(False)
        finally:
            rt.lock.release()
    return True


def estop_cycles(cycles: int, hz: float = 500.0, seed: int = 0, hold_periods: float = 1.5,
                 write_s: float = 0.0005, baseline: bool = False) -> dict:
    """Run ``cycles`` e-stop cycles against a running real-clock runtime; the counts (see the module
    docstring)."""
    if not (isinstance(cycles, int) and cycles > 0):
        raise ValueError(f"cycles must be a positive integer, got {cycles!r}")
    rng = np.random.default_rng(seed)
    cal = simulated_calibration()
    clock = RealClock()
    backend = RecordingServos(clock.now, home=(cal.servos.home_pan, cal.servos.home_tilt), write_s=write_s,
                              unguarded=baseline)
    safety = SafetyLayer(cal)
    rt = TurretRuntime(cal, backend, StillCat(), HoldDot(), safety, clock, hz=hz, duration=None,
                       host_watchdog=True, preposition_s=1.0)
    period = 1.0 / hz
    errors: list[BaseException] = []

    def loop() -> None:
        try:
            rt.run()
        except BaseException as e:  # reported, not swallowed
            errors.append(e)

    th = threading.Thread(target=loop, name="turret-loop", daemon=True)
    th.start()
    after, late_cycles, not_lit, lock_timeouts = 0, 0, 0, 0
    call_s, off_s = [], []
    t_start = time.perf_counter()
    try:
        for _ in range(cycles):
            if errors:
                break
            if not _wait(lambda: backend.laser_state, 2.0):
                not_lit += 1
                safety.reset()
                continue
            time.sleep(float(rng.uniform(0.0, period)))
            n0 = len(backend.writes)
            t_call = time.perf_counter()
            ok = _old_estop(rt, "bench") if baseline else rt.estop("bench")
            t_ret = time.perf_counter()
            lock_timeouts += int(not ok)
            call_s.append(t_ret - t_call)
            time.sleep(hold_periods * period)
            writes = backend.writes[n0:]
            offs = [t for t, on in writes if not on and t >= t_call]
            if offs:
                off_s.append(offs[0] - t_call)
            bad = sum(1 for t, on in writes if on and t > t_ret)
            after += bad
            late_cycles += int(bad > 0)
            safety.reset()
    finally:
        rt.request_stop("bench_done")
        th.join(timeout=5.0)
    if errors:
        raise RuntimeError(f"the runtime failed: {type(errors[0]).__name__}: {errors[0]}") from errors[0]
    call = np.array(call_s) if call_s else np.zeros(1)
    off = np.array(off_s) if off_s else np.zeros(1)
    timing = rt.summary.loop_timing
    return {
        "cycles": cycles,
        "hz": hz,
        "seed": seed,
        "hold_periods": hold_periods,
        "write_ms": write_s * 1e3,
        "baseline": baseline,
        "laser_on_writes_after_return": after,
        "cycles_with_a_laser_on_write_after_return": late_cycles,
        "laser_on_refused_at_the_backend": backend.laser_refusals,
        "estop_lock_timeouts": lock_timeouts,
        "cycles_never_lit": not_lit,
        "estop_call_ms": {"mean": float(call.mean() * 1e3), "p99": float(np.percentile(call, 99) * 1e3),
                          "max": float(call.max() * 1e3)},
        "estop_to_laser_off_ms": {"mean": float(off.mean() * 1e3), "p99": float(np.percentile(off, 99) * 1e3),
                                  "max": float(off.max() * 1e3)},
        "laser_writes": len(backend.writes),
        "seconds": time.perf_counter() - t_start,
        "loop": {k: timing[k] for k in ("ticks", "missed_deadlines", "max_period_s", "host_watchdog_trips")
                 if k in timing},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.turret_estop", description=__doc__.split("\n")[0])
    ap.add_argument("--cycles", type=int, default=10000, help="e-stop/reset cycles (default: %(default)s)")
    ap.add_argument("--hz", type=float, default=500.0, help="loop rate, 1..500 (default: %(default)s)")
    ap.add_argument("--hold", type=float, default=1.5,
                    help="periods the latch is held before the reset (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the e-stop times (default: %(default)s)")
    ap.add_argument("--write-ms", type=float, default=0.5,
                    help="time a servo command takes, in the lock, in ms (default: %(default)s)")
    ap.add_argument("--baseline", action="store_true",
                    help="the e-stop as it was (no backend gate, laser off only if the lock is free)")
    ap.add_argument("--out", type=Path, default=Path("runs"), help="folder for turret_estop.json "
                    "(default: runs/)")
    ap.add_argument("--reference", action="store_true",
                    help="allow --out inside results/ (the committed figures: --out results/turret)")
    ap.add_argument("--no-write", action="store_true", help="print the figures only")
    a = ap.parse_args(argv)
    try:
        check_output(a.out, a.reference)
    except ValueError as e:
        ap.error(str(e))
    started = {"date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "load_avg_1_5_15": list(os.getloadavg())}
    logging.getLogger("catmouse.turret").setLevel(logging.ERROR)  # one warning per e-stop and reset
    res = estop_cycles(a.cycles, hz=a.hz, seed=a.seed, hold_periods=a.hold, write_s=a.write_ms / 1e3,
                       baseline=a.baseline)
    res["command"] = "python -m benchmarks.turret_estop " + " ".join(
        argv if argv is not None else sys.argv[1:])
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10,
                                cwd=Path(__file__).resolve().parent).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        commit = None
    res["machine"] = {"python": platform.python_version(), "platform": platform.platform(),
                      "processor": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                      "git_commit": commit, **started}
    if not a.no_write:
        name = "turret_estop_baseline.json" if a.baseline else "turret_estop.json"
        path = write_json_atomic(a.out / name, res)
        print(f"wrote {path}")
    print(f"{res['cycles']} e-stop cycles at {res['hz']:g} Hz: {res['laser_on_writes_after_return']} "
          f"laser-on writes after estop() returned ({res['laser_on_refused_at_the_backend']} refused at the "
          f"backend); estop() mean {res['estop_call_ms']['mean']:.3f} ms, max "
          f"{res['estop_call_ms']['max']:.3f} ms")
    return 0 if res["laser_on_writes_after_return"] == 0 or a.baseline else 1


if __name__ == "__main__":
    raise SystemExit(main())
