"""The suite table (issue 24): a floor, a ceiling, every scripted toy and learned runs, on days of
play with the train cats and with the held-out cats, normalised between floor and ceiling.

``python -m benchmarks.suite --task TASK [--runs RUN_DIR ...] [--days-train 12] [--days-heldout 8]
[--out runs/suite/TASK] [--reference]``; ``--summary-only`` plays nothing and rewrites the summaries
of an existing ``<out>/suite.json`` with this code (:func:`read_suite`);
``python -m benchmarks.suite --oracle-speed`` times the oracle (:func:`oracle_speed`).

``TASK`` is a days task: its scripted cat is the ``population`` cat
(:class:`catmouse.behaviours.population.PopulationCat`), each episode one session of a day. Every
policy plays ``--days-train`` days against the train cats and ``--days-heldout`` days against the
held-out cats (``draw="cycle"``: day d plays the set's cat d mod the set's size, so each cat gets
its share of days; the task's sessions, rests and habituation otherwise), on the same env seeds
for every policy (day d, session s: ``--seed + 1000·d + s``), so days are paired across policies.

Policies: the **floor** (the random-walk toy, :data:`FLOOR`), the **ceiling** (the oracle toy,
:class:`catmouse.behaviours.oracle.OracleToy`, which reads the cat's true state and plans), every
scripted toy of :data:`SCRIPTED`, and each learned run folder given to ``--runs`` (its saved policy,
loaded as ``benchmarks.evaluate`` does).

The primary score is **engaged seconds per day** (the sum over a day's sessions of the seconds the
cat was engaged, :mod:`catmouse.core.metrics`); beside it, per day: the seconds played, the
median response latency (mean over sessions), the path efficiency (engagements per metre of toy
path, over the day) and the cat's tiredness at the end of its sessions (mean). Each policy's
**normalised score** per cat set is ``(policy − floor) / (oracle − floor)`` of the mean engaged
seconds per day (:func:`normalised`: 0 is the floor, 1 the oracle), with a 95 % paired bootstrap
interval over days (:func:`normalised_score`); engaged seconds have Student-t intervals
(:func:`benchmarks.stats.mean_ci`).

Learned runs are also pooled by algorithm (:func:`algorithm_rows`: a run ``<task>/<algo>/seed_<n>``
belongs to ``<task>/<algo>``): the mean normalised score over seeds on each cat set with its
Student-t interval over seeds, the generalisation gap (train − held-out, seed by seed), every
pair of algorithms compared with Welch's interval over seeds (:func:`comparisons`, worded by
:func:`benchmarks.stats.claim`), and the headroom check (:func:`headroom`: the best algorithm's
held-out score below :data:`HEADROOM`).

Writes, atomically, ``<out>/suite.json`` (every day of every policy, the summaries, the command,
the git commit) and ``<out>/suite.md`` (the table and the command that made it). ``<out>`` is
``runs/suite/<task>`` unless given; inside ``results/`` it needs ``--reference``. It resumes: each
policy's days on one cat set are kept in ``<out>/parts/`` as they finish, and a part made with the
same commit, task, days and seed is read back instead of played again.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.io import SCRATCH, check_output, write_json_atomic, write_text_atomic
from benchmarks.stats import claim, mean_ci, welch

ROOT = Path(__file__).resolve().parents[1]
FLOOR = "random_walk"
"""The floor of the normalised score: the scripted random-walk toy."""
CEILING = "oracle"
"""The ceiling: :class:`catmouse.behaviours.oracle.OracleToy`."""
SCRIPTED = ("still", "random_walk", "circle", "figure8", "run_away")
"""The scripted toys the suite plays (``catmouse.behaviours.SCRIPTED_TOYS``)."""
CAT_SETS = ("train", "heldout")
HEADROOM = 0.8
"""The suite has headroom while the best algorithm's mean normalised score on the held-out cats is
below this (issue 24: above it, the days are to be made harder)."""
SEED = 24000
"""The env seed of day 0, session 0 (away from the runner's training and evaluation seeds)."""


# --------------------------------------------------------------------------- the arithmetic
def normalised(policy: float, floor: float, ceiling: float) -> float:
    """``(policy − floor) / (ceiling − floor)``: 0 at the floor, 1 at the ceiling. ValueError
    unless the ceiling is above the floor (there is no scale between them otherwise)."""
    vals = {"policy": policy, "floor": floor, "ceiling": ceiling}
    for name, v in vals.items():
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not math.isfinite(v):
            raise ValueError(f"normalised: {name}={v!r} must be a finite number")
    if not ceiling > floor:
        raise ValueError(f"normalised: ceiling={ceiling!r} must be above floor={floor!r}")
    return (float(policy) - float(floor)) / (float(ceiling) - float(floor))


def normalised_score(policy, floor, ceiling, rng_seed: int = 0, n: int = 10000, level: float = 0.95) -> dict:
    """The normalised score of the means of per-day values and its paired percentile bootstrap
    interval.

    Args:
        policy, floor, ceiling: (days,) per-day values (engaged seconds) on the same days (the
            same cats and env seeds), so day i of each is resampled together.
        rng_seed: the bootstrap's own generator, ``np.random.default_rng(rng_seed)``.
        n: bootstrap resamples.
        level: the interval's coverage.

    Returns:
        ``{"score", "lo", "hi", "days", "level", "resamples"}``: the score of the means
        (:func:`normalised`) and the interval of the resampled scores (resamples whose ceiling is
        not above their floor are left out; ``resamples`` counts those kept).
    """
    arrays = {}
    for name, v in (("policy", policy), ("floor", floor), ("ceiling", ceiling)):
        a = np.asarray(v, dtype=float)
        if a.ndim != 1 or len(a) < 1 or not np.all(np.isfinite(a)):
            raise ValueError(f"normalised_score: {name} must be a non-empty 1-D sequence of finite numbers, "
                             f"got {v!r}")
        arrays[name] = a
    p, f, c = arrays["policy"], arrays["floor"], arrays["ceiling"]
    if not (len(p) == len(f) == len(c)):
        raise ValueError(f"normalised_score: policy, floor and ceiling must cover the same days, got "
                         f"{len(p)}, {len(f)} and {len(c)}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"normalised_score: n={n!r} must be a positive integer")
    if not (isinstance(level, float) and 0.0 < level < 1.0):
        raise ValueError(f"normalised_score: level={level!r} must be a float in (0, 1)")
    score = normalised(float(p.mean()), float(f.mean()), float(c.mean()))
    rng = np.random.default_rng(rng_seed)
    idx = rng.integers(0, len(p), size=(n, len(p)))
    pm, fm, cm = p[idx].mean(axis=1), f[idx].mean(axis=1), c[idx].mean(axis=1)
    ok = cm > fm
    scores = (pm[ok] - fm[ok]) / (cm[ok] - fm[ok])
    if len(scores) == 0:
        lo = hi = math.nan
    else:
        lo, hi = (float(q) for q in np.quantile(scores, [(1 - level) / 2, (1 + level) / 2]))
    return {"score": score, "lo": lo, "hi": hi, "days": len(p), "level": level, "resamples": int(ok.sum())}


def day_rows(sessions: list) -> dict:
    """One day's figures from its sessions' metrics rows (``engagement_s``, ``duration_s``,
    ``response_latency_s``, ``engagements``, ``path_m``, ``tiredness``)."""
    lat = [s["response_latency_s"] for s in sessions if s["response_latency_s"] is not None
           and math.isfinite(s["response_latency_s"])]
    path = sum(s["path_m"] for s in sessions)
    return {"engaged_s": float(sum(s["engagement_s"] for s in sessions)),
            "duration_s": float(sum(s["duration_s"] for s in sessions)),
            "latency_s": float(np.mean(lat)) if lat else math.nan,
            "path_efficiency": (float(sum(s["engagements"] for s in sessions) / path) if path > 0
                                else math.nan),
            "tiredness": float(np.mean([s["tiredness"] for s in sessions])),
            "sessions": len(sessions)}


def _interval(values) -> dict:
    i = mean_ci(values)
    return {"mean": i.mean, "lo": i.lo, "hi": i.hi, "n": i.n}


def algorithm_rows(rows: list) -> list:
    """The learned runs of `rows` grouped by algorithm: a run named ``<task>/<algo>/seed_<n>``
    belongs to ``<task>/<algo>``. Per group: its runs, each run's normalised score on the train
    and on the held-out cats, their means over seeds with a Student-t interval (NaN bounds with
    one seed), the generalisation gap (train − held-out, run by run) and the held-out engaged
    seconds per day, likewise. Groups in the order of their first run."""
    groups = {}
    for r in rows:
        if isinstance(r.get("run"), str):  # a learned run (scripted toys, the floor, the oracle: None)
            groups.setdefault(r["name"].rsplit("/", 1)[0], []).append(r)
    out = []
    for name, runs in groups.items():
        train = [r["train_normalised"]["score"] for r in runs]
        held = [r["heldout_normalised"]["score"] for r in runs]
        out.append({"name": name, "runs": [r["name"] for r in runs],
                    "train": _interval(train), "heldout": _interval(held),
                    "gap": _interval([t - h for t, h in zip(train, held)]),
                    "heldout_engaged_s": _interval([r["heldout"]["engaged_s"] for r in runs]),
                    "train_scores": train, "heldout_scores": held})
    return out


def comparisons(algos: list) -> list:
    """Every pair of algorithms with two runs or more: Welch's interval of the difference of their
    held-out normalised scores over seeds (:func:`benchmarks.stats.welch`), with the claim it
    backs (:func:`benchmarks.stats.claim`: written "scores higher" only where it excludes 0). Each
    pair is put the way its means point: ``a`` is the one with the higher mean, so the difference
    (``a − b``) the claim prints is the one its sentence states."""
    out = []
    ok = [a for a in algos if len(a["heldout_scores"]) >= 2]
    for i, first in enumerate(ok):
        for second in ok[i + 1:]:
            a, b = ((first, second) if first["heldout"]["mean"] >= second["heldout"]["mean"]
                    else (second, first))
            d = welch(a["heldout_scores"], b["heldout_scores"])
            out.append({"a": a["name"], "b": b["name"], "diff": d.diff, "lo": d.lo, "hi": d.hi, "p": d.p,
                        "claim": claim(d, f"`{a['name']}` scores higher than `{b['name']}` on the held-out "
                                          "cats")})
    return out


def headroom(algos: list) -> dict | None:
    """The best algorithm by mean held-out normalised score, and whether it stays below
    :data:`HEADROOM` (None without learned runs)."""
    if not algos:
        return None
    best = max(algos, key=lambda a: a["heldout"]["mean"])
    return {"best": best["name"], "score": best["heldout"]["mean"], "threshold": HEADROOM,
            "headroom": bool(best["heldout"]["mean"] < HEADROOM)}


# --------------------------------------------------------------------------- playing days
def population_cat(task, config, cats: str, sessions: int | None = None):
    """The task's population cat on the cat set `cats`, each of its cats in turn (``draw="cycle"``)."""
    from catmouse.behaviours import PopulationCat
    name, params = task.scripted.get("cat_0", (None, {}))
    if name != "population":
        raise ValueError(f"--task {task.name}: its cat is {name!r}, not the population cat: not a days task "
                         "(playmeow_days-v0, mouse_days-v0)")
    params = dict(params, cats=cats, draw="cycle")
    if sessions is not None:
        params["sessions"] = sessions
    return PopulationCat(config, "cat_0", **params)


def learned_policy(run_dir, task):
    """The saved policy of a run folder, loaded as :mod:`benchmarks.evaluate` loads it."""
    from benchmarks.evaluate import _check_same_spaces
    from benchmarks.registry import get_algorithm
    cfg = Path(run_dir) / "config.json"
    if not cfg.exists():
        raise ValueError(f"--runs {run_dir}: no config.json there: not a run folder")
    run = json.loads(cfg.read_text())["run"]
    if run["task"]["name"] != task.name:
        _check_same_spaces(run["task"], task)
    return get_algorithm(run["algo"]).load_policy(run_dir, task)


def play_days(task, entry: str, cats: str, days: int, seed: int = SEED, max_cycles: int | None = None,
              sessions: int | None = None, run_dir=None) -> list:
    """`days` days of `entry` (a scripted toy's name, ``"oracle"``, or ``"run"`` with `run_dir`)
    against the cat set `cats`; one :func:`day_rows` dict per day, with its cat and sessions."""
    from catmouse.behaviours import SCRIPTED_TOYS, ScriptedDriver
    from catmouse.behaviours.oracle import OracleToy
    from catmouse.core.metrics import RecordEpisodeStatistics
    env = task.make_env(**({} if max_cycles is None else {"max_cycles": max_cycles}))
    cat = population_cat(task, env.config, cats, sessions)
    policies = {"cat_0": cat}
    learned = None
    if entry == CEILING:
        policies["mouse_0"] = OracleToy(env.config, "mouse_0", cat=cat)
    elif entry == "run":
        learned = learned_policy(run_dir, task)
        for agent, (name, params) in learned.scripted_agents().items():
            policies[agent] = SCRIPTED_TOYS[name](env.config, agent, **params)
    elif entry in SCRIPTED_TOYS:
        policies["mouse_0"] = SCRIPTED_TOYS[entry](env.config, "mouse_0")
    else:
        raise ValueError(f"entry={entry!r}: not a scripted toy ({', '.join(SCRIPTED_TOYS)}), 'oracle' "
                         "or 'run'")
    recorder = RecordEpisodeStatistics(ScriptedDriver(env, policies), behaviour=True)
    out = []
    for d in range(days):
        rows = []
        for s in range(cat.sessions):
            env_seed = seed + 1000 * d + s
            obs, _ = recorder.reset(seed=env_seed)
            if learned is not None:
                learned.reset(env_seed)
            while env.agents:
                obs, *_ = recorder.step(learned.act(obs) if learned is not None else None)
            rows.append(dict(recorder.episode, env_seed=env_seed, cat=cat.name, day=cat.day,
                             session=cat.session, tiredness=float(env.world.tiredness[0])))
        names = {r["cat"] for r in rows}
        if len(names) != 1 or rows[0]["session"] != 0:
            raise RuntimeError(f"day {d}: the population cat's day is out of step with the suite's ({rows})")
        keep = ("env_seed", "session", "engagement_s", "duration_s", "end_reason", "engagements", "path_m",
                "response_latency_s", "tiredness")
        out.append(dict(day_rows(rows), day=d, cat=rows[0]["cat"],
                        per_session=[{k: r[k] for k in keep} for r in rows]))
    env.close()
    return out


# --------------------------------------------------------------------------- summaries
def summary(days: list) -> dict:
    """Means over days (engaged seconds with their Student-t interval)."""
    eng = [d["engaged_s"] for d in days]
    ci = mean_ci(eng) if len(eng) > 1 else None
    out = {"days": len(days), "engaged_s": float(np.mean(eng)),
           "engaged_ci95": [ci.lo, ci.hi] if ci is not None else [math.nan, math.nan]}
    for k in ("duration_s", "latency_s", "path_efficiency", "tiredness"):
        vals = [d[k] for d in days if math.isfinite(d[k])]
        out[k] = float(np.mean(vals)) if vals else math.nan
    return out


def _git(*args) -> str | None:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              timeout=20).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _fmt(x, digits=1) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def markdown(result: dict) -> str:
    """The suite's table, with the command and the commit that made it."""
    lines = [f"# The suite on `{result['task']}`", "",
             f"Made by `{result['command']}` at commit `{result['git_commit']}`"
             + (f"; its summaries (by algorithm, the comparisons, the headroom) rewritten by "
                f"`{result['summary']['command']}` at commit `{result['summary']['git_commit']}`"
                if result.get("summary") else "") + ". Days: "
             f"{result['days']['train']} with the train cats, {result['days']['heldout']} with the held-out "
             "cats "
             f"(each cat in turn), {result['sessions']} sessions a day, env seeds from {result['seed']} "
             f"(day d, session s: seed + 1000·d + s), the same for every policy"
             + (f"; sessions cut to {result['max_cycles']} steps" if result["max_cycles"] else "") + ".", "",
             "Engaged: seconds the cat was engaged per day (mean [95 % t interval over days]). Normalised: "
             f"(policy − floor) / (oracle − floor) of the means, floor `{FLOOR}`, ceiling `{CEILING}` "
             "[95 % paired bootstrap interval over days]. Beside them, on the held-out cats, per day: "
             "seconds played, median response latency (s), path efficiency (engagements per metre), "
             "the cat's tiredness at a session's end (of 50).", "",
             "| policy | train: engaged s/day | train: normalised | held-out: engaged s/day | "
             "held-out: normalised | played s/day | latency s | path eff. | tiredness |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in result["rows"]:
        cells = [f"`{row['name']}`"]
        for s in CAT_SETS:
            m, n = row[s], row[f"{s}_normalised"]
            lo, hi = m["engaged_ci95"]
            cells.append(f"{_fmt(m['engaged_s'])} [{_fmt(lo)}, {_fmt(hi)}]")
            cells.append(f"{_fmt(n['score'], 2)} [{_fmt(n['lo'], 2)}, {_fmt(n['hi'], 2)}]")
        h = row["heldout"]
        cells += [_fmt(h["duration_s"]), _fmt(h["latency_s"], 2), _fmt(h["path_efficiency"], 3),
                  _fmt(h["tiredness"])]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    algos = result.get("algorithms") or []
    if algos:
        lines += ["## By algorithm", "",
                  "Each run's normalised score as above; per algorithm the mean over its seeds [95 % t "
                  "interval over seeds], the generalisation gap (train − held-out, seed by seed) and the "
                  "held-out engaged seconds per day.", "",
                  "| algorithm | seeds | train: normalised | held-out: normalised | "
                  "gap (train − held-out) | held-out: engaged s/day |", "|---|---|---|---|---|---|"]
        for a in algos:
            cells = [f"`{a['name']}`", str(len(a["runs"]))]
            for k, digits in (("train", 2), ("heldout", 2), ("gap", 2), ("heldout_engaged_s", 1)):
                i = a[k]
                cells.append(f"{_fmt(i['mean'], digits)} [{_fmt(i['lo'], digits)}, {_fmt(i['hi'], digits)}]")
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
        lines += [f"- {c['claim']}." for c in result.get("comparisons") or []]
        h = result.get("headroom")
        if h:
            verdict = ("below it: the suite has headroom" if h["headroom"] else
                       "not below it: no headroom, the days are to be made harder")
            lines.append(f"- Headroom: the best algorithm on the held-out cats, `{h['best']}`, scores "
                         f"{h['score']:.2f}, {verdict} (threshold {h['threshold']}).")
        lines.append("")
    return "\n".join(lines)


def _clean(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def _floats(obj):
    """JSON's None back to NaN where a figure was missing (read-back parts)."""
    if obj is None:
        return math.nan
    if isinstance(obj, dict):
        return {k: (v if k in ("cat", "end_reason") else _floats(v)) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_floats(v) for v in obj]
    return obj


def oracle_speed(task_name: str = "playmeow_dot-v1", seeds=(1000, 1001),
                 max_cycles: int | None = None) -> list:
    """The oracle's cost: one whole session per seed of `task_name` (its stalking cat), timed.

    Returns one dict per seed: ``decisions`` (the oracle's planned ones), ``cpu_s`` (this process's
    CPU time, env steps included), ``wall_s``, ``engaged_s``, ``duration_s`` and ``cpu_per_100s``
    (CPU seconds per 100 s played: a toy mouse's session may end early, caught). The budget
    (issue 24): a 100 s session, 1000 steps, in at most 10 s. A toy-mouse task
    (``toy_vs_stalker-v0``) times the oracle's mouse planning.
    """
    from catmouse.behaviours import ScriptedDriver, StalkingCat
    from catmouse.behaviours.oracle import OracleToy
    from catmouse.core.metrics import RecordEpisodeStatistics
    from catmouse.tasks import get_task
    env = get_task(task_name).make_env(**({} if max_cycles is None else {"max_cycles": max_cycles}))
    out = []
    for seed in seeds:
        cat = StalkingCat(env.config, "cat_0")
        toy = OracleToy(env.config, cat=cat)
        recorder = RecordEpisodeStatistics(ScriptedDriver(env, {"cat_0": cat, "mouse_0": toy}))
        recorder.reset(seed=seed)
        c0, w0 = time.process_time(), time.perf_counter()
        while env.agents:
            recorder.step(None)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        out.append({"task": task_name, "seed": seed, "decisions": toy.plans, "cpu_s": cpu, "wall_s": wall,
                    "engaged_s": recorder.episode["engagement_s"],
                    "duration_s": recorder.episode["duration_s"],
                    "cpu_per_100s": 100.0 * cpu / max(recorder.episode["duration_s"], 1e-9)})
    env.close()
    return out


# --------------------------------------------------------------------------- the command
def main(argv=None) -> dict:
    from catmouse.behaviours import SCRIPTED_TOYS
    from catmouse.tasks import get_task
    ap = argparse.ArgumentParser(prog="python -m benchmarks.suite", description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", help="a days task (playmeow_days-v0, mouse_days-v0)")
    ap.add_argument("--runs", nargs="*", default=[],
                    help="learned run folders (results/<task>/<algo>/seed_k)")
    ap.add_argument("--toys", nargs="*", default=None,
                    help=f"the scripted toys besides the floor (default all: {', '.join(SCRIPTED)})")
    ap.add_argument("--days-train", type=int, default=12,
                    help="days with the train cats (default 12: each once)")
    ap.add_argument("--days-heldout", type=int, default=8,
                    help="days with the held-out cats (default 8: each twice)")
    ap.add_argument("--seed", type=int, default=SEED, help=f"env seed of day 0, session 0 (default {SEED})")
    ap.add_argument("--sessions", type=int, default=None, help="sessions a day (default the task's)")
    ap.add_argument("--max-cycles", type=int, default=None, help="steps a session (default the task's)")
    ap.add_argument("--out", default=None, help="output folder (default runs/suite/<task>)")
    ap.add_argument("--reference", action="store_true",
                    help="allow --out inside results/ (the committed table)")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--summary-only", action="store_true",
                    help="play nothing: rewrite the summaries (by algorithm, comparisons, headroom) of "
                         "<out>/suite.json from its days, and suite.md, with this commit's code")
    ap.add_argument("--oracle-speed", action="store_true",
                    help="only time the oracle: a whole session on two seeds of playmeow_dot-v1, or of "
                         "--task (a task with the stalking cat, e.g. toy_vs_stalker-v0); prints JSON")
    args = ap.parse_args(argv)
    command = "python -m benchmarks.suite " + " ".join(sys.argv[1:] if argv is None else argv)
    if args.oracle_speed:
        timing = oracle_speed(args.task or "playmeow_dot-v1")
        print(json.dumps(timing, indent=1))
        return {"oracle_speed": timing}
    if args.task is None:
        ap.error("--task is required (a days task: playmeow_days-v0, mouse_days-v0)")
    if args.summary_only:
        try:
            out = Path(check_output(args.out or SCRATCH / "suite" / args.task, args.reference))
            result = read_suite(out, args.task)
        except ValueError as e:
            ap.error(str(e))
        result = summarise(result)
        result["summary"] = {"command": command, "git_commit": _git("rev-parse", "HEAD")}
        return write_suite(out, result, args.quiet)
    try:
        task = get_task(args.task)
        population_cat(task, task.config, "train")
    except ValueError as e:
        ap.error(str(e))
    for name in ("days_train", "days_heldout"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} {getattr(args, name)}: must be at least 1")
    toys = list(SCRIPTED) if args.toys is None else list(args.toys)
    for t in toys:
        if t not in SCRIPTED_TOYS:
            ap.error(f"--toys: {t!r} is not one of {sorted(SCRIPTED_TOYS)}")
    for r in args.runs:
        if not (Path(r) / "config.json").exists():
            ap.error(f"--runs {r}: no config.json there: not a run folder")
    try:
        out = check_output(args.out or SCRATCH / "suite" / task.name, args.reference)
    except ValueError as e:
        ap.error(str(e))
    commit = _git("rev-parse", "HEAD")
    entries = [(FLOOR, FLOOR, None), (CEILING, CEILING, None)]
    entries += [(t, t, None) for t in toys if t != FLOOR]
    entries += [(_run_name(r), "run", r) for r in args.runs]
    days = {"train": args.days_train, "heldout": args.days_heldout}
    parts = Path(out) / "parts"
    played = {}
    for cats in ("heldout", "train"):  # the held-out cats first: the primary score
        for name, entry, run_dir in entries:
            key = {"task": task.name, "entry": name, "run": None if run_dir is None else str(run_dir),
                   "cats": cats, "days": days[cats], "seed": args.seed, "sessions": args.sessions,
                   "max_cycles": args.max_cycles, "git_commit": commit}
            path = parts / f"{name.replace('/', '__')}__{cats}.json"
            if path.exists():
                old = json.loads(path.read_text())
                if old.get("key") == key:
                    played[name, cats] = _floats(old["days"])
                    continue
            t0 = time.perf_counter()
            got = play_days(task, entry, cats, days[cats], args.seed, args.max_cycles, args.sessions, run_dir)
            wall = time.perf_counter() - t0
            write_json_atomic(path, _clean({"key": key, "wall_s": wall, "days": got}))
            played[name, cats] = got
            if not args.quiet:
                mean = np.mean([d["engaged_s"] for d in got])
                print(f"{name} on the {cats} cats: {mean:.1f} engaged s/day ({wall:.0f} s)", file=sys.stderr,
                      flush=True)
    rows = []
    for name, _, run_dir in entries:
        row = {"name": name, "run": None if run_dir is None else str(run_dir)}
        for cats in CAT_SETS:
            eng = [d["engaged_s"] for d in played[name, cats]]
            floor = [d["engaged_s"] for d in played[FLOOR, cats]]
            ceiling = [d["engaged_s"] for d in played[CEILING, cats]]
            row[cats] = summary(played[name, cats])
            try:
                row[f"{cats}_normalised"] = normalised_score(eng, floor, ceiling)
            except ValueError as e:  # the oracle not above the floor: no scale
                row[f"{cats}_normalised"] = {"score": math.nan, "lo": math.nan, "hi": math.nan,
                                             "error": str(e)}
            row[f"{cats}_days"] = played[name, cats]
        rows.append(row)
    sessions = played[FLOOR, "train"][0]["sessions"]
    result = {"task": task.name, "command": command,
              "git_commit": commit,
              "git_dirty": bool(_git("status", "--porcelain", "--", "catmouse", "agents", "benchmarks")),
              "days": days, "sessions": sessions, "seed": args.seed, "max_cycles": args.max_cycles,
              "floor": FLOOR, "ceiling": CEILING, "rows": rows}
    return write_suite(Path(out), summarise(result), args.quiet)


def summarise(result: dict) -> dict:
    """`result` with its summaries made from its rows: :func:`algorithm_rows`, :func:`comparisons`,
    :func:`headroom`."""
    algos = algorithm_rows(result["rows"])
    return {**result, "algorithms": algos, "comparisons": comparisons(algos), "headroom": headroom(algos)}


def read_suite(out: Path, task: str) -> dict:
    """``--summary-only``: `out`'s ``suite.json``, which must be the suite of `task` (its summaries
    are then made again by this code from the days it holds: nothing is played, the command and
    commit that played them are kept, this one's recorded under ``summary``)."""
    path = out / "suite.json"
    if not path.exists():
        raise ValueError(f"--summary-only: no {path}: run the suite first")
    result = json.loads(path.read_text())
    if result.get("task") != task:
        raise ValueError(f"--summary-only: {path} is the suite of {result.get('task')!r}, "
                         f"not of --task {task}")
    return result


def write_suite(out: Path, result: dict, quiet: bool) -> dict:
    """``<out>/suite.json`` and ``<out>/suite.md`` of `result`, atomically; printed unless `quiet`."""
    write_json_atomic(out / "suite.json", _clean(result))
    write_text_atomic(out / "suite.md", markdown(result))
    if not quiet:
        print(markdown(result))
    return result


def _run_name(run_dir) -> str:
    """``<task folder>/<algo folder>/<seed folder>`` of a run folder (the task it trained on)."""
    p = Path(run_dir).resolve()
    return f"{p.parent.parent.name}/{p.parent.name}/{p.name}"


if __name__ == "__main__":
    main()
