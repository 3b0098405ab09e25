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
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

import numpy as np

from benchmarks.io import REFERENCE, add_json_output, checked_json_output, write_json_atomic
from catmouse.envs.batched import BatchEnv
from catmouse.tasks import get_task

TASKS = ("playmeow_dot-v1", "cat_and_mouse-v0", "toy_vs_stalker-v0")
TARGETS = {"playmeow_dot-v1": 150_000, "cat_and_mouse-v0": 100_000}
"""env-steps/s at N = 256."""
REFERENCE_JSON = REFERENCE / "speed" / "batch.json"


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


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.batch_speed", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--tasks", nargs="+", default=list(TASKS), help="tasks to measure")
    ap.add_argument("--num-envs", nargs="+", type=int, default=[256], help="batch sizes N")
    ap.add_argument("--steps", type=int, default=256_000, help="env steps per batched measurement")
    ap.add_argument("--single-steps", type=int, default=5_000, help="env steps per single-env measurement")
    ap.add_argument("--repeats", type=int, default=3, help="rounds; each figure is its best round")
    add_json_output(ap, REFERENCE_JSON)
    args = ap.parse_args(argv)
    checked_json_output(ap, args)
    tasks = [get_task(t) for t in args.tasks]
    rows = {}
    for _ in range(args.repeats):
        for task in tasks:
            key = (task.name, "single")
            rows[key] = max(rows.get(key, 0.0), single_steps_per_second(task, args.single_steps))
            for n in args.num_envs:
                key = (task.name, n)
                rows[key] = max(rows.get(key, (0.0, 0.0)), batched_steps_per_second(task, n, args.steps))
    out = {"tasks": {}, "python": platform.python_version(), "machine": platform.machine(),
           "command": " ".join(["python", "-m", "benchmarks.batch_speed"] + list(sys.argv[1:] if argv is None else argv))}
    for task in tasks:
        single = rows[task.name, "single"]
        entry = {"single_env": single, "batched": {}}
        print(f"{task.name:20s} single env {single:10,.0f} steps/s")
        for n in args.num_envs:
            v, share = rows[task.name, n]
            entry["batched"][str(n)] = {"steps_per_second": v, "times_single": v / single, "physics_share": share,
                                        "physics_us": 1e6 * share / v, "rest_us": 1e6 * (1 - share) / v}
            print(f"{'':20s} N = {n:<6d}  {v:10,.0f} steps/s  ({v / single:5.1f}x the single env); per env step "
                  f"{1e6 * share / v:.2f} us in pymunk, {1e6 * (1 - share) / v:.2f} us in the rest")
        target = TARGETS.get(task.name)
        if target is not None and 256 in args.num_envs:
            v, share = rows[task.name, 256]
            met = v >= target
            entry["target"] = {"num_envs": 256, "steps_per_second": target, "met": met,
                               "budget_us": 1e6 / target}
            print(f"{'':20s} target at N = 256: >= {target:,} steps/s: {'met' if met else 'NOT met'} "
                  f"(a budget of {1e6 / target:.2f} us per env step; pymunk alone takes {1e6 * share / v:.2f})")
        out["tasks"][task.name] = entry
    if args.json:
        write_json_atomic(args.json, out)


if __name__ == "__main__":
    main()
