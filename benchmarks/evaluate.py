"""The final evaluation: a saved policy plays held-out env seeds; every metric of
``catmouse.core.metrics`` with its 95 % interval (``benchmarks.metrics``).

The runner calls :func:`evaluate` after training, on the policy it reloads from the run folder
(so the saved files are what gets evaluated). ``python -m benchmarks.evaluate RUN_DIR`` does the
same for any finished run folder and prints (or ``--out`` writes) the JSON.

**Sampled and mean actions.** ``eval.json``'s ``metrics`` and ``per_episode`` are the policy
acting as the run says (its ``policy`` key: ``stochastic`` samples the action, seeded per episode;
``deterministic`` takes the mean action). A policy that can act both ways (PPO's actor, so PPO,
IPPO, MAPPO and BC->PPO: ``both_actions``) is also evaluated the other way on the same env seeds:
``metrics_mean_action`` and ``per_episode_mean_action`` (or ``metrics_sampled`` and
``per_episode_sampled`` for a run with ``eval_deterministic``). BC's clones act one way only (the
ensemble's mean: their Gaussian's scale is never trained), DQN greedily. ``--actions sampled`` or
``--actions mean`` evaluates a folder's policy that way only.

**The check.** ``python -m benchmarks.evaluate --check RUN_DIR ...`` evaluates each folder again
and compares what its ``eval.json`` records: ``env_seeds`` exactly; each ``per_episode`` row key
by key (integers and strings exactly, floats within :data:`RTOL` relative plus :data:`ATOL`); the
``metrics`` likewise (each metric's mean, interval and n; ``end_reasons`` exactly); the same for
the other-actions section where it is recorded, and the ``policy`` kind. Keys added since are
listed, not compared. Each folder is one of:

* ``identical``: every compared value is equal;
* ``within tolerance``: some floats differ, none by more than the tolerance. That is float noise:
  the policy's float32 network gives the last bit differently on another CPU (another BLAS or
  libm kernel, another SIMD width), and over most episodes that stays below ``RTOL`` (seen on
  four PlayMeow dot folders checked off their CPU: a median episode's largest difference 1e-8 to
  2e-7);
* ``another path``: float noise, and some episodes that went another way: an event differs (an
  integer or a string: a bump, a catch, one step more), or, with the same events, a float drifted
  beyond the tolerance (seen: 1 to 3 episodes in 30, by 1.8e-5 to 6e-3). Each is named with its
  env seed and the first event that differs, else the first float with its relative difference.
  A chaotic episode amplifies the noise into another story; the policy and the code are the ones
  recorded. The metrics are then compared with those of the recorded rows instead (a metric that
  does not follow from its rows is a difference);
* ``differs``: the run does not reproduce: other env seeds, other episodes, a missing key, a
  metric beyond the tolerance with every row within it, or episodes on another path with no float
  noise anywhere (bits equal elsewhere: something in the code changed, not the last bit).

The exit status is 0 when every folder is identical or within tolerance, 3 when some folders have
episodes on another path and none differs (``--strict``: those differ too), 1 when any folder
differs, 2 on bad input. ``python -m benchmarks.evaluate --check results/*/*/seed_*`` checks the
committed reference results on this machine.

**Re-evaluation.** ``--rewrite`` evaluates each folder again (both ways where the policy can),
says how the result compares with the old ``eval.json`` as ``--check`` would, and replaces its
``env_seeds``, ``policy``, ``metrics`` and ``per_episode`` (and the other-actions sections),
atomically, keeping the training's keys (``learning_curve``, ``train_steps``, ...); the command,
commit, platform and date go in ``reevaluated``. Inside ``results/`` it needs ``--reference``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from collections import Counter
from pathlib import Path

from benchmarks.io import check_output, write_json_atomic
from benchmarks.metrics import mean_ci, summarize_episodes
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


ACTIONS = ("sampled", "mean")
"""How a policy may act: sample its distribution, or take the mean action (``--actions``)."""
SECTION = {"sampled": "_sampled", "mean": "_mean_action"}
"""The suffix of the ``metrics``/``per_episode`` keys of the evaluation the other way."""


def actions_of(policy) -> str:
    """``"sampled"`` for a policy that samples its actions, else ``"mean"``."""
    return "sampled" if getattr(policy, "stochastic", False) else "mean"


@contextlib.contextmanager
def acting(policy, actions: str):
    """`policy` acting `actions` (one of :data:`ACTIONS`) inside the block, as before after it.
    ``ValueError`` naming ``--actions`` where the policy cannot act that way."""
    if actions not in ACTIONS:
        raise ValueError(f"--actions {actions!r}: must be one of {', '.join(ACTIONS)}")
    before = actions_of(policy)
    if actions != before and not getattr(policy, "both_actions", False):
        kind = getattr(policy, "kind", before)
        raise ValueError(f"--actions {actions}: this policy acts one way only ({kind}: {before} actions)")
    if actions == before:
        yield policy
        return
    policy.stochastic = actions == "sampled"
    try:
        yield policy
    finally:
        policy.stochastic = before == "sampled"


def evaluate(task, policy, seed: int, episodes: int, both: bool = True) -> dict:
    """``{"env_seeds", "metrics", "per_episode"}`` over `episodes` held-out seeds of run `seed`;
    with `both`, a policy that can act both ways (``both_actions``) plays the same seeds the other
    way too: ``metrics_mean_action`` and ``per_episode_mean_action`` (or ``..._sampled``)."""
    seeds = eval_env_seeds(seed, episodes)
    rows = play(task, policy, seeds)
    out = {"env_seeds": seeds, "metrics": summarize_episodes(rows, task.config.agents), "per_episode": rows}
    if both and getattr(policy, "both_actions", False):
        other = "mean" if actions_of(policy) == "sampled" else "sampled"
        with acting(policy, other):
            rows = play(task, policy, seeds)
        out["metrics" + SECTION[other]] = summarize_episodes(rows, task.config.agents)
        out["per_episode" + SECTION[other]] = rows
    return out


def differences(recorded, now, path: str = "", added_ok: bool = False) -> list:
    """Where `now` differs from `recorded`, two JSON-like values: dicts key by key, lists of the
    same length item by item, anything else by ``==``. With `added_ok`, keys that only `now` has
    (metrics added since) are not differences. Each entry names the path: ``"a.b.3.c: x there, y here"``."""
    if isinstance(recorded, dict) and isinstance(now, dict):
        keys = list(recorded) if added_ok else sorted(set(recorded) | set(now))
        return [d for k in keys for d in differences(recorded.get(k, "<absent>"), now.get(k, "<absent>"),
                                                     f"{path}.{k}" if path else str(k), added_ok)]
    if isinstance(recorded, list) and isinstance(now, list) and len(recorded) == len(now):
        return [d for i, (r, n) in enumerate(zip(recorded, now))
                for d in differences(r, n, f"{path}.{i}", added_ok)]
    return [] if recorded == now else [f"{path}: {recorded!r} there, {now!r} here"]


def run_entry(run_dir) -> dict:
    """The ``run`` entry of a run folder's ``config.json`` (``ValueError`` when there is none)."""
    cfg_path = Path(run_dir) / "config.json"
    if not cfg_path.exists():
        raise ValueError(f"{cfg_path} not found: not a run folder")
    return json.loads(cfg_path.read_text())["run"]


