"""The final evaluation: a saved policy plays held-out env seeds; every metric of
``benchmarks.metrics`` with its 95 % interval.

The runner calls :func:`evaluate` after training, on the policy it reloads from the run folder
(so the saved files are what gets evaluated). ``python -m benchmarks.evaluate RUN_DIR`` does the
same for any finished run folder and prints (or ``--out`` writes) the JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from benchmarks.metrics import summarize_episodes
from benchmarks.tasks import eval_env_seeds
from catmouse.metrics import RecordEpisodeStatistics


def clean(obj):
    """NaN/inf -> None, recursively, so the JSON is strict."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    return obj


def play(task, policy, env_seeds) -> list:
    """One per-episode metrics row per env seed (see ``catmouse.metrics``)."""
    env = task.make_env()
    stepper = RecordEpisodeStatistics(task.make_stepper(env, policy.scripted_agents()), behaviour=True)
    rows = []
    for s in env_seeds:
        obs, _ = stepper.reset(seed=s)
        policy.reset(s)
        while env.agents:
            obs, *_ = stepper.step(policy.act(obs))
        rows.append(dict(stepper.episode, env_seed=s))
    env.close()
    return rows


def evaluate(task, policy, seed: int, episodes: int) -> dict:
    """``{"env_seeds", "metrics", "per_episode"}`` over `episodes` held-out seeds of run `seed`."""
    seeds = eval_env_seeds(seed, episodes)
    rows = play(task, policy, seeds)
    return {"env_seeds": seeds, "metrics": summarize_episodes(rows, task.config.agents), "per_episode": rows}


def main(argv=None):
    from benchmarks.registry import get_algorithm
    from benchmarks.tasks import get_task
    ap = argparse.ArgumentParser(description="Evaluate the saved policy of a run folder on held-out seeds.")
    ap.add_argument("run_dir", help="results/<task>/<algo>/seed_<n>")
    ap.add_argument("--episodes", type=int, help="evaluation episodes (default: the run's)")
    ap.add_argument("--out", help="write the JSON here instead of printing it")
    args = ap.parse_args(argv)
    cfg_path = Path(args.run_dir) / "config.json"
    if not cfg_path.exists():
        sys.exit(f"error: {cfg_path} not found: not a run folder")
    run = json.loads(cfg_path.read_text())["run"]
    task = get_task(run["task"]["name"])
    policy = get_algorithm(run["algo"]).load_policy(args.run_dir, task)
    res = clean(evaluate(task, policy, run["seed"], args.episodes or run["eval_episodes"]))
    if args.out:
        from benchmarks.io import write_json_atomic
        write_json_atomic(args.out, res)
    else:
        json.dump(res["metrics"], sys.stdout, indent=2)
        print()


if __name__ == "__main__":
    main()
