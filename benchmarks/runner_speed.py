"""Training speed of the runner: ``python -m benchmarks.runner_speed``.

In one process, alternating, best of ``--repeats``:

* the env alone (``benchmarks.speed.steps_per_second``: random valid actions drawn in advance,
  resets included) and
* tabular Q-learning with both agents learning, through the real runner (``run_one`` into a
  temporary folder: discretiser, table updates, ε-greedy choice, episode bookkeeping, the progress
  bar off, checkpoints only at the start and the end); the figure is the training segment's env
  steps per second (``timing.json``), evaluation excluded,

on two env configs: the env's default (``cat_and_mouse-v0`` without ``end_on_bump``: the config
``python -m benchmarks.speed`` measures) and ``cat_and_mouse-v0`` itself, where a bump ends the
episode, so that a near-random toy's episodes last ~15 steps and the env's reset (~0.8 ms, as
much as ~15 steps) dominates both figures. It prints a line as each measurement ends.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from dataclasses import replace

from benchmarks.experiment import RunSpec, run_one
from benchmarks.io import add_json_output, checked_json_output, write_json_atomic
from benchmarks.machine import describe, load_at_end, machine_info
from benchmarks.speed import steps_per_second
from benchmarks.tasks import get_task


def train_steps_per_second(task, steps: int, seed: int = 0) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        res = run_one(RunSpec(task=task.name, algo="qlearning", seed=seed, out=tmp, steps=steps,
                              eval_episodes=1, checkpoint_every=10 * steps, quiet=True), task=task)
        return res["steps_per_s"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.runner_speed",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200_000, help="env steps per measurement (default 200,000)")
    ap.add_argument("--repeats", type=int, default=2, help="measurements per figure; the best is reported")
    add_json_output(ap, "results/runner_speed.json")
    args = ap.parse_args(argv)
    checked_json_output(ap, args)
    command = ["python", "-m", "benchmarks.runner_speed"] + list(sys.argv[1:] if argv is None else argv)
    info = machine_info(command)
    task = get_task("cat_and_mouse-v0")
    default = replace(task, name="cat_and_mouse-v0/no-end-on-bump", env=dict(task.env, end_on_bump=False))
    rows = {}
    pairs = [(f"env alone, default config ({default.name})",
              lambda: steps_per_second(default.make_env, args.steps)),
             (f"Q-learning, cat and toy learning, {default.name}",
              lambda: train_steps_per_second(default, args.steps)),
             (f"env alone, {task.name}", lambda: steps_per_second(task.make_env, args.steps)),
             (f"Q-learning, cat and toy learning, {task.name}",
              lambda: train_steps_per_second(task, args.steps))]
    print(f"{len(pairs) * args.repeats} measurements of {args.steps:,} env steps each; a line as each ends",
          flush=True)
    print(f"  {describe(info)}", flush=True)
    for r in range(args.repeats):
        for name, f in pairs:
            t0 = time.perf_counter()
            v = f()
            rows[name] = max(rows.get(name, 0.0), v)
            print(f"  round {r + 1}/{args.repeats}: {name}: {v:,.0f} steps/s "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    for name, v in rows.items():
        print(f"{name:62s} {v:10,.0f} steps/s", flush=True)
    names = list(rows)
    ratio = {default.name: rows[names[1]] / rows[names[0]], task.name: rows[names[3]] / rows[names[2]]}
    for k, v in ratio.items():
        print(f"training / env alone on {k}: {v:.2f}")
    if args.json:
        write_json_atomic(args.json, {"steps_per_second": [[k, round(v)] for k, v in rows.items()],
                                      "training_over_env": ratio, "steps": args.steps,
                                      "repeats": args.repeats, "python": platform.python_version(),
                                      "command": " ".join(command), "measured_on": load_at_end(info)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