def load_run(run_dir, task_name=None) -> tuple:
    """``(run, task, policy)`` of a finished run folder: its ``config.json`` run entry, its task
    (or, with `task_name`, that task: its learners and their spaces must be the run's), and its
    saved policy."""
    from benchmarks.registry import get_algorithm
    from benchmarks.tasks import get_task
    run = run_entry(run_dir)
    task = None
    if task_name is None:  # an exploit run's task is built from the frozen cat it records
        from benchmarks.crossplay import recorded_task
        task = recorded_task(run["task"])
    task = task or get_task(task_name or run["task"]["name"])
    if task_name is not None:
        _check_same_spaces(run["task"], task)
    return run, task, get_algorithm(run["algo"]).load_policy(run_dir, task)


def evaluate_run(run_dir, episodes=None, task_name=None, actions=None, both=True) -> dict:
    """The evaluation of a finished run folder's saved policy, as the runner made it (both ways
    where the policy can, unless not `both`); with `actions`, acting that way only; with
    `task_name`, on that task instead of the run's (its learners and their spaces must be the
    run's: a toy trained against one cat, played against another)."""
    run, task, policy = load_run(run_dir, task_name)
    n = episodes or run["eval_episodes"]
    with acting(policy, actions or actions_of(policy)):
        res = evaluate(task, policy, run["seed"], n, both=both and actions is None)
        if getattr(policy, "kind", None) is not None:  # a tabular policy has none (the runner says greedy)
            res["policy"] = policy.kind
    return clean(res)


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
                    what = kind.replace("_", " ")
                    raise ValueError(f"--task {task.name}: {agent}'s {what} {sb} is not the run's {sa}")
    finally:
        a.close()
        b.close()


