"""Batched env speed: ``python -m benchmarks.batch_speed``.

Env steps per second of :class:`catmouse.envs.batched.BatchEnv` (``N`` worlds a call; one env step of
one world counts one) on the runner's tasks, with everything a training step needs: the task's
scripted cat (batched), the rules, the observations and the restart of every world that ended
(``reset_worlds``, random rooms and spawn points included). Actions are random and drawn in
advance. Beside it, in the same run, the single env (``catmouse.env`` with the task's scripted
driver, :meth:`catmouse.tasks.Task.make_stepper`), so the ratio holds across machines. Rows are
measured round-robin, ``--repeats`` rounds, each figure the best of its rounds (as
``benchmarks.speed``). Each batched figure is split into the time in pymunk (the ticks of every
world: the part no array code can remove) and the rest (the scripted cat, rules, observations,
restarts), in microseconds per env step.

Targets (issue 12): >= 150,000 env-steps/s at N = 256 on ``playmeow_dot-v1`` and >= 100,000 on
``cat_and_mouse-v0``.

``--peers`` measures instead the peers beside catmouse, in one process, in interleaved rounds (every
round measures every system at every N once, so a slow spell of a shared machine falls on all
alike): VMAS ``simple_tag`` with one chaser and one runner (torch on the CPU, continuous random
actions drawn in advance, 1000-step episodes, every world reset together at their end) and, where
importable, JaxMARL's MPE ``simple_tag`` 1 v 1 (jit over a ``lax.scan`` of vmapped steps with
random actions, its own automatic resets; the compiled-code reference), beside catmouse's
``playmeow_dot-v1`` and ``cat_and_mouse-v0`` measured as above. It writes each system's median
over the rounds and, per N, each catmouse task's speed over VMAS's (and JaxMARL's): the median
of the rounds' ratios. VMAS is in the ``compare`` extra; JaxMARL is not (it is skipped with a line
saying so). Issue 25's targets at N = 1024: ``playmeow_dot-v1`` >= 2x VMAS, ``cat_and_mouse-v0``
>= 3x.

``--workers 1 2`` measures instead the TorchRL env on one and on two processes
(``catmouse.torchrl.make_env(task, N, workers=W)``: TorchRL's ``ParallelEnv`` of ``W`` halves),
in interleaved rounds as ``--peers`` (every round measures every task at every N with every W
once): random actions drawn in advance from a seeded generator, ``step_and_maybe_reset`` as PPO
steps it (the ended worlds restart), the workers started and a few steps taken before the clock
starts, torch on one thread in this process as in each worker. It writes each figure's median
over the rounds and, per task and N, the speed of each W over ``W = 1`` (the median of the
rounds' ratios), with the load averages before and after: on a machine that other jobs share,
the ratio is not the idle machine's. Issue 25's target: two
processes >= 1.7x one on an otherwise idle 2-core machine. ``--workers 1 2 --collector`` times
TorchRL's collectors instead: ``Collector`` over one ``CatMouseTorchEnv`` of N worlds against
``MultiSyncCollector`` over ``W`` halves (one process each, seeded by
:func:`catmouse.wrappers.torchrl.worker_seeds`), a random policy (TorchRL's ``RandomPolicy``),
batches of ``N x 32`` frames, one batch before the clock starts: each worker steps its half
for a whole batch before it reports, where the ``ParallelEnv`` waits for its workers every step.

Every JSON records where and when it was measured (``measured_on``: :mod:`benchmarks.machine`).
"""

from __future__ import annotations

import argparse
import functools
import importlib
import multiprocessing
import os
import platform
import statistics
import sys
import time

import numpy as np

from benchmarks.io import REFERENCE, add_json_output, checked_json_output, write_json_atomic
from benchmarks.machine import describe, load_at_end, machine_info
from catmouse.core.extras import install_hint
from catmouse.envs.batched import BatchEnv
from catmouse.tasks import get_task

