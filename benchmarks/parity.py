"""Parity of the batched env with the single env: ``python -m benchmarks.parity``.

The same scripted toy against the same scripted cat — the task's cat (the stalker) and the
random-walk toy — on :class:`catmouse.envs.batched.BatchEnv` and on the single env
(:mod:`catmouse.env` with :class:`catmouse.behaviours.ScriptedDriver`), ``--episodes`` each, on
the runner's tasks with a scripted cat. Prints every episode figure with its 95 % interval on
both and whether the intervals overlap; the ones issue 12 names are the episode duration and the
catch rate (for a laser dot, which cannot be caught, the catch events per episode). The batch's
episodes are the first ``--episodes / N`` of each of its N worlds (the first episodes to end
would favour short ones). The rules themselves give identical values on identical states:
``tests/test_batch.py`` checks that.

``--population CATS`` (``train``, ``heldout``, ``all`` or names of
:data:`catmouse.behaviours.population.POPULATION_V0`) does the same per cat of the population: on
each task (default ``playmeow_days-v0``), the task's population cat with ``cats=[name]`` (its days
of sessions, habituation and rests as the task has them) against the random-walk toy, on both envs;
the JSON's ``tasks`` then holds ``<task>/<cat>`` entries, and ``cats_differ`` counts the figures
whose intervals do not overlap.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys

import numpy as np

from benchmarks.io import REFERENCE, add_json_output, checked_json_output, write_json_atomic
from catmouse.envs.batched import BatchEnv
from catmouse.core.metrics import RecordEpisodeStatistics
from catmouse.tasks import get_task

TASKS = ("playmeow_dot-v1", "toy_vs_stalker-v0")
FIGURES = ("duration_s", "caught", "catches", "bumps", "engaged_fraction", "length")
REFERENCE_JSON = REFERENCE / "speed" / "parity.json"


def mean_ci(values) -> tuple:
    x = np.asarray(values, dtype=float)
    return float(x.mean()), float(1.96 * x.std(ddof=1) / math.sqrt(len(x)))


def single_episodes(task, n: int, seed: int = 0, scripted: dict | None = None) -> list:
    """`n` episodes on the single env (the task's scripted agents, `scripted` on top, the
    random-walk toy)."""
    env = task.make_env()
    scripted = dict(scripted or {}, mouse_0=("random_walk", {}))
    stepper = RecordEpisodeStatistics(task.make_stepper(env, scripted))
    rows = []
    for k in range(n):
        stepper.reset(seed=seed * 1_000_003 + k)
        while env.agents:
            stepper.step({})
        rows.append(stepper.episode)
    return rows


def batched_episodes(task, n: int, num_envs: int, seed: int = 0, scripted: dict | None = None) -> list:
    """The first ``n / num_envs`` episodes of each of `num_envs` worlds of the batch."""
    per_world = math.ceil(n / num_envs)
    scripted = dict(task.scripted, **(scripted or {}), mouse_0=("random_walk", {}))
    env = BatchEnv(num_envs, seed=seed, scripted=scripted, **task.env)
    env.reset()
    per = {k: [] for k in range(num_envs)}
    while min(len(v) for v in per.values()) < per_world:
        _, _, term, trunc, _ = env.step({})
        if (term | trunc).any():
            env.reset_worlds(term | trunc)
        for row in env.pop_episodes():
            per[row["world"]].append(row)
    return [r for rows in per.values() for r in rows[:per_world]]


def compare(single: list, batch: list) -> dict:
    """Every figure's mean and 95 % interval on both envs, and whether the intervals overlap."""
    entry = {}
    for key in FIGURES:
        (m1, c1), (m2, c2) = mean_ci([r[key] for r in single]), mean_ci([r[key] for r in batch])
        entry[key] = {"single": [m1, c1], "batched": [m2, c2], "intervals_overlap": abs(m1 - m2) <= c1 + c2}
    return entry