# --------------------------------------------------------------------------- the check
RTOL = 1e-5
"""The relative tolerance of a float (of the larger of the two; of a metric's largest of mean
and interval bounds). Float noise from another CPU's kernels stays below it over most episodes
(the module's docstring says what was seen); a larger drift is reported as another path."""
ATOL = 1e-9
"""The absolute tolerance added to it, for values at 0."""
IDENTICAL, CLOSE, OTHER_PATH, DIFFERS = "identical", "within tolerance", "another path", "differs"
"""The classes of a checked folder, best first."""
ABSENT = "<absent>"


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def compare(recorded, now, path: str = "", scale: float = 0.0) -> list:
    """Where `now` differs from `recorded` (two JSON-like values), in `recorded`'s order: one
    ``(path, close, there, here)`` per unequal leaf, `close` when both are numbers, at least one a
    float, within ``ATOL + RTOL * max(|there|, |here|, scale)``. Dicts compare key by key (keys only
    `now` has are not compared), lists of the same length item by item; a ``{"mean", "ci95"}``
    metric scales its tolerance by the largest of its mean and bounds."""
    if isinstance(recorded, dict):
        if not isinstance(now, dict):
            return [(path, False, recorded, now)]
        if "mean" in recorded and "ci95" in recorded:
            scale = max([abs(v) for v in [recorded["mean"], *recorded["ci95"]] if _number(v)], default=0.0)
        return [d for k in recorded
                for d in compare(recorded[k], now.get(k, ABSENT), f"{path}.{k}" if path else str(k), scale)]
    if isinstance(recorded, list):
        if not isinstance(now, list) or len(now) != len(recorded):
            return [(path, False, recorded, now)]
        return [d for i, (r, n) in enumerate(zip(recorded, now)) for d in compare(r, n, f"{path}.{i}", scale)]
    if recorded == now:
        return []
    close = (_number(recorded) and _number(now) and (isinstance(recorded, float) or isinstance(now, float))
             and abs(recorded - now) <= ATOL + RTOL * max(abs(recorded), abs(now), scale))
    return [(path, close, recorded, now)]


def _relative(leaf) -> float:
    _, _, a, b = leaf
    return abs(a - b) / max(abs(a), abs(b))


def _largest(worst, leaves):
    """The leaf of the largest relative difference among `worst` (or None) and `leaves`."""
    return max([d for d in (worst, *leaves) if d is not None], key=_relative, default=None)


