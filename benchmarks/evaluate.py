"""The final evaluation: a saved policy plays held-out env seeds; every metric of
``catmouse.core.metrics`` with its 95 % interval (``benchmarks.metrics``).

The runner calls :func:`evaluate` after training, on the policy it reloads from the run folder
(so the saved files are what gets evaluated). ``python -m benchmarks.evaluate RUN_DIR`` does the
same for any finished run folder and prints (or ``--out`` writes) the JSON;
``python -m benchmarks.evaluate --check RUN_DIR ...`` evaluates each folder again and checks that
every number of its ``eval.json`` comes out the same (metrics added since are listed, not
compared): ``python -m benchmarks.evaluate --check results/*/*/seed_*`` checks that the committed
reference results reproduce.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from benchmarks.io import check_output, write_json_atomic
from benchmarks.metrics import summarize_episodes
from benchmarks.tasks import eval_env_seeds
from catmouse.core.metrics import RecordEpisodeStatistics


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
    """One per-episode metrics row per env seed (see ``catmouse.core.metrics``)."""
    env = task.make_env()
    # a days task is evaluated against its held-out cats (Task.eval_scripted)
    scripted = {**task.eval_scripted, **policy.scripted_agents()}
    stepper = RecordEpisodeStatistics(task.make_stepper(env, scripted), behaviour=True)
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


def differences(recorded, now, path: str = "", added_ok: bool = False) -> list:
    """Where `now` differs from `recorded`, two JSON-like values: dicts key by key, lists of the
    same length item by item, anything else by ``==``. With `added_ok`, keys that only `now` has
    (metrics added since) are not differences. Each entry names the path: ``"a.b.3.c: x there, y here"``."""
    if isinstance(recorded, dict) and isinstance(now, dict):
        keys = list(recorded) if added_ok else sorted(set(recorded) | set(now))
        return [d for k in keys for d in differences(recorded.get(k, "<absent>"), now.get(k, "<absent>"),
                                                     f"{path}.{k}" if path else str(k), added_ok)]
    if isinstance(recorded, list) and isinstance(now, list) and len(recorded) == len(now):
        return [d for i, (r, n) in enumerate(zip(recorded, now)) for d in differences(r, n, f"{path}.{i}", added_ok)]
    return [] if recorded == now else [f"{path}: {recorded!r} there, {now!r} here"]


def evaluate_run(run_dir, episodes=None, task_name=None) -> dict:
    """The evaluation of a finished run folder's saved policy, as the runner made it; with
    `task_name`, on that task instead of the run's (its learners and their spaces must be the
    run's: a toy trained against one cat, played against another)."""
    from benchmarks.registry import get_algorithm
    from benchmarks.tasks import get_task
    cfg_path = Path(run_dir) / "config.json"
    if not cfg_path.exists():
        raise ValueError(f"{cfg_path} not found: not a run folder")
    run = json.loads(cfg_path.read_text())["run"]
    task = get_task(task_name or run["task"]["name"])
    if task_name is not None:
        _check_same_spaces(run["task"], task)
    policy = get_algorithm(run["algo"]).load_policy(run_dir, task)
    return clean(evaluate(task, policy, run["seed"], episodes or run["eval_episodes"]))


def _check_same_spaces(trained: dict, task) -> None:
    """``ValueError`` unless `task`'s learners, and their observation and action spaces, are
    those of the task a run trained on (`trained`: its ``config.json`` task entry)."""
    from catmouse.core.config import config_from_jsonable
    from catmouse.env import parallel_env
    if list(trained["learners"]) != list(task.learners):
        raise ValueError(f"--task {task.name}: its learners {list(task.learners)} are not the run's "
                         f"{list(trained['learners'])}")
    a, b = parallel_env(config_from_jsonable(trained["env_config"])), task.make_env()
    try:
        for agent in task.learners:
            for kind in ("observation_space", "action_space"):
                sa, sb = getattr(a, kind)(agent), getattr(b, kind)(agent)
                if sa != sb:
                    raise ValueError(f"--task {task.name}: {agent}'s {kind.replace('_', ' ')} {sb} is not the "
                                     f"run's {sa}")
    finally:
        a.close()
        b.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.evaluate",
                                 description="Evaluate the saved policy of a run folder on held-out seeds.")
    ap.add_argument("run_dir", nargs="+", help="runs/<task>/<algo>/seed_<n> (several with --check)")
    ap.add_argument("--episodes", type=int, help="evaluation episodes (default: the run's)")
    ap.add_argument("--task", help="evaluate on this task instead of the run's (same learners and spaces; e.g. a toy "
                    "trained against a PredictedCat, against playmeow_dot-v1's stalking cat)")
    ap.add_argument("--out", help="write the JSON here instead of printing it")
    ap.add_argument("--reference", action="store_true", help="allow --out inside results/")
    ap.add_argument("--check", action="store_true",
                    help="compare with each folder's eval.json: every number must come out the same (exit 1 if not)")
    args = ap.parse_args(argv)
    if len(args.run_dir) > 1 and not args.check:
        ap.error("several run folders need --check")
    if args.task and args.check:
        ap.error("--check compares with the run's own evaluation: it takes no --task")
    if args.out:
        try:
            check_output(args.out, args.reference, "--out", folder=False)
        except ValueError as e:
            ap.error(str(e))
    bad = 0
    for run_dir in args.run_dir:
        try:
            res = evaluate_run(run_dir, args.episodes, args.task)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        if args.check:
            old = json.loads((Path(run_dir) / "eval.json").read_text())
            diff = differences({k: old[k] for k in ("env_seeds", "metrics", "per_episode")}, res, added_ok=True)
            added = sorted(set(res["metrics"]) - set(old["metrics"]))
            bad += bool(diff)
            print(f"{'DIFF' if diff else 'same'}  {run_dir}" + (f"  (new metrics: {', '.join(added)})" if added else "")
                  + "".join(f"\n      {d}" for d in diff[:5]), flush=True)
        elif args.out:
            write_json_atomic(args.out, res)
        else:
            json.dump(res["metrics"], sys.stdout, indent=2)
            print()
    if args.check:
        print(f"{len(args.run_dir) - bad} of {len(args.run_dir)} run folders reproduce their eval.json")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