def print_entry(entry: dict) -> None:
    for key in FIGURES:
        (m1, c1), (m2, c2) = entry[key]["single"], entry[key]["batched"]
        print(f"  {key:18s} single {m1:9.3f} ± {c1:7.3f}   batched {m2:9.3f} ± {c2:7.3f}   "
              f"{'agree' if entry[key]['intervals_overlap'] else 'DIFFER'}")


def population_parity(tasks, cats, episodes: int, num_envs: int) -> dict:
    """Per cat of the population: ``{"<task>/<cat>": entry}`` (see :func:`compare`), over whole
    days: `episodes` rounded up to a multiple of ``num_envs x sessions``. `tasks`: names or Tasks."""
    from catmouse.behaviours.population import get_population
    out = {}
    for task in tasks:
        task = get_task(task) if isinstance(task, str) else task
        name = task.name
        behaviour, params = task.scripted["cat_0"]
        if behaviour != "population":
            raise ValueError(f"--population: task {name} has no population cat (its cat_0 is {behaviour!r})")
        # whole days on both envs: each world of the batch plays `days` days, the single env as many
        sessions = params.get("sessions", 5)
        n = max(1, math.ceil(episodes / (num_envs * sessions))) * sessions * num_envs
        for cat in get_population(params.get("population", "v0")).names(cats):
            scripted = {"cat_0": ("population", dict(params, cats=[cat]))}
            single = single_episodes(task, n, scripted=scripted)
            batch = batched_episodes(task, n, num_envs, scripted=scripted)
            entry = {"cat": cat, "single_episodes": len(single), "batched_episodes": len(batch),
                     **compare(single, batch)}
            print(f"{name} {cat}: {len(single)} episodes on the single env, {len(batch)} on the batch")
            print_entry(entry)
            out[f"{name}/{cat}"] = entry
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.parity", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--tasks", nargs="+", default=list(TASKS))
    ap.add_argument("--episodes", type=int, default=512, help="episodes on each env")
    ap.add_argument("--num-envs", type=int, default=64, help="worlds of the batch")
    ap.add_argument("--population", default=None, metavar="CATS",
                    help="per cat of the population: 'train', 'heldout', 'all' or comma-separated names "
                         "(the tasks default to playmeow_days-v0)")
    add_json_output(ap, REFERENCE_JSON)
    args = ap.parse_args(argv)
    checked_json_output(ap, args)
    out = {"episodes": args.episodes, "num_envs": args.num_envs, "toy": "random_walk", "tasks": {},
           "python": platform.python_version(), "machine": platform.machine(),
           "command": " ".join(["python", "-m", "benchmarks.parity"]
                               + list(sys.argv[1:] if argv is None else argv))}
    if args.population is not None:
        tasks = args.tasks if args.tasks != list(TASKS) else ["playmeow_days-v0"]
        cats = args.population
        if cats not in ("train", "heldout", "all"):
            cats = cats.split(",")
        try:
            out["tasks"] = population_parity(tasks, cats, args.episodes, args.num_envs)
        except ValueError as e:
            ap.error(str(e))
        entries = out["tasks"].values()
        out["cats_differ"] = sum(not e[k]["intervals_overlap"] for e in entries for k in FIGURES)
        total = len(FIGURES) * len(entries)
        print(f"figures whose intervals do not overlap: {out['cats_differ']} of {total}")
        if args.json:
            write_json_atomic(args.json, out)
        return
    for name in args.tasks:
        task = get_task(name)
        single = single_episodes(task, args.episodes)
        batch = batched_episodes(task, args.episodes, args.num_envs)
        entry = {"cat": task.scripted["cat_0"][0], "single_episodes": len(single),
                 "batched_episodes": len(batch)}
        print(f"{name}: {task.scripted['cat_0'][0]} cat against the random-walk toy, {len(single)} episodes "
              f"on the single env, {len(batch)} on the batch")
        entry.update(compare(single, batch))
        print_entry(entry)
        out["tasks"][name] = entry
    if args.json:
        write_json_atomic(args.json, out)


if __name__ == "__main__":
    main()
