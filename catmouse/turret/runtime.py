"""The turret runtime: a fixed-rate loop, cat position → observation → policy → safety → servos.

:class:`TurretRuntime` runs one session: every tick (default 50 Hz) it reads the cat source, builds
a :class:`~catmouse.turret.policies.TurretObservation`, asks the policy for a dot velocity,
integrates it into a floor target, passes the target through the
:class:`~catmouse.turret.safety.SafetyLayer`, sends the angles and the laser state to the backend,
and writes one session-log row (§6 format, plus the turret columns). It ends after ``duration``
seconds, at the end of a replay, at the session limit, on a policy or backend error, or when asked
(signal, key ``q``); at the end the laser is off and the servos home.

Guards around the loop, none of which the policy can reach:

* The backend gate: every laser-on write passes :meth:`ServoBackend.laser`, which asks the
  interlocks the runtime registers (the safety layer's latch, a stop signal, a late loop) under the
  backend's lock, and writes a refused laser-on as laser off (``laser_refused`` in the log).
* :class:`LaserGuard`: laser off at interpreter exit (``atexit``) and on SIGINT/SIGTERM (which then
  end the session); SIGUSR1 latches the emergency stop.
* :class:`HostWatchdog`: a thread that turns the laser off when the loop is
  ``SafetyConfig.late_periods`` (3) periods late, until a tick runs on time again; turns the laser
  off and homes the servos when the loop has not fed it for 500 ms (a stalled host), and latches the
  emergency stop.
* Keys (when stdin is a terminal): ``e`` + Enter latches the emergency stop, ``r`` resets it,
  ``q`` ends the session. Another thread (the web console) latches it with
  :meth:`TurretRuntime.estop`, which returns once the laser is off, and watches the session
  through ``on_tick``.

Time comes from a clock object: :class:`RealClock` for real time, :class:`FakeClock` to run a
simulated backend and source faster than real time (tests, benchmarks).
"""

from __future__ import annotations

import atexit
import logging
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from catmouse.data.sessionlog import TURRET_COLUMNS, SessionLogWriter, standard_columns
from catmouse.turret.backends import BackendError, ServoBackend
from catmouse.turret.calibration import Calibration
from catmouse.turret.policies import Policy, TurretObservation
from catmouse.turret.safety import CatFix, SafetyLayer, action_pair

__all__ = ["RealClock", "FakeClock", "LoopStats", "HostWatchdog", "LaserGuard", "RunSummary", "TickView",
           "TurretRuntime", "turret_columns", "realtime_on", "realtime_off"]

log = logging.getLogger("catmouse.turret.runtime")


class RealClock:
    """Monotonic time; ``sleep_until`` sleeps, then spins the last ``spin_s`` for a precise wake-up."""

    realtime = True

    def __init__(self, spin_s: float = 0.0005) -> None:
        self.spin_s = spin_s

    def now(self) -> float:
        return time.perf_counter()

    def sleep_until(self, t: float) -> None:
        while True:
            d = t - time.perf_counter()
            if d <= 0:
                return
            if d > self.spin_s:
                time.sleep(d - self.spin_s)


class FakeClock:
    """Simulated time: ``sleep_until`` jumps there at once."""

    realtime = False

    def __init__(self, t0: float = 0.0) -> None:
        self.t = float(t0)

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        if t > self.t:
            self.t = t

    def advance(self, dt: float) -> None:
        self.t += dt


@dataclass
class LoopStats:
    """Loop timing: periods between tick starts and the work time of each tick (s)."""

    nominal: float
    periods: list = field(default_factory=list)
    work: list = field(default_factory=list)
    missed: int = 0

    def summary(self) -> dict:
        p = np.array(self.periods) if self.periods else np.zeros(1)
        w = np.array(self.work) if self.work else np.zeros(1)
        return {
            "nominal_period_s": self.nominal,
            "ticks": len(self.work),
            "mean_period_s": float(p.mean()),
            "max_period_s": float(p.max()),
            "min_period_s": float(p.min()),
            "p99_period_s": float(np.percentile(p, 99)),
            "std_period_s": float(p.std()),
            "missed_deadlines": int(self.missed),
            "mean_work_s": float(w.mean()),
            "max_work_s": float(w.max()),
        }