def _drift(leaf) -> str:
    """For a float beyond the tolerance with no event differing: its relative difference."""
    _, _, a, b = leaf
    if isinstance(a, float) and _number(b):
        return f" (relative {_relative(leaf):.1e}; no event differs)"
    return ""


def _leaf_text(leaf) -> str:
    path, _, a, b = leaf
    return f"{path}: {a!r} there, {b!r} here"


def summarize_rows(rows: list, recorded_metrics: dict) -> dict:
    """The metrics of `rows` that `recorded_metrics` has (an older evaluation summarised fewer), as
    :func:`benchmarks.metrics.summarize_episodes` computes them; ``"<absent>"`` where a row lacks one."""
    out = {}
    for k in recorded_metrics:
        if k == "end_reasons":
            out[k] = dict(Counter(r.get("end_reason", ABSENT) for r in rows))
        elif all(k in r for r in rows):
            out[k] = mean_ci([r[k] for r in rows])
        else:
            out[k] = ABSENT
    return out


def classify(recorded: dict, now: dict) -> tuple:
    """``(class, lines)``: how the evaluation `now` compares with a folder's `recorded`
    ``eval.json`` (one of :data:`IDENTICAL`, :data:`CLOSE`, :data:`OTHER_PATH`, :data:`DIFFERS`, as
    the module's docstring defines them), and the lines that say where."""
    missing = [k for k in ("env_seeds", "metrics", "per_episode") if k not in recorded]
    if missing:
        return DIFFERS, [f"eval.json has no {', '.join(missing)}"]
    if recorded["env_seeds"] != now["env_seeds"]:
        first = compare(recorded["env_seeds"], now["env_seeds"], "env_seeds")[0]
        return DIFFERS, [_leaf_text(first)]
    differs, paths, noisy, worst, added = [], [], False, None, []
    for suffix in ("", *SECTION.values()):
        rows_key, metrics_key = "per_episode" + suffix, "metrics" + suffix
        if rows_key not in recorded:
            continue
        if rows_key not in now:
            differs.append(f"{rows_key}: recorded, but the policy acts one way only here")
            continue
        rec_rows, now_rows = recorded[rows_key], now[rows_key]
        if len(rec_rows) != len(now_rows):
            differs.append(f"{rows_key}: {len(rec_rows)} episodes there, {len(now_rows)} here")
            continue
        other = []
        for i, (r, n) in enumerate(zip(rec_rows, now_rows)):
            leaves = compare(r, n, f"{rows_key}.{i}")
            far = [d for d in leaves if not d[1]]
            if far:  # named by the first event that differs (a count, the end reason), else the first float
                events = [d for d in far if not isinstance(d[2], float) and not isinstance(d[3], float)]
                other.append((i, r.get("env_seed"), (events or far)[0]))
            elif leaves:
                noisy = True
                worst = _largest(worst, leaves)
        paths += [(rows_key, *o) for o in other]
        rec_metrics = recorded.get(metrics_key, {})
        added += [f"{metrics_key}.{k}" for k in now.get(metrics_key, {}) if k not in rec_metrics]
        if other:  # the metrics of other episodes differ: they must follow from the recorded rows
            target = clean(summarize_rows(rec_rows, rec_metrics))
            why = " (recomputed from eval.json's own rows)"
        else:
            target, why = now.get(metrics_key, ABSENT), ""
        leaves = compare(rec_metrics, target, metrics_key)
        differs += [_leaf_text(d) + why for d in leaves if not d[1]]
        if leaves and not other:
            worst = _largest(worst, [d for d in leaves if d[1]])
    if recorded.get("policy") not in (None, now.get("policy", recorded.get("policy"))):
        differs.append(f"policy: {recorded['policy']!r} there, {now['policy']!r} here")
    path_lines = [f"episode {i} (env seed {seed}){'' if key == 'per_episode' else ' of ' + key}: "
                  f"{leaf[0].rsplit('.', 1)[-1]} {leaf[2]!r} there, {leaf[3]!r} here" + _drift(leaf)
                  for key, i, seed, leaf in paths]
    tail = [f"metrics added since, not compared: {', '.join(added)}"] if added else []
    if differs:
        return DIFFERS, differs + path_lines + tail
    if paths and not noisy:
        why = (f"{len(paths)} episodes on another path, and every other value is bit for bit the same: "
               "no float noise to amplify, so the code or the policy changed")
        return DIFFERS, [why, *path_lines, *tail]
    if paths:
        n = sum(len(recorded[k]) for k in recorded if k.startswith("per_episode"))
        why = f"{len(paths)} of {n} episodes took another path (float noise, amplified)"
        return OTHER_PATH, [why, *path_lines, *tail]
    if worst is not None:
        return CLOSE, [f"largest relative difference {_relative(worst):.1e}: {_leaf_text(worst)}"] + tail
    return IDENTICAL, tail


