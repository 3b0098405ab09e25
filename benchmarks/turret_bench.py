"""Turret benchmarks: ``python -m benchmarks.turret_bench [speed|jitter|hil|all]``.

* ``speed``: per-call cost of the safety + geometry path (``SafetyLayer.step``: input checks, keep-out,
  zones, reach, aim, the commanded beam's sweep check). Target: ≤ 50 µs a call on the nominal path.
  Also reported: the intervention path (the target inside a keep-out: the nearest-allowed-point
  search), which is rarer and not held to the target.
* ``jitter``: the 50 Hz runtime loop in real time (``RealClock``) with simulated servos, a synthetic
  moving cat, the built-in run-away dot, the safety layer and the session log, for ``--seconds``
  (default 300 = 5 minutes). Targets: worst-case period ≤ 25 ms, no host-watchdog trip. Then, for
  the same duration and priority, the platform's bare loop (the same clock at 50 Hz doing no work;
  ``--no-baseline`` skips it) and, on Linux, the CPU time the hypervisor stole during each run:
  what the machine itself allows, against which the runtime's figure is read.
* ``hil``: the hardware-in-the-loop figure: the run-away scripted toy against the stalking cat,
  ``--episodes`` (default 20) seeded episodes in an empty room in pure simulation (50 Hz control)
  versus through the turret (the same env and seeds, the toy's action going through the safety
  layer and simulated servos at 50 Hz, the env's dot following the real beam): engagement
  duration and episode length. With ``--learned`` (default ``auto``) the same comparison for
  learned toys (``--policy run:DIR``: :class:`catmouse.turret.policies.LearnedToy` for a tabular
  run, :class:`~catmouse.turret.policies.NetworkToy` for a deep one), ``--learned-episodes``
  (default 10) seeds each: ``auto`` picks the committed ``toy_vs_stalker-v0`` Q-learning or
  MC-control run and the committed ``playmeow_dot-v1`` PPO, BC→PPO and BC runs with the longest
  mean episode in their ``eval.json``; ``--learned DIR [DIR#mean ...]`` names runs, ``none``
  leaves them out. A learned toy plays in its task's room when that is a fixed layout (the
  ``playmeow_dot-v1`` dots in the living room, whose furniture only the cat meets; the turret
  knows none), else in an empty one (``--learned-layout``). docs/turret.md compares them.

Results go to ``<out>/<name>.json`` (with the command, the machine and the git commit); ``hil``
also writes ``<out>/hil.png`` (neither with ``--no-write``). ``<out>`` is ``runs/turret`` unless
given; the committed figures (``--out results/turret``) need ``--reference``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.io import check_output, write_json_atomic

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = Path("runs") / "turret"
OUT = DEFAULT_OUT
"""Where results are written (``--out``)."""


def _machine() -> dict:
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                                timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count(),
            "processor": platform.processor() or platform.machine(), "git_commit": commit}


def _write(name: str, result: dict) -> Path:
    OUT.mkdir(parents=True, exist_ok=True)
    result = {"command": "python -m benchmarks.turret_bench " + " ".join(sys.argv[1:]),
              "machine": _machine(), **result}
    return write_json_atomic(OUT / f"{name}.json", result)


# ------------------------------------------------------------------------------------------------
# speed
# ------------------------------------------------------------------------------------------------


def bench_speed(calls: int = 20000) -> dict:
    import logging

    from catmouse.turret.calibration import simulated_calibration
    from catmouse.turret.safety import CatFix, SafetyLayer

    logging.getLogger("catmouse.turret.safety").setLevel(logging.ERROR)
    cal = simulated_calibration()

    def run(target_fn, n):
        layer = SafetyLayer(cal)
        times = []
        reasons = {}
        dt = 0.02
        for k in range(n):
            t = k * dt
            cx, cy = 3.1 + 0.3 * math.cos(0.2 * t), 2.2 + 0.3 * math.sin(0.2 * t)  # the cat ambles about
            fixes = [CatFix("cat_0", t, cx, cy, t)]
            tgt = target_fn(t, cx, cy)
            t0 = time.perf_counter()
            d = layer.step(t, tgt, fixes)
            times.append(time.perf_counter() - t0)
            for r in d.reasons:
                reasons[r] = reasons.get(r, 0) + 1
        us = np.array(times[100:]) * 1e6  # skip the first (slewing from home)
        return {"calls": int(len(us)), "mean_us": float(us.mean()), "median_us": float(np.median(us)),
                "p99_us": float(np.percentile(us, 99)), "max_us": float(us.max()), "reasons": reasons}

    # nominal: the dot circles in the other half of the room at 0.35 m/s: no intervention is needed
    nominal = run(lambda t, cx, cy: (1.2 + 0.5 * math.cos(0.7 * t), 1.3 + 0.5 * math.sin(0.7 * t)), calls)
    # intervention: the target sits on the cat: every call searches for the nearest allowed point
    interv = run(lambda t, cx, cy: (cx + 0.05, cy), max(500, calls // 20))
    return {"nominal": nominal, "intervention": interv, "target_us": 50.0,
            "pass": nominal["mean_us"] <= 50.0}


# ------------------------------------------------------------------------------------------------
# jitter
# ------------------------------------------------------------------------------------------------


class _SyntheticCat:
    """A cat walking an ellipse in real time (no files, no sockets: only the loop is measured)."""

    def __init__(self, clock):
        self.clock = clock

    def read(self, now):
        from catmouse.turret.safety import CatFix

        return [CatFix("cat_0", now, 2.0 + 1.2 * math.cos(0.3 * now), 1.5 + 0.9 * math.sin(0.3 * now), now)]


def _steal_jiffies() -> int | None:
    """CPU time the hypervisor gave to others (the `steal` field of /proc/stat), or None."""
    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
        return int(fields[8])
    except (OSError, IndexError, ValueError):
        return None


def bare_loop(seconds: float, rt_priority: int | None = None, hz: float = 50.0) -> dict:
    """The platform's own jitter: the runtime's clock (sleep, then spin) at the same rate and
    priority (and the runtime's real-time setup), with no work at all. A loop that does nothing
    cannot beat this worst case."""
    from catmouse.turret.runtime import RealClock, realtime_off, realtime_on

    clock = RealClock()
    period = 1.0 / hz

    def run():
        periods = []
        t0 = deadline = clock.now()
        prev = None
        while True:
            clock.sleep_until(deadline)
            start = clock.now()
            if prev is not None:
                periods.append(start - prev)
            prev = start
            if start - t0 >= seconds:
                return periods
            deadline += period

    steal0 = _steal_jiffies()
    old = realtime_on(rt_priority)
    try:
        periods = np.array(run())
    finally:
        realtime_off(old)
    steal1 = _steal_jiffies()
    return {"seconds": seconds, "rt_priority": rt_priority, "ticks": int(len(periods)) + 1,
            "mean_period_s": float(periods.mean()), "p99_period_s": float(np.percentile(periods, 99)),
            "max_period_s": float(periods.max()), "periods_over_25ms": int((periods > 0.025).sum()),
            "steal_jiffies": None if steal0 is None else steal1 - steal0}


def _page_client(url: str, ready, stop) -> str:
    """Keep a page on the console until ``stop``: headless Chromium (Playwright) when there is one,
    else a plain server-sent-events reader. Returns what was connected."""
    import importlib.util
    import shutil
    import threading
    import urllib.request

    exe = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")
                if shutil.which(n)), None)
    kind = []

    def chromium():
        from playwright.sync_api import sync_playwright
        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=exe, headless=True)
            page = b.new_page()
            page.goto(url)
            page.wait_for_function("() => document.getElementById('conn').textContent === 'live'")
            kind.append("chromium")
            ready.set()
            while not stop.wait(0.5):
                pass
            b.close()

    def sse():
        with urllib.request.urlopen(url + "api/events", timeout=30) as r:
            kind.append("sse-reader")
            ready.set()
            while not stop.is_set():
                r.readline()

    target = chromium if exe and importlib.util.find_spec("playwright") else sse
    threading.Thread(target=target, name="bench-page", daemon=True).start()
    if not ready.wait(60):
        raise RuntimeError("no page connected to the console within 60 s")
    return kind[0]


def _jitter_run(seconds: float, rt_priority: int | None, console: bool) -> tuple:
    """One real-time run of the loop; with ``console``, under the web console with a page connected."""
    import threading

    from catmouse.turret.backends import SimulatedServos
    from catmouse.turret.calibration import simulated_calibration
    from catmouse.turret.policies import ScriptedDot
    from catmouse.turret.runtime import RealClock, TurretRuntime
    from catmouse.turret.safety import SafetyLayer

    cal = simulated_calibration()
    clock = RealClock()
    with tempfile.TemporaryDirectory() as d:
        def make(mode="play", policy=None, calibration=cal, on_tick=None):
            return TurretRuntime(cal, SimulatedServos(clock.now), _SyntheticCat(clock),
                                 ScriptedDot("keep_away"), SafetyLayer(cal), clock, hz=50.0, duration=seconds,
                                 log_path=Path(d) / "jitter", rt_priority=rt_priority, on_tick=on_tick)

        if not console:
            return make().run(), None
        from catmouse.turret.console import WebProcess
        from catmouse.turret.service import TurretService
        con = TurretService(make, cal, cal, Path(d) / "cal.json", clock=clock.now,
                      static={"arena": [cal.arena.width, cal.arena.height], "prohibited": [],
                              "turret": [2.0, 0.0], "hz": 50.0, "cats": ["cat_0"],
                              "policy": "builtin:keep_away", "backend": "sim", "cat_source": "synthetic",
                              "duration": seconds})
        server = WebProcess(con, "127.0.0.1", 0)  # the web server in its own process
        server.start()
        ready, stop = threading.Event(), threading.Event()
        try:
            client = _page_client(server.url, ready, stop)
            con.start()
            con.serve_sessions(threading.Event(), max_sessions=1)
        finally:
            stop.set()
            server.stop()
        s = con.sessions[0]
        if s["end_reason"] != "duration":
            raise RuntimeError(f"the console's session ended by {s['end_reason']}")
        return con.last_summary, client


def bench_jitter(seconds: float, rt_priority: int | None = None, baseline: bool = True,
                 console: bool = False) -> dict:
    import logging

    logging.getLogger("catmouse.turret.safety").setLevel(logging.ERROR)
    logging.getLogger("catmouse.turret.console").setLevel(logging.ERROR)
    steal0 = _steal_jiffies()
    s, client = _jitter_run(seconds, rt_priority, console)
    steal1 = _steal_jiffies()
    t = s.loop_timing
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    out = {"seconds": seconds, "rt_priority": rt_priority, "load_average_at_end": load, "loop_timing": t,
           "steal_jiffies": None if steal0 is None else steal1 - steal0,
           "laser_on_fraction": s.laser_on_fraction, "interventions": s.interventions,
           "target_max_period_s": 0.025, "pass": t["max_period_s"] <= 0.025 and s.host_watchdog_trips == 0}
    if console:
        # the same loop without the console, right after: the console's cost is the difference
        plain, _ = _jitter_run(seconds, rt_priority, False)
        p = plain.loop_timing
        extra = t["mean_work_s"] - p["mean_work_s"]
        out.update({"console": True, "page": client, "without_console": p,
                    "console_extra_work_per_tick_s": extra, "target_console_extra_work_s": 0.001,
                    "console_pass": extra < 0.001})
    if baseline:
        out["platform_bare_loop"] = bare_loop(seconds, rt_priority)
    return out


def _ci95(x) -> list:
    x = np.asarray(x, dtype=float)
    if len(x) < 2:
        return [float(x.mean()), float(x.mean())]
    from scipy import stats

    h = stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x))
    return [float(x.mean() - h), float(x.mean() + h)]


EVAL_KEYS = ("duration_s", "engagement_s", "return_mouse_0")
"""The ``eval.json`` metrics a picked learned run carries (and its run-away comparison)."""


def _with_run_away(pick: dict, base: Path) -> dict:
    """`pick` (a run of ``base``, the task's results folder) with the scripted run-away toy's
    numbers on the same held-out env seeds (``scripted_run_away/seed_<same n>``, when there), and
    its folder relative to the repository."""
    ra = base / "scripted_run_away" / pick["run_dir"].name / "eval.json"
    if ra.exists():
        m = json.loads(ra.read_text())["metrics"]
        pick["run_away_eval_same_seeds"] = {k: m[k] for k in EVAL_KEYS}
    try:
        pick["run_dir"] = pick["run_dir"].relative_to(ROOT)
    except ValueError:
        pass
    return pick


LEARNED_TASK = "toy_vs_stalker-v0"
"""The task whose learned toys ``hil --learned auto`` considers (the toy against the stalking cat)."""


def best_learned_run(task: str = LEARNED_TASK, results: Path | None = None) -> dict | None:
    """The committed learned toy with the longest mean episode (``metrics.duration_s`` of its
    ``eval.json``: the task's objective, keeping the cat playing) among
    ``results/<task>/{qlearning,mc_control}/seed_*``, with the scripted run-away toy's numbers on
    the same held-out env seeds (``scripted_run_away/seed_<same n>``) for comparison; ``None``
    when there is none."""
    base = (results or ROOT / "results") / task
    best = None
    for algo in ("qlearning", "mc_control"):
        for ev in sorted(base.glob(f"{algo}/seed_*/eval.json")):
            m = json.loads(ev.read_text())["metrics"]
            if best is None or m["duration_s"]["mean"] > best["eval"]["duration_s"]["mean"]:
                best = {"run_dir": ev.parent, "algo": algo, "eval": {k: m[k] for k in EVAL_KEYS}}
    return None if best is None else _with_run_away(best, base)


DEEP_TASK = "playmeow_dot-v1"
"""The task whose deep-learned dots ``hil --learned auto`` considers (the laser dot against the stalking
cat)."""
DEEP_ALGOS = ("PPO", "BCPPO", "BC")
"""The deep learners ``hil --learned auto`` picks a run of, by the ``algo`` of its ``policy.json``."""


def best_deep_runs(task: str = DEEP_TASK, results: Path | None = None) -> list:
    """For each learner of :data:`DEEP_ALGOS`, its committed run with the longest mean episode
    (``metrics.duration_s`` of its ``eval.json``) among ``results/<task>/*/seed_*`` (a folder's
    learner is the ``algo`` its ``policy.json`` names: ``bc_ppo_scale1`` is a BC→PPO run), with
    the scripted run-away toy's numbers on the same held-out env seeds."""
    base = (results or ROOT / "results") / task
    best: dict = {}
    for pj in sorted(base.glob("*/seed_*/policy.json")):
        algo = json.loads(pj.read_text()).get("algo")
        ev = pj.parent / "eval.json"
        if algo not in DEEP_ALGOS or not ev.exists():
            continue
        m = json.loads(ev.read_text())["metrics"]
        if algo not in best or m["duration_s"]["mean"] > best[algo]["eval"]["duration_s"]["mean"]:
            best[algo] = {"run_dir": pj.parent, "algo": algo, "eval": {k: m[k] for k in EVAL_KEYS}}
    return [_with_run_away(best[algo], base) for algo in DEEP_ALGOS if algo in best]


def _hil_pair(seed: int, hz: float, max_seconds: float, cat: str, make_toy, sim_action,
              layout: str = "empty") -> tuple[dict, dict]:
    """One seeded episode in pure simulation and one through the turret, in a room of `layout`
    (``empty`` or ``living_room``: the cat's furniture; the turret knows none).

    `make_toy(seed)` builds the turret policy; `sim_action(toy, env)` is its env action from
    ``env.world`` (``None``: the toy is the scripted toy ``toy.name`` and the driver plays it)."""
    from catmouse.behaviours import SCRIPTED_CATS, SCRIPTED_TOYS, ScriptedDriver, rollout
    from catmouse.data.sessionlog import read_session
    from catmouse.env import parallel_env
    from catmouse.turret.backends import SimulatedServos
    from catmouse.turret.calibration import simulated_calibration
    from catmouse.turret.runtime import FakeClock, TurretRuntime
    from catmouse.turret.safety import SafetyLayer
    from catmouse.turret.sim_source import make_sim_source

    env = parallel_env(toy="dot", action_mode="continuous", control_hz=hz, physics_hz=hz, layout=layout,
                       max_cycles=int(max_seconds * hz))
    toy = make_toy(seed)
    policies = {"cat_0": SCRIPTED_CATS[cat](env.config, "cat_0")}
    if sim_action is None:
        policies["mouse_0"] = SCRIPTED_TOYS[toy.name](env.config, "mouse_0")
        r = rollout(ScriptedDriver(env, policies), seed=seed)
    else:
        r = rollout(ScriptedDriver(env, policies), seed=seed,
                    free_policy=lambda obs: {"mouse_0": sim_action(toy, env)})
    sim = {"seed": seed, "duration_s": r["duration_s"], "engaged_s": r["engagement_s"],
           "end_reason": r["end_reason"]}

    cal = simulated_calibration()
    clock = FakeClock()
    src = make_sim_source(hz, arena=(cal.arena.width, cal.arena.height), seed=seed, cat=cat,
                          max_seconds=max_seconds, layout=layout)
    policy = make_toy(seed)
    with tempfile.TemporaryDirectory() as d:
        rt = TurretRuntime(cal, SimulatedServos(clock.now), src, policy, SafetyLayer(cal), clock, hz=hz,
                           duration=max_seconds + 1.0, log_path=Path(d) / "hil")
        s = rt.run()
        log = read_session(Path(d) / "hil")
    engaged_s = float(log.column("cat_0_engaged").sum() / hz)
    tur = {"seed": seed, "duration_s": src.steps / hz, "engaged_s": engaged_s,
           "end_reason": src.end_reason or s.end_reason, "laser_on_fraction": s.laser_on_fraction,
           "interventions": s.interventions}
    return sim, tur


def _hil_summary(episodes: int, hz: float, max_seconds: float, cat: str, make_toy, sim_action,
                 layout: str = "empty") -> tuple[dict, dict]:
    """:func:`_hil_pair` over seeds ``0 … episodes-1``: the pure-simulation and the through-turret
    summaries (means with 95 % intervals, and every episode)."""
    sim, tur = zip(*(_hil_pair(seed, hz, max_seconds, cat, make_toy, sim_action, layout)
                     for seed in range(episodes)))

    def agg(rows, k):
        x = [r[k] for r in rows]
        return {"mean": float(np.mean(x)), "ci95": _ci95(x)}

    return ({"engaged_s": agg(sim, "engaged_s"), "duration_s": agg(sim, "duration_s"), "episodes": list(sim)},
            {"engaged_s": agg(tur, "engaged_s"), "duration_s": agg(tur, "duration_s"),
             "laser_on_fraction": float(np.mean([r["laser_on_fraction"] for r in tur])),
             "episodes": list(tur)})


HIL_LAYOUTS = ("empty", "living_room")


def _learned_block(spec: str, episodes: int, hz: float, max_seconds: float, cat: str, pick: dict | None,
                   layout: str = "task") -> dict:
    """One learned toy (``--policy run:SPEC``) over the seeds, in pure simulation and through the
    turret; ``layout="task"``: in its task's room when that is a fixed one (``living_room`` for
    ``playmeow_dot-v1``), else (random furniture) an empty one."""
    from catmouse.turret.policies import load_policy, unit_action

    def make(s):
        return load_policy(f"run:{spec}", rng=np.random.default_rng(s))

    agree = [0, 0]  # decisions whose rebuilt engagement indicators are the env's, decisions

    def sim_action(t, env):
        if t.config is None:
            t.prepare((env.config.room.width, env.config.room.height), env.config.n_cats, env.config.dt)
        decides = t._tick % t.every == 0
        a = np.array(unit_action(*t.act_world(env.world), env.config.toy_body.v_max), dtype=np.float32)
        if decides and not t.params.kinematic:
            agree[0] += list(t._cats.engaged) == [bool(e) for e in env.world.engaged]
            agree[1] += 1
        return a

    toy = make(0)
    if layout == "task":
        layout = toy.task_config.layout if toy.task_config.layout in HIL_LAYOUTS else "empty"
    ls, lt = _hil_summary(episodes, hz, max_seconds, cat, make, sim_action, layout)
    obs = toy.task_config.obs
    block = {**toy.describe(), "obs_mode": obs.mode, "layout": layout, "task_layout": toy.task_config.layout,
             "pure_simulation": ls, "through_turret": lt,
             "rebuilt_engagement_agrees": None if not agree[1] else agree[0] / agree[1],
             "notes": f"the learned toy (--policy run:{spec}) on the same seeds, the cat in a room of layout "
                      f"{layout}; in pure simulation it acts on the "
                      "env's world state through the same adapter as through the turret (its task's "
                      f"{obs.mode} observation rebuilt in this room without its furniture from the cat's "
                      "position and velocity and the dot"
                      + (", the cat's engagement evolved by the env's rule with interest taken as 1"
                         if obs.mode == "playmeow" else "") +
                      f"; decisions at the task's {toy.task_config.control_hz:g} Hz, at most "
                      f"{toy.task_config.toy_body.v_max:g} m/s, the body it was trained as). "
                      "rebuilt_engagement_agrees: in pure simulation, the share of decisions at which the "
                      "engagement indicators the adapter rebuilt equal the env's (null for kinematic "
                      "observations)."}
    if pick is not None:
        block["selected_by"] = pick["selected_by"]
        block["eval_json"] = pick["eval"]
        if "run_away_eval_same_seeds" in pick:
            block["run_away_eval_same_seeds"] = pick["run_away_eval_same_seeds"]
    return block


def bench_hil(episodes: int, max_seconds: float, cat: str, toy: str, learned=None, plot: bool = True,
              learned_episodes: int | None = None, learned_layout: str = "task") -> dict:
    """`toy` (a scripted toy) and each learned toy of `learned` — run specs (``DIR``,
    ``DIR#mean``; :func:`catmouse.turret.policies.load_policy`), or ``"auto"``: the best tabular
    toy (:func:`best_learned_run`) and the best PPO, BC→PPO and BC dots (:func:`best_deep_runs`)
    — each over the same seeds in pure simulation and through the turret (`learned_episodes`
    seeds for the learned toys; default `episodes`), in `learned_layout` (``task``: each toy's
    task's room when it is a fixed one, else empty; or ``empty``, ``living_room``). The scripted
    toy plays in an empty room."""
    import logging

    from catmouse.turret.policies import BehaviourToy

    logging.getLogger("catmouse.turret.safety").setLevel(logging.ERROR)
    hz = 50.0
    ps, pt = _hil_summary(episodes, hz, max_seconds, cat,
                          lambda s: BehaviourToy(toy, rng=np.random.default_rng(s)), None)
    res = {"episodes": episodes, "cat": cat, "toy": toy, "hz": hz, "max_seconds": max_seconds,
           "pure_simulation": ps, "through_turret": pt,
           "notes": "same env config and seeds; through the turret the toy's action is integrated "
                    "into a floor target, passed through the safety layer (default SafetyConfig) and "
                    "simulated servos (600 deg/s, 0.3 deg deadband, 50 Hz), and the env's dot is driven "
                    "toward the beam of the servos' actual angles (standing still while the laser is off)."}
    if isinstance(learned, str):
        learned = [learned]
    todo, skipped = [], []
    for spec in learned or ():
        if spec != "auto":
            todo.append((spec, None))
            continue
        pick = best_learned_run()
        if pick is None:
            skipped.append(f"no learned toy under results/{LEARNED_TASK}/{{qlearning,mc_control}}")
        else:
            pick["selected_by"] = ("highest mean duration_s in "
                                   f"results/{LEARNED_TASK}/{{qlearning,mc_control}}/seed_*/eval.json")
            todo.append((str(pick["run_dir"]), pick))
        deep = best_deep_runs()
        for algo in DEEP_ALGOS:
            if not any(d["algo"] == algo for d in deep):
                skipped.append(f"no {algo} run under results/{DEEP_TASK}")
        for d in deep:
            d["selected_by"] = (f"highest mean duration_s in results/{DEEP_TASK}/*/seed_*/eval.json "
                                f"among the runs whose policy.json names algo {d['algo']}")
            todo.append((str(d["run_dir"]), d))
    if todo or skipped:
        n = learned_episodes or episodes
        res["learned_episodes"] = n
        res["learned"] = [_learned_block(spec, n, hz, max_seconds, cat, pick, learned_layout)
                          for spec, pick in todo]
        if skipped:
            res["learned_skipped"] = skipped
    if plot:
        _plot_hil(res)
    return res


def _plot_hil(res: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [(f"{res['toy']}\nempty", res)]
    for lr in res.get("learned", ()):
        groups.append((f"{lr['algo']} seed {lr['seed']}\n{lr['layout'].replace('_', ' ')}", lr))
    fig, axes = plt.subplots(2, 1, figsize=(2.0 + 1.9 * len(groups), 6.4))
    panels = ((axes[0], "engaged_s", "engagement duration (s)"),
              (axes[1], "duration_s", "episode length (s)"))
    parts = (("pure simulation", "pure_simulation"), ("through the turret", "through_turret"))
    for ax, key, label in panels:
        ticks, names = [], []
        for g, (gname, part_res) in enumerate(groups):
            for i, (name, part) in enumerate(parts):
                x = 2.5 * g + i
                vals = [e[key] for e in part_res[part]["episodes"]]
                m, (lo, hi) = part_res[part][key]["mean"], part_res[part][key]["ci95"]
                ax.bar(x, m, yerr=[[m - lo], [hi - m]], capsize=6, color=("#4c72b0", "#dd8452")[i], alpha=0.8,
                       label=name if (g == 0 and ax is axes[0]) else None)
                ax.scatter(np.full(len(vals), x) + np.linspace(-0.2, 0.2, len(vals)), vals, s=8,
                           color="k", zorder=3)
            ticks.append(2.5 * g + 0.5), names.append(gname)
        ax.set_xticks(ticks, names, fontsize=8)
        ax.set_ylabel(label)
    axes[0].legend(fontsize=8)
    n = f"{res['episodes']} episodes" + (
        f" ({res['learned_episodes']} for the learned toys)"
        if res.get("learned") and res["learned_episodes"] != res["episodes"] else "")
    fig.suptitle(f"scripted {res['toy']} and learned toys vs the {res['cat']} cat, {n} "
                 "(mean, 95 % CI)", fontsize=10)
    fig.tight_layout()
    OUT.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT / "hil.png", dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.turret_bench",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("what", nargs="?", default="all", choices=["speed", "jitter", "hil", "all"])
    p.add_argument("--seconds", type=float, default=300.0, help="jitter: seconds of real-time running")
    p.add_argument("--rt-priority", type=int, default=None, help="jitter: SCHED_FIFO priority for the loop")
    p.add_argument("--console", action="store_true", help="jitter: under the web console with a "
                   "page connected (headless Chromium if found, else an event-stream reader), then the same "
                   "run without it")
    p.add_argument("--no-baseline", action="store_true",
                   help="jitter: skip the platform's bare loop (same clock, rate, priority and "
                   "duration, no work)")
    p.add_argument("--name", default=None, help="result file name (default: the benchmark's name)")
    p.add_argument("--calls", type=int, default=20000, help="speed: safety calls to time")
    p.add_argument("--episodes", type=int, default=20, help="hil: episodes per condition")
    p.add_argument("--max-seconds", type=float, default=120.0, help="hil: episode time limit")
    p.add_argument("--cat", default="stalker")
    p.add_argument("--toy", default="run_away", help="hil: the scripted toy")
    p.add_argument("--learned", nargs="+", default=["auto"], help="hil: learned toys too: run directories of "
                   "`python -m benchmarks.run` (tabular: qlearning, mc_control, or a .npz in one; "
                   "deep: ppo, bc, bc_ppo, dqn, DIR#mean for the mean action), 'auto' (the committed run "
                   f"with the longest eval.json duration of the tabular learners on {LEARNED_TASK} and of "
                   f"each of {', '.join(DEEP_ALGOS)} on {DEEP_TASK}) or 'none' (default: auto)")
    p.add_argument("--learned-episodes", type=int, default=10,
                   help="hil: episodes per condition for the learned toys (default: 10)")
    p.add_argument("--learned-layout", default="task", choices=("task",) + HIL_LAYOUTS,
                   help="hil: the learned toys' room: 'task' (their task's when it is fixed, e.g. "
                   f"living_room for {DEEP_TASK}, else empty), or one for all (default: task)")
    p.add_argument("--no-write", action="store_true", help="print only; write no file (no hil.png)")
    p.add_argument("--out", default=str(DEFAULT_OUT), help="output folder (default: runs/turret)")
    p.add_argument("--reference", action="store_true",
                   help="allow --out inside results/ (the committed figures: --out results/turret)")
    a = p.parse_args(argv)
    global OUT
    try:
        OUT = check_output(a.out, a.reference)
    except ValueError as e:
        p.error(str(e))
    todo = ["speed", "jitter", "hil"] if a.what == "all" else [a.what]
    for w in todo:
        if w == "speed":
            res = bench_speed(a.calls)
        elif w == "jitter":
            res = bench_jitter(a.seconds, a.rt_priority, baseline=not a.no_baseline, console=a.console)
        else:
            res = bench_hil(a.episodes, a.max_seconds, a.cat, a.toy,
                            learned=None if a.learned == ["none"] else a.learned, plot=not a.no_write,
                            learned_episodes=a.learned_episodes, learned_layout=a.learned_layout)
        print(json.dumps({w: res}, indent=2, default=str)[:4000])
        if not a.no_write:
            print("wrote", _write(a.name if a.name and len(todo) == 1 else w, res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