def realtime_on(rt_priority: int | None):
    """SCHED_FIFO at `rt_priority` (1–99) and a frozen GC, for a real-time loop; returns what
    :func:`realtime_off` restores (None: nothing changed, when `rt_priority` is None or the OS
    refuses, which is logged)."""
    if rt_priority is None:
        return None
    import gc

    if not (isinstance(rt_priority, int) and 1 <= rt_priority <= 99):
        raise ValueError(f"rt_priority must be an integer in 1..99, got {rt_priority!r}")
    gc.collect()
    gc.freeze()
    try:
        old = (os.sched_getscheduler(0), os.sched_getparam(0))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
        return old
    except (AttributeError, PermissionError, OSError) as e:
        gc.unfreeze()  # nothing changed, as realtime_off(None) assumes
        log.warning("cannot run the loop under SCHED_FIFO (%s); running at normal priority", e)
        return None


def realtime_off(old) -> None:
    """Undo :func:`realtime_on`."""
    if old is None:
        return
    import gc

    gc.unfreeze()
    try:
        os.sched_setscheduler(0, old[0], old[1])
    except OSError:
        pass


class HostWatchdog:
    """A thread of its own that keeps the laser safe when the loop stops ticking (real time).

    * **Late loop**: when :meth:`feed` has not been called for ``late_s`` (the runtime passes
      ``SafetyConfig.late_periods`` periods), the laser goes off and stays off until a tick feeds
      it with ``on_time=True``: :meth:`refusal` is registered as a backend interlock, so every
      laser-on write before that is refused. Counted in :attr:`late_trips`.
    * **Stalled host**: after ``timeout_s`` (500 ms) without a feed, ``on_trip`` (the runtime
      latches the emergency stop), then laser off and servos home. Counted in :attr:`trips`.
    * **Latched with the laser on**: while ``latched()`` returns a reason and the backend reports
      the laser on (a signal handler that could not take the lock leaves that), laser off.

    Each rule sets its latch first, then takes ``lock`` (bounded: 0.2 s, logged when it expires,
    the latch still refusing the next write) and writes laser off.
    """

    def __init__(self, backend: ServoBackend, lock, timeout_s: float = 0.5, on_trip=None,
                 late_s: float | None = None, latched=None) -> None:
        self.backend, self.lock, self.timeout_s, self.on_trip = backend, lock, timeout_s, on_trip
        self.late_s, self.latched = late_s, latched
        self.trips = 0
        self.late_trips = 0
        self._last = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="turret-watchdog", daemon=True)
        self._tripped = False
        self._late = False
        poll = min(0.05, timeout_s / 5)
        if late_s is not None:
            poll = min(poll, late_s / 3)
        self.poll_s = max(poll, 0.001)

    def start(self) -> None:
        self._last = time.monotonic()
        self._thread.start()

    def feed(self, on_time: bool = True) -> None:
        """A tick ran; ``on_time``: it started on time and reached its writes within its period
        (only such a tick lets the laser on again after a late trip)."""
        self._last = time.monotonic()
        self._tripped = False
        if on_time:
            self._late = False

    def refusal(self) -> str | None:
        """The backend interlock: why a laser-on is refused now (``None``: allowed)."""
        return "the loop missed its deadline; waiting for a tick on time" if self._late else None

    def _laser_off(self, home: bool = False) -> None:
        if not self.lock.acquire(timeout=0.2):
            log.critical("turret watchdog: the backend lock was not free within 0.2 s; the laser-on "
                         "interlock stays latched and refuses the next write")
            return
        try:
            self.backend.laser(False)
            if home:
                self.backend.home()
        except Exception:  # the loop will see the backend fail too
            log.exception("watchdog could not turn the laser off / home the turret")
        finally:
            self.lock.release()

    def _run(self) -> None:
        while not self._stop.wait(self.poll_s):
            age = time.monotonic() - self._last
            if self.late_s is not None and not self._late and age > self.late_s:
                self._late = True
                self.late_trips += 1
                self._laser_off()
                log.warning("turret loop late: no tick for %.0f ms: laser off until a "
                            "tick runs on time", age * 1e3)
            if not self._tripped and age > self.timeout_s:
                self._tripped = True
                self.trips += 1
                if self.on_trip is not None:
                    self.on_trip()
                self._laser_off(home=True)
                log.error("turret host watchdog: no loop tick for %.0f ms: laser off, servos home",
                          self.timeout_s * 1e3)
            if self.latched is not None and getattr(self.backend, "laser_state", False) and self.latched():
                self._laser_off()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)