def check_folder(run_dir, now: dict | None = None) -> tuple:
    """``(class, lines, now)`` of one run folder: its evaluation here (or `now`, already made)
    against its ``eval.json`` (:func:`classify`). The lines name where it was made for a folder
    that is not identical."""
    recorded = json.loads((Path(run_dir) / "eval.json").read_text())
    if now is None:
        both = any(k.startswith("per_episode_") for k in recorded)
        now = evaluate_run(run_dir, both=both)
    kind, lines = classify(recorded, now)
    if kind != IDENTICAL:
        lines.append(f"made at {_made(run_dir, recorded)}; checked on {_platform()}")
    return kind, lines, now


def _made(run_dir, recorded: dict) -> str:
    prov = recorded.get("reevaluated")
    if prov is None:
        prov = json.loads((Path(run_dir) / "config.json").read_text()).get("provenance", {})
    return f"{str(prov.get('git_commit'))[:7]} on {prov.get('platform')}"


def _platform() -> str:
    import platform
    return platform.platform()


def rewrite(run_dir, now: dict, command) -> Path:
    """Replace `run_dir`'s evaluation in its ``eval.json`` by `now` (atomically), keeping the
    training's keys; the re-evaluation's provenance goes in ``reevaluated``."""
    from benchmarks.experiment.spec import provenance
    path = Path(run_dir) / "eval.json"
    old = json.loads(path.read_text())
    sections = {p + s for p in ("metrics", "per_episode") for s in ("", *SECTION.values())}
    evaluated = sections | {"env_seeds", "policy"}
    new = {k: now.get(k, v) for k, v in old.items() if k not in sections or k in now}
    new.update({k: v for k, v in now.items() if k not in new})
    new["reevaluated"] = dict(provenance(command), replaced=sorted(k for k in now if k in evaluated))
    write_json_atomic(path, clean(new))
    return path


