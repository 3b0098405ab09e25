"""The "programmed behaviours" table: every scripted toy against every scripted cat.

``python -m benchmarks.eval_scripted [--episodes 50] [--workers 2] [--toy mouse] [--action-mode discrete]``

For every pair (cat in :data:`catmouse.behaviours.SCRIPTED_CATS`, toy in
:data:`~catmouse.behaviours.SCRIPTED_TOYS`) it plays ``--episodes`` episodes with seeds
``--seed``, ``--seed + 1``, … (the same seeds, hence the same layouts and start positions, for
every pair) in the env's default config unless overridden (toy mouse, discrete actions, random
furniture, 1000 steps at 10 Hz), and reports per pair, over the episodes:

* duration: mean episode duration (s) with a 95 % confidence interval (Student's t);
* catch rate: the fraction of episodes that ended ``caught`` (a toy mouse; a laser dot cannot be
  caught), and catches: the mean number of catch events per episode;
* engaged fraction: the mean over episodes of the fraction of steps with the cat engaged;
* bumps, prohibited: mean toy bumps and prohibited-zone events per episode;
* the count of each end reason.

(The per-episode metrics are defined in :mod:`catmouse.core.metrics`.) Writes, atomically,
``<out>/scripted_<toy>_<action_mode>.json`` (every pair's summary and per-episode metrics, the
command, the git commit, the config) and ``.md`` (the table and the command); ``<out>`` is
``runs/scripted`` unless given, and the committed table (``results/scripted``) needs
``--reference``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import subprocess
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy import stats

from benchmarks.io import SCRATCH, check_output, write_json_atomic, write_text_atomic

ROOT = Path(__file__).resolve().parents[1]
END_REASONS = ("caught", "cat_tired", "bump", "abandoned", "time_limit")


def run_pair(cat: str, toy: str, seeds: list, overrides: dict) -> list:
    """Per-episode metrics of `cat` against `toy` over `seeds`."""
    from catmouse.behaviours import SCRIPTED_CATS, SCRIPTED_TOYS, ScriptedDriver, rollout
    from catmouse.env import parallel_env
    env = parallel_env(**overrides)
    cfg = env.config
    driver = ScriptedDriver(env, {"cat_0": SCRIPTED_CATS[cat](cfg, "cat_0"),
                                  "mouse_0": SCRIPTED_TOYS[toy](cfg, "mouse_0")})
    out = []
    for s in seeds:
        m = rollout(driver, seed=s)
        m["seed"] = s
        out.append(m)
    return out


def summarise(episodes: list) -> dict:
    d = np.array([e["duration_s"] for e in episodes], dtype=float)
    n = len(d)
    mean = float(d.mean())
    half = float(stats.t.ppf(0.975, n - 1) * d.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    ends = Counter(e["end_reason"] for e in episodes)
    return {
        "episodes": n,
        "duration_s": mean, "duration_ci95": [mean - half, mean + half], "duration_ci95_half": half,
        "catch_rate": float(np.mean([e["caught"] for e in episodes])),
        "catches": float(np.mean([e["catches"] for e in episodes])),
        "engaged_fraction": float(np.mean([e["engaged_fraction"] for e in episodes])),
        "bumps": float(np.mean([e["bumps"] for e in episodes])),
        "prohibited": float(np.mean([e["prohibited"] for e in episodes])),
        "return_mouse_0": float(np.mean([e["return_mouse_0"] for e in episodes])),
        "end_reasons": {r: ends.get(r, 0) for r in END_REASONS},
    }


def _git_commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def markdown(result: dict) -> str:
    lines = [f"# Scripted toys against scripted cats ({result['toy']}, {result['action_mode']} actions)", "",
             f"Made by `{result['command']}` at commit `{result['git_commit']}`: {result['episodes']} seeded "
             f"episodes per pair (seeds {result['seeds'][0]}…{result['seeds'][-1]}), "
             f"env `{json.dumps(result['env_overrides'])}` over the defaults (max "
             f"{result['max_cycles']} steps at {result['control_hz']:g} Hz). Metric definitions: "
             "`catmouse/core/metrics.py`.", "",
             "| cat | toy | duration (s), mean [95 % CI] | catch rate | catches | engaged fraction | bumps "
             "| prohibited | ends (caught/tired/bump/abandoned/time) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in result["pairs"]:
        s = row["summary"]
        lo, hi = s["duration_ci95"]
        e = s["end_reasons"]
        ends = "/".join(str(e[r]) for r in END_REASONS)
        lines.append(f"| {row['cat']} | {row['toy']} | {s['duration_s']:.1f} [{lo:.1f}, {hi:.1f}] | "
                     f"{s['catch_rate']:.2f} | {s['catches']:.1f} | {s['engaged_fraction']:.2f} | "
                     f"{s['bumps']:.1f} | {s['prohibited']:.1f} | {ends} |")
    lines.append("")
    return "\n".join(lines)


NEEDS_PARAMETERS = ("predicted", "external")
"""Scripted cats that cannot be built from their name alone (a trained model; a callable)."""
DEFAULT_CATS = ("chaser", "stalker", "playmeow", "population")
"""The cats a bare ``python -m benchmarks.eval_scripted`` plays: every other one."""


def main(argv=None) -> dict:
    from catmouse.behaviours import SCRIPTED_CATS, SCRIPTED_TOYS
    from catmouse.core.config import make_config
    ap = argparse.ArgumentParser(prog="python -m benchmarks.eval_scripted",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=50, help="episodes per pair (default 50)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the first episode (default 0)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--toy", choices=("mouse", "dot"), default="mouse")
    ap.add_argument("--action-mode", choices=("discrete", "continuous"), default="discrete")
    ap.add_argument("--max-cycles", type=int, default=None, help="override max_cycles (steps per episode)")
    ap.add_argument("--cats", nargs="*", default=None,
                    help=f"subset of {sorted(SCRIPTED_CATS)} (default: those that need no parameters: "
                         f"{', '.join(DEFAULT_CATS)})")
    ap.add_argument("--toys", nargs="*", default=None, help=f"subset of {sorted(SCRIPTED_TOYS)}")
    ap.add_argument("--out", default=str(SCRATCH / "scripted"), help="output folder (default: runs/scripted)")
    ap.add_argument("--reference", action="store_true",
                    help="allow --out inside results/ (the committed table: --out results/scripted)")
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.workers < 1:
        ap.error("--episodes and --workers must be positive")
    try:
        check_output(args.out, args.reference)
    except ValueError as e:
        ap.error(str(e))
    cats = args.cats or list(DEFAULT_CATS)
    toys = args.toys or list(SCRIPTED_TOYS)
    for c in cats:
        if c not in SCRIPTED_CATS:
            ap.error(f"--cats: {c!r} is not one of {sorted(SCRIPTED_CATS)}")
    for t in toys:
        if t not in SCRIPTED_TOYS:
            ap.error(f"--toys: {t!r} is not one of {sorted(SCRIPTED_TOYS)}")
    overrides = {"toy": args.toy, "action_mode": args.action_mode}
    if args.max_cycles is not None:
        overrides["max_cycles"] = args.max_cycles
    cfg = make_config(**overrides)
    seeds = list(range(args.seed, args.seed + args.episodes))
    pairs = [(c, t) for c in cats for t in toys]
    t0 = time.perf_counter()
    if args.workers == 1:
        results = [run_pair(c, t, seeds, overrides) for c, t in pairs]
    else:
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            futures = [pool.submit(run_pair, c, t, seeds, overrides) for c, t in pairs]
            results = [f.result() for f in futures]
    elapsed = time.perf_counter() - t0
    command = "python -m benchmarks.eval_scripted" + ("" if argv is None and len(sys.argv) <= 1 else
                                                      " " + " ".join(sys.argv[1:] if argv is None else argv))
    result = {
        "command": command, "git_commit": _git_commit(), "python": platform.python_version(),
        "toy": args.toy, "action_mode": args.action_mode, "episodes": args.episodes, "seeds": seeds,
        "env_overrides": overrides, "max_cycles": cfg.max_cycles, "control_hz": cfg.control_hz,
        "elapsed_s": elapsed,
        "pairs": [{"cat": c, "toy": t, "summary": summarise(eps), "episodes": eps}
                  for (c, t), eps in zip(pairs, results)],
    }
    out = Path(args.out)
    stem = f"scripted_{args.toy}_{args.action_mode}"
    write_json_atomic(out / f"{stem}.json", result)
    write_text_atomic(out / f"{stem}.md", markdown(result))
    print(markdown(result))
    print(f"wrote {out / stem}.md and .json in {elapsed:.0f} s")
    return result


if __name__ == "__main__":
    main()