class LaserGuard:
    """Laser off at exit and on signals; installs and removes its handlers (main thread only).

    A signal handler runs on the main thread between two bytecodes, possibly while that thread
    holds the backend lock (inside a tick's write), so it never waits for the lock: it latches
    first (SIGUSR1: ``on_estop``; SIGINT/SIGTERM: :attr:`stopping`, which :meth:`refusal`, a backend
    interlock, turns into a refusal of every later laser-on), then writes laser off only if the lock
    is free. When it is not, the write in progress finishes and the next laser-on is refused; the
    :class:`HostWatchdog` turns off a laser left on under a latch within its poll period.
    """

    def __init__(self, backend: ServoBackend, lock, on_stop=None, on_estop=None) -> None:
        self.backend, self.lock, self.on_stop, self.on_estop = backend, lock, on_stop, on_estop
        self._old: dict[int, Any] = {}
        self.signals_seen: list[str] = []
        self.stopping: str | None = None

    def refusal(self) -> str | None:
        """The backend interlock: a stop signal arrived, the session is ending."""
        return None if self.stopping is None else f"{self.stopping}: the session is ending"

    def laser_off_now(self) -> None:
        """Best effort from any context: only if nobody is talking to the backend right now."""
        if self.lock.acquire(blocking=False):
            try:
                self.backend.laser(False)
            except Exception:
                pass
            finally:
                self.lock.release()

    def _handle(self, signum, frame) -> None:
        name = signal.Signals(signum).name
        self.signals_seen.append(name)
        if signum == getattr(signal, "SIGUSR1", None):
            if self.on_estop:
                self.on_estop(name)
            self.laser_off_now()
            return
        self.stopping = name
        self.laser_off_now()
        if self.on_stop:
            self.on_stop(name)

    def install(self) -> None:
        atexit.register(self.laser_off_now)
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGUSR1", None)):
            if sig is not None:
                self._old[sig] = signal.signal(sig, self._handle)

    def uninstall(self) -> None:
        atexit.unregister(self.laser_off_now)
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()


@dataclass
class RunSummary:
    end_reason: str
    ticks: int
    seconds: float
    laser_on_fraction: float
    interventions: dict
    loop_timing: dict
    host_watchdog_trips: int
    log_path: str | None

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class TickView:
    """What one tick did, handed to ``on_tick`` (the web console's live map reads it).

    Attributes:
        t: seconds since the session started (the log's ``t``).
        duration: the session's planned length (s), ``None`` when it runs until stopped.
        cats: per cat ``(id, (x, y), tracked)``: its last accepted position (``None`` before the
            first fix) and whether a fresh fix was in hand this tick.
        keepout: the safety layer's head keep-out circles ``(x, y, radius)``.
        dot: where the dot is (m), from the servos' angles.
        target: the floor target after the safety layer.
        laser_on: the laser state sent this tick.
        reasons: the interventions in force this tick.
        latched: the latched stop in force (``SafetyLayer.latched``), or ``None``.
        pan, tilt: the commanded servo angles (deg); ``settled`` when the servos sit on them.
        session_s, session_limit_s, rest_left_s: the session budget.
    """

    t: float
    duration: float | None
    cats: tuple
    keepout: tuple
    dot: tuple[float, float] | None
    target: tuple[float, float]
    laser_on: bool
    reasons: tuple[str, ...]
    latched: str | None
    pan: float
    tilt: float
    settled: bool
    session_s: float
    session_limit_s: float
    rest_left_s: float