TASKS = ("playmeow_dot-v1", "cat_and_mouse-v0", "toy_vs_stalker-v0")
TARGETS = {"playmeow_dot-v1": 150_000, "cat_and_mouse-v0": 100_000}
"""env-steps/s at N = 256."""
REFERENCE_JSON = REFERENCE / "speed" / "batch.json"
PEER_TASKS = ("playmeow_dot-v1", "cat_and_mouse-v0")
"""catmouse's rows of ``--peers``."""
PEER_TARGETS = {"playmeow_dot-v1": 2.0, "cat_and_mouse-v0": 3.0}
"""Issue 25: each task's speed over VMAS ``simple_tag`` 1 v 1 at N = 1024."""
WORKERS_TARGET = 1.7
"""Issue 25: two processes over one, on an otherwise idle 2-core machine."""
VMAS = "VMAS simple_tag 1v1"
JAXMARL = "JaxMARL MPE simple_tag 1v1"


def batched_steps_per_second(task, num_envs: int, steps: int, seed: int = 0) -> tuple:
    """Env steps per second (worlds x batched steps) of `task` on `num_envs` worlds, and the
    seconds of that run spent in pymunk (``TiledWorlds.step``: the ticks of every world), timed
    by wrapping the batch's physics step (this benchmark's instrument, not the library's)."""
    env = BatchEnv(num_envs, seed=seed, scripted=dict(task.scripted), **task.env)
    env.reset()
    rng = np.random.default_rng(seed)
    pool = 64
    if env.params.discrete:
        acts = [{a: rng.integers(9, size=num_envs) for a in env.free_agents} for _ in range(pool)]
    else:
        acts = [{a: rng.uniform(-1, 1, (num_envs, 2)) for a in env.free_agents} for _ in range(pool)]
    physics_s = 0.0
    physics_step = env.physics.step

    def timed_physics_step(*args):
        nonlocal physics_s
        t = time.perf_counter()
        physics_step(*args)
        physics_s += time.perf_counter() - t

    env.physics.step = timed_physics_step
    calls = max(1, steps // num_envs)
    t0 = time.perf_counter()
    for k in range(calls):
        _, _, term, trunc, _ = env.step(acts[k % pool])
        done = term | trunc
        if done.any():
            env.reset_worlds(done)
    elapsed = time.perf_counter() - t0
    return calls * num_envs / elapsed, physics_s / elapsed


def single_steps_per_second(task, steps: int, seed: int = 0) -> float:
    """Env steps per second of the single env with the task's scripted agents."""
    env = task.make_env()
    stepper = task.make_stepper(env)
    free = [a for a in env.possible_agents if a not in task.scripted]
    rng = np.random.default_rng(seed)
    spaces = {a: env.action_space(a) for a in free}
    acts = [{a: (int(rng.integers(9)) if hasattr(sp, "n") else rng.uniform(-1, 1, 2).astype(np.float32))
             for a, sp in spaces.items()} for _ in range(1000)]
    stepper.reset(seed=seed)
    t0 = time.perf_counter()
    for k in range(steps):
        if not env.agents:
            stepper.reset()
        stepper.step(acts[k % 1000])
    return steps / (time.perf_counter() - t0)


def vmas_steps_per_second(vmas, num_envs: int, steps: int, seed: int = 0) -> float:
    """Env steps per second (worlds x steps) of VMAS ``simple_tag`` with one adversary and one good
    agent (its two landmarks as by default) on `num_envs` worlds: torch on the CPU, continuous
    random actions drawn in advance, episodes of 1000 steps (all worlds end together and are
    reset together)."""
    import torch

    env = vmas.make_env("simple_tag", num_envs=num_envs, device="cpu", continuous_actions=True,
                        max_steps=1000, seed=seed, num_adversaries=1, num_good_agents=1)
    env.reset()
    gen = torch.Generator().manual_seed(seed)
    pool = 64
    acts = [[2 * torch.rand(num_envs, env.get_agent_action_size(a), generator=gen) - 1 for a in env.agents]
            for _ in range(pool)]
    calls = max(1, steps // num_envs)
    t0 = time.perf_counter()
    for k in range(calls):
        _, _, dones, _ = env.step(acts[k % pool])
        if dones.any():
            env.reset()
    return calls * num_envs / (time.perf_counter() - t0)


def jaxmarl_steps_per_second(jaxmarl, num_envs: int, steps: int, seed: int = 0) -> float:
    """Env steps per second of JaxMARL's MPE ``simple_tag`` 1 v 1 (``MPE_simple_tag_v3`` with one
    adversary, one good agent, two obstacles) on `num_envs` worlds: one jitted ``lax.scan`` of
    vmapped steps with random discrete actions (JaxMARL resets ended worlds itself), compiled
    before the clock starts."""
    import jax

    env = jaxmarl.make("MPE_simple_tag_v3", num_good_agents=1, num_adversaries=1, num_obs=2)
    length = max(1, steps // num_envs)

    def rollout(key):
        key, k_reset = jax.random.split(key)
        _, state = jax.vmap(env.reset)(jax.random.split(k_reset, num_envs))

        def one_step(carry, _):
            state, key = carry
            key, k_act, k_step = jax.random.split(key, 3)
            acts = {a: jax.random.randint(jax.random.fold_in(k_act, i), (num_envs,), 0, env.action_space(a).n)
                    for i, a in enumerate(env.agents)}
            _, state, _, _, _ = jax.vmap(env.step)(jax.random.split(k_step, num_envs), state, acts)
            return (state, key), None

        (state, _), _ = jax.lax.scan(one_step, (state, key), None, length=length)
        return state

    run = jax.jit(rollout)
    jax.block_until_ready(run(jax.random.PRNGKey(seed)))  # compiles
    t0 = time.perf_counter()
    jax.block_until_ready(run(jax.random.PRNGKey(seed + 1)))
    return length * num_envs / (time.perf_counter() - t0)


def _workers_cpu_s() -> float | None:
    """CPU seconds (user + system) so far of this process's live multiprocessing children, from
    ``/proc/<pid>/stat`` (None where there is no ``/proc``)."""
    total = 0.0
    for child in multiprocessing.active_children():
        try:
            with open(f"/proc/{child.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            return None
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


def torchrl_steps_per_second(task, num_envs: int, workers: int, steps: int, seed: int = 0) -> tuple:
    """Env steps per second (worlds x steps) of the TorchRL env ``make_env(task, num_envs,
    workers=workers)`` stepped by ``step_and_maybe_reset`` with random actions drawn in advance
    (a seeded ``torch.Generator``); building the env, starting its workers and 4 steps come
    before the clock starts. Also the CPU time per batched step, in ms, of this process and of
    the workers together (None where it cannot be read): figures a busy machine changes less than
    the wall clock."""
    import torch

    from catmouse.torchrl import make_env

    env = make_env(task, num_envs, seed=seed, workers=workers)
    try:
        gen = torch.Generator().manual_seed(seed)
        pool = 64
        acts = []
        for _ in range(pool):
            step = {}
            for g in env.action_spec.keys():
                spec = env.action_spec[g, "action"]
                if spec.dtype == torch.int64:
                    step[g] = torch.randint(0, int(spec.space.n), spec.shape, generator=gen)
                else:
                    step[g] = 2 * torch.rand(spec.shape, generator=gen) - 1
            acts.append(step)
        td = env.reset()
        calls = max(1, steps // num_envs)
        for k in range(calls + 4):
            if k == 4:
                t0, cpu0, workers0 = time.perf_counter(), time.process_time(), _workers_cpu_s()
            for g, a in acts[k % pool].items():
                td[g, "action"] = a
            _, td = env.step_and_maybe_reset(td)
        elapsed, cpu, workers1 = time.perf_counter() - t0, time.process_time() - cpu0, _workers_cpu_s()
        workers_ms = None if workers0 is None or workers1 is None else 1e3 * (workers1 - workers0) / calls
        return calls * num_envs / elapsed, 1e3 * cpu / calls, workers_ms
    finally:
        env.close()


def collector_frames_per_second(task, num_envs: int, workers: int, steps: int, seed: int = 0,
                                rollout_len: int = 32) -> tuple:
    """Frames per second (worlds x steps) of TorchRL's ``Collector`` over one ``CatMouseTorchEnv``
    of `num_envs` worlds (``workers=1``) or its ``MultiSyncCollector`` over `workers` halves, with
    TorchRL's ``RandomPolicy``, batches of ``num_envs * rollout_len`` frames; starting the workers
    and one batch come before the clock starts. Also the CPU ms per step (of all worlds) of this
    process and of the workers, as :func:`torchrl_steps_per_second`."""
    from torchrl.collectors import Collector, MultiSyncCollector
    from torchrl.envs.utils import RandomPolicy

    from catmouse.torchrl import CatMouseTorchEnv, worker_seeds

    if num_envs % workers:
        raise ValueError(f"workers={workers!r}: must divide num_envs={num_envs}")
    n = num_envs // workers
    halves = [functools.partial(CatMouseTorchEnv, task.name, n, seed=s) for s in worker_seeds(seed, workers)]
    policy = RandomPolicy(CatMouseTorchEnv(task, n).full_action_spec)
    frames = num_envs * rollout_len
    if workers == 1:
        collector = Collector(halves[0], policy, frames_per_batch=frames, total_frames=-1)
    else:
        collector = MultiSyncCollector(halves, policy, frames_per_batch=frames, total_frames=-1,
                                       cat_results="stack")
    try:
        batches = max(1, steps // frames)
        it = iter(collector)
        next(it)
        t0, cpu0, workers0 = time.perf_counter(), time.process_time(), _workers_cpu_s()
        for _ in range(batches):
            next(it)
        elapsed, cpu, workers1 = time.perf_counter() - t0, time.process_time() - cpu0, _workers_cpu_s()
    finally:
        collector.shutdown()
    calls = batches * rollout_len
    workers_ms = None if workers0 is None or workers1 is None else 1e3 * (workers1 - workers0) / calls
    return batches * frames / elapsed, 1e3 * cpu / calls, workers_ms


def workers_speed(tasks, num_envs, workers, steps: int, rounds: int, collector: bool = False) -> dict:
    """``--workers``: every task at every N with every worker count once a round, `rounds` rounds
    (see the docstring). Returns the JSON's ``workers`` block; prints a line per measurement and
    the table."""
    if 1 not in workers:
        raise ValueError(f"--workers {' '.join(map(str, workers))}: must include 1 (the ratios are over it)")
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as each worker has it (ParallelEnv's and the collectors' default)
    try:
        return _workers_rounds(tasks, num_envs, workers, steps, rounds, collector)
    finally:
        torch.set_num_threads(threads)


def _workers_rounds(tasks, num_envs, workers, steps: int, rounds: int, collector: bool) -> dict:
    """:func:`workers_speed`'s rounds and table, torch on one thread here."""
    import torch

    load_start = list(os.getloadavg())
    names = [t.name for t in tasks]
    runs = {name: {str(n): {str(w): [] for w in workers} for n in num_envs} for name in names}
    cpu_ms = {name: {str(n): {str(w): [] for w in workers} for n in num_envs} for name in names}
    measure = collector_frames_per_second if collector else torchrl_steps_per_second
    for r in range(rounds):
        for n in num_envs:
            for task in tasks:
                for w in workers:
                    torch.set_num_threads(1)  # (TorchRL's ParallelEnv.close() raises it)
                    v, parent_ms, workers_ms = measure(task, n, w, steps)
                    runs[task.name][str(n)][str(w)].append(v)
                    cpu_ms[task.name][str(n)][str(w)].append([parent_ms, workers_ms])
                    cpu = f"; CPU per step {parent_ms:.1f} ms here" + (
                        "" if w == 1 or workers_ms is None else f", {workers_ms:.1f} ms in the workers")
                    print(f"  round {r + 1}/{rounds}: {task.name}, N = {n}, workers = {w}: {v:,.0f} env "
                          f"steps/s{cpu}", flush=True)
    load_end = list(os.getloadavg())
    out = {"route": "collector" if collector else "ParallelEnv", "torch_threads": 1, "rounds": rounds,
           "steps": steps, "num_envs": list(num_envs), "workers": list(workers),
           "load_average_start": load_start, "load_average_end": load_end, "steps_per_second": {},
           "times_one_worker": {}, "rounds_steps_per_second": runs,
           "rounds_cpu_ms_per_step": cpu_ms}
    print(f"medians of {rounds} interleaved rounds, env steps/s (a ratio: the median of the rounds' "
          f"ratios); load average {' '.join(f'{x:.2f}' for x in load_start)} at the start, "
          f"{' '.join(f'{x:.2f}' for x in load_end)} at the end, on {os.cpu_count()} processors")
    for name in names:
        for n in map(str, num_envs):
            by_w = runs[name][n]
            med = {w: statistics.median(v) for w, v in by_w.items()}
            ratios = {w: statistics.median(a / b for a, b in zip(v, by_w["1"])) for w, v in by_w.items()
                      if w != "1"}
            out["steps_per_second"].setdefault(name, {})[n] = med
            out["times_one_worker"].setdefault(name, {})[n] = ratios
            print(f"  {name:20s} N = {n:<6s} " + "  ".join(f"workers={w}: {v:10,.0f}" for w, v in med.items())
                  + "".join(f"  ({w} workers = {x:.2f}x one)" for w, x in ratios.items()))
    if os.getloadavg()[0] > 0.5 * (os.cpu_count() or 1) or load_start[0] > 0.5 * (os.cpu_count() or 1):
        print(f"the machine was busy (load above half its processors): the target (2 workers >= "
              f"{WORKERS_TARGET:g}x one) is for an otherwise idle machine and is not judged here")
    return out


def _optional(module: str):
    """`module` imported, or None where it is not installed."""
    try:
        return importlib.import_module(module)
    except ImportError:
        return None


def peers(tasks, num_envs, steps: int, rounds: int) -> dict:
    """``--peers``: every system at every N once a round, `rounds` rounds (see the docstring).
    Returns the JSON's ``peers`` block; prints a line per measurement and the table."""
    vmas, jaxmarl = _optional("vmas"), _optional("jaxmarl")
    if vmas is None:
        raise ModuleNotFoundError(f"--peers: VMAS is not installed; the compare extra installs it: "
                                  f"{install_hint('compare')}")
    systems = {f"catmouse {t.name}": (lambda n, t=t: batched_steps_per_second(t, n, steps)[0]) for t in tasks}
    systems[VMAS] = lambda n: vmas_steps_per_second(vmas, n, steps)
    if jaxmarl is None:
        print(f"JaxMARL is not installed: no {JAXMARL} row (no extra of catmouse's has it: pip "
              "install jaxmarl)")
    else:
        systems[JAXMARL] = lambda n: jaxmarl_steps_per_second(jaxmarl, n, steps)
    runs = {name: {str(n): [] for n in num_envs} for name in systems}
    for r in range(rounds):
        for n in num_envs:
            for name, measure in systems.items():
                v = measure(n)
                runs[name][str(n)].append(v)
                print(f"  round {r + 1}/{rounds}: {name}, N = {n}: {v:,.0f} env steps/s", flush=True)
    import torch

    medians = {name: {n: statistics.median(v) for n, v in by_n.items()} for name, by_n in runs.items()}
    out = {"rounds": rounds, "steps": steps, "num_envs": list(num_envs),
           "torch_threads": torch.get_num_threads(), "steps_per_second": medians,
           "rounds_steps_per_second": runs, "times": {}}
    print(f"medians of {rounds} interleaved rounds, env steps/s (a ratio: the median of the rounds' ratios)")
    for n in map(str, num_envs):
        print(f"N = {n}")
        for name in systems:
            print(f"  {name:36s} {out['steps_per_second'][name][n]:12,.0f}")
        for t in tasks:
            for peer in (VMAS, JAXMARL):
                if peer in systems:
                    pairs = zip(runs[f"catmouse {t.name}"][n], runs[peer][n])
                    ratio = statistics.median(a / b for a, b in pairs)
                    out["times"].setdefault(n, {})[f"{t.name} / {peer}"] = ratio
                    print(f"  {t.name} = {ratio:.2f}x {peer}")
    if "1024" in out["times"]:
        out["target"] = {}
        for name, target in PEER_TARGETS.items():
            ratio = out["times"]["1024"].get(f"{name} / {VMAS}")
            if ratio is not None:
                out["target"][name] = {"times_vmas_at_1024": target, "met": ratio >= target}
                print(f"target: {name} >= {target:g}x VMAS at N = 1024: {ratio:.2f}x, "
                      f"{'met' if ratio >= target else 'NOT met'}")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.batch_speed", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--tasks", nargs="+", default=None,
                    help=f"tasks to measure (default {' '.join(TASKS)}; with --peers {' '.join(PEER_TASKS)})")
    ap.add_argument("--num-envs", nargs="+", type=int, default=[256], help="batch sizes N")
    ap.add_argument("--steps", type=int, default=256_000, help="env steps per batched measurement")
    ap.add_argument("--single-steps", type=int, default=5_000, help="env steps per single-env measurement")
    ap.add_argument("--repeats", type=int, default=3,
                    help="rounds; each figure is its best round (with --peers: the median of the rounds)")
    ap.add_argument("--peers", action="store_true",
                    help="measure VMAS (and JaxMARL where installed) beside catmouse instead (see above)")
    ap.add_argument("--workers", nargs="+", type=int, default=None,
                    help="measure the TorchRL env on these worker counts instead, e.g. 1 2 (see above; "
                         f"default tasks {' '.join(PEER_TASKS)})")
    ap.add_argument("--collector", action="store_true",
                    help="with --workers: time TorchRL's Collector / MultiSyncCollector instead of make_env")
    add_json_output(ap, REFERENCE_JSON)
    args = ap.parse_args(argv)
    checked_json_output(ap, args)
    command = ["python", "-m", "benchmarks.batch_speed"] + list(sys.argv[1:] if argv is None else argv)
    info = machine_info(command)
    print(describe(info), flush=True)
    if args.peers and args.workers:
        ap.error("--peers and --workers: one at a time")
    if args.collector and not args.workers:
        ap.error("--collector: only with --workers")
    tasks = [get_task(t) for t in (args.tasks or (PEER_TASKS if args.peers or args.workers else TASKS))]
    if args.workers or args.peers:
        # one block instead of the rows below; the errors that are bad input, not a crash
        key, bad_input = ("workers", ValueError) if args.workers else ("peers", ModuleNotFoundError)
        try:
            block = (workers_speed(tasks, args.num_envs, args.workers, args.steps, args.repeats,
                                   collector=args.collector) if args.workers
                     else peers(tasks, args.num_envs, args.steps, args.repeats))
        except bad_input as e:
            ap.error(str(e))
        if args.json:
            write_json_atomic(args.json, {key: block, "python": platform.python_version(),
                                          "command": " ".join(command), "measured_on": load_at_end(info)})
        return
    rows = {}
    for _ in range(args.repeats):
        for task in tasks:
            key = (task.name, "single")
            rows[key] = max(rows.get(key, 0.0), single_steps_per_second(task, args.single_steps))
            for n in args.num_envs:
                key = (task.name, n)
                rows[key] = max(rows.get(key, (0.0, 0.0)), batched_steps_per_second(task, n, args.steps))
    out = {"tasks": {}, "python": platform.python_version(), "machine": platform.machine(),
           "command": " ".join(command)}
    for task in tasks:
        single = rows[task.name, "single"]
        entry = {"single_env": single, "batched": {}}
        print(f"{task.name:20s} single env {single:10,.0f} steps/s")
        for n in args.num_envs:
            v, share = rows[task.name, n]
            entry["batched"][str(n)] = {"steps_per_second": v, "times_single": v / single,
                                        "physics_share": share, "physics_us": 1e6 * share / v,
                                        "rest_us": 1e6 * (1 - share) / v}
            print(f"{'':20s} N = {n:<6d}  {v:10,.0f} steps/s  ({v / single:5.1f}x the single env); "
                  f"per env step {1e6 * share / v:.2f} us in pymunk, {1e6 * (1 - share) / v:.2f} "
                  "us in the rest")
        target = TARGETS.get(task.name)
        if target is not None and 256 in args.num_envs:
            v, share = rows[task.name, 256]
            met = v >= target
            entry["target"] = {"num_envs": 256, "steps_per_second": target, "met": met,
                               "budget_us": 1e6 / target}
            print(f"{'':20s} target at N = 256: >= {target:,} steps/s: {'met' if met else 'NOT met'} "
                  f"(a budget of {1e6 / target:.2f} us per env step; pymunk alone takes "
                  f"{1e6 * share / v:.2f})")
        out["tasks"][task.name] = entry
    out["measured_on"] = load_at_end(info)
    if args.json:
        write_json_atomic(args.json, out)


if __name__ == "__main__":
    main()