TOLERANCE_TEXT = f"integers and strings exactly, floats within rtol {RTOL:g} + atol {ATOL:g}"
EPILOG = ("--check's exit status: 0 when every folder is identical or within tolerance; 3 when some have "
          "episodes on another path (float noise, amplified) and none differs (--strict: 1); 1 when a folder "
          "differs; 2 on bad input. The docstring of benchmarks/evaluate.py defines the classes.")


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog="python -m benchmarks.evaluate", epilog=EPILOG,
                                 description="Evaluate the saved policy of a run folder on held-out seeds.")
    ap.add_argument("run_dir", nargs="+",
                    help="runs/<task>/<algo>/seed_<n> (several with --check or --rewrite)")
    ap.add_argument("--episodes", type=int, help="evaluation episodes (default: the run's)")
    ap.add_argument("--task", help="evaluate on this task instead of the run's (same learners and spaces; "
                    "e.g. a toy trained against a PredictedCat, against playmeow_dot-v1's stalking cat)")
    ap.add_argument("--actions", choices=ACTIONS,
                    help="act this way only: sample the policy, or take its mean action (PPO-family "
                    "policies can do both; default: as the run says, and the other way too)")
    ap.add_argument("--out", help="write the JSON here instead of printing it")
    ap.add_argument("--reference", action="store_true", help="allow --out or --rewrite inside results/")
    ap.add_argument("--check", action="store_true",
                    help="compare with each folder's eval.json: env_seeds exactly, per_episode rows and "
                    f"metrics ({TOLERANCE_TEXT}); each folder identical, within tolerance, another path or "
                    "differs")
    ap.add_argument("--strict", action="store_true",
                    help="with --check: episodes on another path are a difference")
    ap.add_argument("--save", metavar="DIR",
                    help="with --check: also write each evaluation here (DIR/<task>/<run>/seed_<n>.json)")
    ap.add_argument("--rewrite", action="store_true",
                    help="evaluate each folder again and replace its eval.json's evaluation (env_seeds, "
                    "policy, metrics, per_episode), recording the command and commit; inside results/ with "
                    "--reference")
    args = ap.parse_args(argv)
    many = args.check or args.rewrite
    if args.check and args.rewrite:
        ap.error("--check or --rewrite, not both (--rewrite prints the check of the old eval.json)")
    if len(args.run_dir) > 1 and not many:
        ap.error("several run folders need --check or --rewrite")
    if many and (args.task or args.episodes or args.actions or args.out):
        ap.error("--check and --rewrite reproduce the run's own evaluation: they take no --task, --episodes, "
                 "--actions or --out")
    if (args.strict or args.save) and not args.check:
        ap.error("--strict and --save go with --check")
    try:
        if args.out:
            check_output(args.out, args.reference, "--out", folder=False)
        if args.save:
            check_output(args.save, args.reference, "--save")
        if args.rewrite:
            for run_dir in args.run_dir:
                check_output(run_dir, args.reference, "--rewrite")
    except ValueError as e:
        ap.error(str(e))
    if not many:
        try:
            res = evaluate_run(args.run_dir[0], args.episodes, args.task, args.actions)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        if args.out:
            write_json_atomic(args.out, res)
        else:
            json.dump(res["metrics"], sys.stdout, indent=2)
            print()
        return 0
    print(f"comparing each eval.json's env_seeds (exactly), per_episode rows and metrics ({TOLERANCE_TEXT}) "
          "with an evaluation here; keys added since are listed, not compared", flush=True)
    counts = dict.fromkeys((IDENTICAL, CLOSE, OTHER_PATH, DIFFERS), 0)
    for run_dir in args.run_dir:
        try:
            if not (Path(run_dir) / "eval.json").exists():
                raise ValueError(f"{Path(run_dir) / 'eval.json'} not found: not a finished run folder")
            now = evaluate_run(run_dir) if args.rewrite else None
            kind, lines, now = check_folder(run_dir, now)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        counts[kind] += 1
        if args.save:
            write_json_atomic(Path(args.save, *Path(run_dir).resolve().parts[-3:]).with_suffix(".json"), now)
        if args.rewrite:
            rewrite(run_dir, now, ["python", "-m", "benchmarks.evaluate", *argv])
            lines.append("eval.json rewritten")
        print(f"{kind:<17} {run_dir}" + "".join(f"\n      {line}" for line in lines), flush=True)
    good = counts[IDENTICAL] + counts[CLOSE]
    print(f"{good} of {len(args.run_dir)} run folders reproduce their eval.json ({counts[IDENTICAL]} "
          f"identical, {counts[CLOSE]} within tolerance); {counts[OTHER_PATH]} with episodes on another "
          "path; "
          f"{counts[DIFFERS]} differ" + (" (before the rewrite)" if args.rewrite else ""))
    if args.rewrite or counts[DIFFERS] or (args.strict and counts[OTHER_PATH]):
        return 0 if args.rewrite else 1
    return 3 if counts[OTHER_PATH] else 0


if __name__ == "__main__":
    sys.exit(main())