def turret_columns(cat_ids: Sequence[str]) -> list[str]:
    """The runtime's log columns: the standard ones for the cats and ``mouse_0`` (the dot), the
    turret columns, and ``<cat>_tracked`` (1 when a fresh fix of that cat was in hand)."""
    return (standard_columns(list(cat_ids) + ["mouse_0"]) + list(TURRET_COLUMNS)
            + [f"{c}_tracked" for c in cat_ids])


class _CatView:
    """Velocity estimates of the cats from the fixes the safety layer accepted."""

    def __init__(self, cat_ids: Sequence[str]) -> None:
        self.last: dict[str, tuple[float, float, float] | None] = {c: None for c in cat_ids}
        self.vel: dict[str, tuple[float, float]] = {c: (0.0, 0.0) for c in cat_ids}

    def update(self, cid: str, t: float, x: float, y: float) -> None:
        prev = self.last[cid]
        if prev is not None and t > prev[0]:
            dt = t - prev[0]
            if dt >= 0.015:
                self.vel[cid] = ((x - prev[1]) / dt, (y - prev[2]) / dt)
            else:
                return
        self.last[cid] = (t, x, y)


class TurretRuntime:
    """One turret session (see the module docstring).

    Args:
        calibration: the installation; must be fitted (:meth:`Calibration.require_fitted`) unless
            ``require_fit`` is False (the console's calibration aiming, on a tape-measured guess:
            the safety layer still applies, with that guess).
        backend: the servos and the laser.
        source: the cat positions (``read(now) -> list[CatFix]``).
        policy: the dot policy (``act(obs) -> (ax, ay)``).
        safety: the safety layer (built for ``calibration``).
        clock: :class:`RealClock` or :class:`FakeClock`.
        hz: loop rate.
        duration: seconds to run (``None``: until stopped).
        dot_speed: m/s of target motion at action magnitude 1.
        log_path: where to write the session log (``<dir>/<name>``), or ``None``.
        meta: extra sidecar fields (``seed`` and anything else).
        keys: read e/r/q commands from stdin.
        max_residual_m: the calibration residual above which the runtime refuses to start.
        host_watchdog: run the :class:`HostWatchdog` thread (default: with a real-time clock).
        preposition_s: before the session the servos move to the start target (the source's
            ``toy_start`` if it has one, else the middle of the room) with the laser off, for at
            most this long; not logged.
        rt_priority: run the loop under ``SCHED_FIFO`` at this priority (1–99; needs root or
            CAP_SYS_NICE, Linux only) and freeze the garbage collector's older generations, for
            less jitter on a busy machine. Refused permissions are logged, not fatal.
        on_tick: called at the end of every tick with a :class:`TickView` (on the loop's thread:
            it must be quick; the console only stores it).
    """

    def __init__(self, calibration: Calibration, backend: ServoBackend, source: Any, policy: Policy,
                 safety: SafetyLayer, clock: Any, *, hz: float = 50.0, duration: float | None = None,
                 dot_speed: float = 4.0, log_path: str | os.PathLike | None = None, meta: dict | None = None,
                 keys: bool = False, max_residual_m: float = 0.05, host_watchdog: bool | None = None,
                 preposition_s: float = 1.0, rt_priority: int | None = None, on_tick=None,
                 require_fit: bool = True) -> None:
        if require_fit:
            calibration.require_fitted(max_residual_m)
        if not (isinstance(hz, (int, float)) and 1 <= hz <= 500):
            raise ValueError(f"hz must be within 1..500, got {hz!r}")
        if duration is not None and not (isinstance(duration, (int, float)) and duration > 0
                                         and math.isfinite(duration)):
            raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
        if not (isinstance(dot_speed, (int, float)) and 0 < dot_speed <= 10):
            raise ValueError(f"dot_speed must be within (0, 10] m/s, got {dot_speed!r}")
        if safety.cal is not calibration:
            raise ValueError("the safety layer must be built for the same calibration")
        self.cal, self.backend, self.source, self.policy, self.safety, self.clock = (
            calibration, backend, source, policy, safety, clock)
        self.hz, self.duration, self.dot_speed = float(hz), duration, float(dot_speed)
        self.period = 1.0 / self.hz
        self.log_path = None if log_path is None else Path(log_path)
        self.meta = dict(meta or {})
        self.keys = keys
        self.preposition_s = float(preposition_s)
        self.rt_priority = rt_priority
        self.lock = backend.lock  # the one lock every writer to the backend holds
        self._stop_reason: str | None = None
        self.host_watchdog = clock.realtime if host_watchdog is None else host_watchdog
        self.on_tick = on_tick
        self.cat_ids = safety.cat_ids
        self.columns = turret_columns(self.cat_ids)

    # -- control from outside ------------------------------------------------------------------
    def request_stop(self, reason: str = "stopped") -> None:
        if self._stop_reason is None:
            self._stop_reason = reason

    def estop(self, reason: str = "api", timeout_s: float = 0.5) -> bool:
        """Latch the emergency stop (from any thread but a signal handler's) and turn the laser off
        before returning.

        The latch (:meth:`SafetyLayer.estop`) comes first: from then on every laser-on write is
        refused at the backend (the ``estop`` interlock, checked under the backend lock). Then it
        takes that lock, waiting at most ``timeout_s`` for a write in progress, and writes laser
        off; so when it returns True no laser-on write can follow until
        :meth:`SafetyLayer.reset`. When the lock does not come free in time it logs a critical
        error and returns False: the latch still refuses the next write. Every tick until the
        reset has the laser off and the servos home."""
        self.safety.estop(reason)
        lock = self.lock
        mine = lock.held()  # called on the loop's thread (on_tick)
        if not mine and not lock.acquire(timeout=timeout_s):
            log.critical("e-stop (%s): the backend lock was not free within %.2f s; latched: the next "
                         "laser write is refused", reason, timeout_s)
            return False
        try:
            self.backend.laser(False)
            return True
        except Exception:  # the latch still refuses every laser-on
            log.exception("e-stop (%s): laser off failed; latched: every laser-on is refused", reason)
            return False
        finally:
            if not mine:
                lock.release()

    def _keys_thread(self) -> None:
        for line in sys.stdin:
            k = line.strip().lower()
            if k == "e":
                self.estop("key")
            elif k == "r":
                self.safety.reset()
            elif k == "q":
                self.request_stop("key_q")
                return

    # -- the loop --------------------------------------------------------------------------------
    def run(self) -> RunSummary:
        cal, backend, safety, clock = self.cal, self.backend, self.safety, self.clock
        guard = LaserGuard(backend, self.lock, on_stop=lambda s: self.request_stop(f"signal_{s}"),
                           on_estop=lambda s: safety.estop(f"signal_{s}"))
        wd = HostWatchdog(backend, self.lock, safety.cfg.watchdog_s,
                          on_trip=lambda: safety.estop("host_watchdog"),
                          late_s=safety.cfg.late_periods * self.period, latched=lambda: safety.latched)
        # the gate of every laser-on write, checked under the backend lock (ServoBackend.laser)
        backend.add_interlock("latched", lambda: safety.latched)
        backend.add_interlock("signal", guard.refusal)
        if self.host_watchdog:
            backend.add_interlock("late_loop", wd.refusal)
        writer = None
        stats = LoopStats(self.period)
        cats = _CatView(self.cat_ids)
        counts: dict[str, int] = {}
        n_ticks, laser_ticks = 0, 0
        end_reason = "duration"
        with self.lock:
            backend.laser(False)
        sched = realtime_on(self.rt_priority)
        t0 = clock.now()
        guard.install()
        try:
            if self.host_watchdog:
                wd.start()
            if self.keys and sys.stdin is not None and sys.stdin.isatty():
                threading.Thread(target=self._keys_thread, name="turret-keys", daemon=True).start()
            if self.log_path is not None:
                writer = SessionLogWriter(self.log_path, self.columns, self._session_meta())
            w, h = cal.arena.width, cal.arena.height
            target = getattr(self.source, "toy_start", None) or (0.5 * w, 0.5 * h)
            target = self._preposition(target, wd)
            t0 = clock.now()
            deadline = t0
            prev_start = None
            dot = cal.floor_point(*backend.commanded) if backend.commanded else None
            last_dot = dot if dot is not None else target
            last_dot_t = t0
            dot_vel = (0.0, 0.0)
            laser_was = False
            last_bad = ""
            prev_reasons: frozenset = frozenset()
            while True:
                clock.sleep_until(deadline)
                start = clock.now()
                work0 = time.perf_counter()
                if prev_start is not None:
                    stats.periods.append(start - prev_start)
                prev_start = start
                tick_missed = start - deadline > 0.5 * self.period
                if tick_missed:
                    stats.missed += 1
                    deadline = start  # do not burst to catch up
                t = start - t0
                if self.duration is not None and t >= self.duration - 1e-9:
                    end_reason = "duration"
                    break
                if self._stop_reason is not None:
                    end_reason = self._stop_reason
                    break

                # 1. cats
                try:
                    fixes = list(self.source.read(start))
                except Exception as e:  # a broken source is invalid input, not a crash
                    fixes = [CatFix(self.cat_ids[0], math.nan, math.nan, math.nan, start,
                                    problem=f"source error: {type(e).__name__}: {e}"[:200])]
                for f in fixes:
                    if isinstance(f, CatFix) and not f.problem and f.id in cats.last:
                        if all(isinstance(v, float) and math.isfinite(v) for v in (f.t, f.x, f.y)):
                            cats.update(f.id, f.t, f.x, f.y)
                safety.ingest(start, fixes)
                tracked = safety.fresh_cats(start)

                # 2. policy
                obs = TurretObservation(
                    t=t, dt=self.period, dot=last_dot, target=target, laser_on=laser_was,
                    cats={c: (None if c not in tracked else (*tracked[c], *cats.vel[c]))
                          for c in self.cat_ids},
                    arena=(w, h), dot_speed=self.dot_speed)
                try:
                    action = self.policy.act(obs)
                    ax, ay, bad = action_pair(action)  # a string or a bool: (nan, nan, why)
                    if bad:
                        if bad != last_bad:
                            log.error("policy gave a non-number action: %s", bad)
                        safety.refuse_input(start, f"policy {bad}")
                    last_bad = bad
                except Exception as e:
                    log.error("policy failed: %s: %s", type(e).__name__, e)
                    safety.estop("policy_error", start)
                    end_reason = "policy_error"
                    ax = ay = 0.0
                    self.request_stop("policy_error")
                if math.isfinite(ax) and math.isfinite(ay):
                    ax, ay = min(max(ax, -1.0), 1.0), min(max(ay, -1.0), 1.0)
                    n = math.hypot(ax, ay)
                    if n > 1.0:
                        ax, ay = ax / n, ay / n
                    want = (target[0] + ax * self.dot_speed * self.period,
                            target[1] + ay * self.dot_speed * self.period)
                else:
                    want = (ax, ay)  # non-finite: the safety layer stops on it

                # 3. safety, 4. servos
                current = backend.angles()
                d = safety.step(start, want, (), laser=True, command_time=start, current=current)
                with self.lock:
                    if self.host_watchdog:  # before the write: a tick on time lets the laser on again
                        wd.feed(on_time=not tick_missed and clock.now() - deadline <= self.period)
                    try:
                        backend.set_angles(d.pan, d.tilt)
                        backend.laser(d.laser_on)
                    except Exception as e:
                        try:
                            backend.laser(False)
                        except Exception:
                            pass
                        end_reason = "backend_error"
                        raise BackendError(f"{backend.name}: {type(e).__name__}: {e}") from e
                    if d.laser_on and not backend.laser_state:  # refused at the backend (an interlock)
                        d = replace(d, laser_on=False, reasons=d.reasons + ("laser_refused",))
                if d.target is not None:
                    target = d.target
                actual = backend.angles() or (d.pan, d.tilt)
                dot = cal.floor_point(*actual)
                if dot is not None:
                    if start > last_dot_t:
                        dot_vel = ((dot[0] - last_dot[0]) / (start - last_dot_t),
                                   (dot[1] - last_dot[1]) / (start - last_dot_t))
                    last_dot, last_dot_t = dot, start
                on_dot = getattr(self.source, "on_dot", None)
                if on_dot is not None:
                    on_dot(start, dot if d.laser_on else None, d.laser_on)
                laser_was = d.laser_on
                n_ticks += 1
                laser_ticks += int(d.laser_on)
                reasons = frozenset(d.reasons)
                new = sorted(reasons - prev_reasons)
                prev_reasons = reasons
                for r in new:
                    counts[r] = counts.get(r, 0) + 1

                # 5. log
                if writer is not None:
                    writer.write(self._row(t, cats, tracked, last_dot, dot_vel, d, actual, new))
                if self.on_tick is not None:
                    self.on_tick(self._view(t, start, cats, tracked, last_dot, target, d, actual))
                stats.work.append(time.perf_counter() - work0)

                if "session_limit" in reasons:
                    end_reason = "session_limit"
                    break
                if getattr(self.source, "finished", False):
                    why = getattr(self.source, "end_reason", None)
                    end_reason = "source_finished" if not why else f"source_finished:{why}"
                    break
                if self._stop_reason is not None:
                    end_reason = self._stop_reason
                    break
                deadline += self.period
        except BaseException as e:
            if end_reason == "duration":
                end_reason = f"error:{type(e).__name__}"
            if writer is not None:
                writer.meta["ended_by"] = type(e).__name__
            raise
        finally:
            laser_off_t = None
            with self.lock:
                try:
                    backend.laser(False)
                    laser_off_t = clock.now() - t0
                finally:
                    try:
                        backend.close()
                    except Exception:
                        log.exception("backend close failed")
            wd.stop()
            for name in ("latched", "signal", "late_loop"):
                backend.remove_interlock(name)
            guard.uninstall()
            realtime_off(sched)
            safety.budget.close()
            close = getattr(self.source, "close", None)
            if close is not None:
                try:
                    close()
                except Exception:
                    pass
            timing = stats.summary()
            timing["host_watchdog_trips"] = wd.trips
            timing["late_loop_trips"] = wd.late_trips
            timing["realtime"] = bool(clock.realtime)
            timing["sched_fifo_priority"] = None if sched is None else self.rt_priority
            self.summary = RunSummary(
                end_reason=end_reason, ticks=n_ticks, seconds=n_ticks * self.period,
                laser_on_fraction=laser_ticks / n_ticks if n_ticks else 0.0,
                interventions=counts, loop_timing=timing, host_watchdog_trips=wd.trips,
                log_path=None if writer is None else str(writer.csv_path))
            if writer is not None:
                writer.meta["loop_timing"] = timing
                writer.meta["end_reason"] = end_reason
                # the last row is the last tick's, which may have had the laser on: when it went off
                writer.meta["laser_off_t"] = laser_off_t
                writer.meta["interventions"] = [
                    {"t": i.t - t0 if math.isfinite(i.t) else None, "reason": i.reason, "detail": i.detail}
                    for i in safety.interventions]
                writer.close()
        return self.summary

    # -- helpers ---------------------------------------------------------------------------------
    def _preposition(self, target: tuple[float, float], wd: HostWatchdog) -> tuple[float, float]:
        """Before the session: move the servos to the start target with the laser off (through the
        safety layer, slew limits included), for at most ``preposition_s``. Returns the start target."""
        clock, safety, backend, cal = self.clock, self.safety, self.backend, self.cal
        t = clock.now()
        end = t + self.preposition_s
        while t < end:
            d = safety.step(t, target, (), laser=False, command_time=t, current=backend.angles())
            with self.lock:
                backend.set_angles(d.pan, d.tilt)
                backend.laser(False)
            if self.host_watchdog:
                wd.feed()
            if d.target is not None:
                target = d.target
                want = cal.angles_for(*target)
                actual = backend.angles()
                if want is not None and (d.pan, d.tilt) == want and (
                        actual is None or max(abs(actual[0] - want[0]), abs(actual[1] - want[1])) < 0.5):
                    break
            t += self.period
            clock.sleep_until(t)
            t = clock.now()
        return target

    def _view(self, t, now, cats, tracked, dot, target, d, actual) -> TickView:
        budget = self.safety.budget
        return TickView(
            t=t, duration=self.duration,
            cats=tuple((c, None if cats.last[c] is None else (cats.last[c][1], cats.last[c][2]), c in tracked)
                       for c in self.cat_ids),
            keepout=self.safety.keepout_circles(), dot=dot, target=target, laser_on=d.laser_on,
            reasons=tuple(d.reasons), latched=self.safety.latched, pan=d.pan, tilt=d.tilt,
            settled=max(abs(actual[0] - d.pan), abs(actual[1] - d.tilt)) < 0.5,
            session_s=budget.active_s, session_limit_s=budget.limit_s, rest_left_s=budget.rest_left(now))

    def _session_meta(self) -> dict:
        cal = self.cal
        meta = {
            "rates": {"physics_hz": self.hz, "control_hz": self.hz},
            "room": {"width": cal.arena.width, "height": cal.arena.height, "furniture": [],
                     "prohibited": [[list(p) for p in poly] for poly in cal.arena.prohibited]},
            "seed": None,
            "turret_calibration": cal.to_dict(),
            "source": "turret",
            "turret": {"dot_speed": self.dot_speed, "backend": self.backend.name,
                       "safety": dict(self.safety.cfg.__dict__), "cat_ids": list(self.cat_ids)},
        }
        if getattr(self.source, "cat_state", None) is None:
            meta["unobserved_columns"] = [f"{c}_{k}" for c in self.cat_ids for k in ("tiredness", "interest")]
            meta["engaged_estimate"] = ("within 0.3 m of the dot, or moving toward it faster than 0.2 m/s "
                                        "within 45 deg")
        meta.update(self.meta)
        return meta

    def _row(self, t, cats, tracked, dot, dot_vel, d, actual, events) -> list:
        row: list = [t]
        for c in self.cat_ids:
            last = cats.last[c]
            x, y = (last[1], last[2]) if last is not None else (0.0, 0.0)
            row += [x, y, *cats.vel[c]]
        row += [dot[0], dot[1], dot_vel[0], dot_vel[1]]
        get_state = getattr(self.source, "cat_state", None)
        for c in self.cat_ids:
            st = get_state(c) if get_state is not None else None
            if st is None:
                st = {"tiredness": 0.0, "interest": 0.0, "engaged": float(self._engaged(cats, c, dot))}
            row += [st.get("tiredness", 0.0), st.get("interest", 0.0), st.get("engaged", 0.0)]
        row.append(";".join(events))
        row += [d.pan, d.tilt, actual[0], actual[1], int(d.laser_on), d.safety_text]
        row += [int(c in tracked) for c in self.cat_ids]
        return row

    @staticmethod
    def _engaged(cats: _CatView, c: str, dot) -> bool:
        """PlayMeow's engagement estimate for a real cat: within 0.3 m of the dot, or moving
        toward it faster than 0.2 m/s within 45°."""
        last = cats.last[c]
        if last is None:
            return False
        dx, dy = dot[0] - last[1], dot[1] - last[2]
        d = math.hypot(dx, dy)
        if d < 0.3:
            return True
        vx, vy = cats.vel[c]
        sp = math.hypot(vx, vy)
        return (sp > 0.2 and (vx * dx + vy * dy) / (sp * d) > math.cos(math.radians(45))
                and (vx * dx + vy * dy) / d > 0.2)
