"""Aggregate finished runs into a README: ``python -m benchmarks.report [--results DIR]``.

``--results`` is the tree of runs to read (default ``runs/``, where ``benchmarks.run`` writes);
the report goes to ``<results>/README.md`` (or ``--out``) and each task's comparison figure to
``<task>/comparison.png`` beside it. The committed reference report is rewritten only when asked
for: ``python -m benchmarks.report --results results --reference``.

For every task folder under ``--results`` and every algorithm folder in it, the runs
``seed_*/eval.json`` contribute their evaluation means; the table gives, per metric, the mean over
seeds ± the half-width of a 95 % Student-t interval over seeds (definitions:
``catmouse.core.metrics``; the summaries: ``benchmarks.metrics``). The README also lists the commands
that produced the runs (from each ``config.json``), the git commits, the comparison figure
(``comparison.png``: final duration per algorithm and the mean learning curves, written to
``<task>/comparison.png`` beside the README), a task's ``NOTES.md`` when there is one, and the
speed figures of ``runner_speed.json`` when present. Unfinished runs (no ``eval.json``) are
listed, not averaged.

``--serve`` serves the same tables, every run's curves, config and evaluation, and episode
replays as a web page instead (:mod:`benchmarks.browse`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from benchmarks.io import check_output, write_text_atomic
from benchmarks.metrics import mean_band
from benchmarks.results import COLUMNS, _num, aggregate, collect, fmt, learners_of


def table(groups: dict) -> list:
    learners = sorted({a for g in groups.values() for a in learners_of(g)})
    head = ["algorithm", "seeds", "train steps"] + [c[1] for c in COLUMNS] + [f"return {a}" for a in learners]
    head.append("how evaluation episodes ended")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for algo, g in groups.items():
        if not g["evals"]:
            continue
        steps = sorted({e["train_steps"] for e in g["evals"]})
        cells = [algo, str(len(g["evals"])), f"{steps[0]:,}" if len(steps) == 1 else f"{steps[0]:,}–{steps[-1]:,}"]
        cells += [fmt(aggregate(g, k), d) for k, _, d in COLUMNS]
        cells += [fmt(aggregate(g, f"return_{a}"), 1) for a in learners]
        cells.append(end_reasons(g))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def end_reasons(group) -> str:
    """How the evaluation episodes of all seeds ended, in percent, most common first."""
    counts = {}
    for e in group["evals"]:
        for k, v in e["metrics"].get("end_reasons", {}).items():
            counts[k] = counts.get(k, 0) + v
    total = sum(counts.values()) or 1
    return ", ".join(f"{k} {100 * v / total:.0f} %" for k, v in sorted(counts.items(), key=lambda kv: -kv[1]))


def curve(group) -> tuple:
    """(bin centres in env steps, mean, lo, hi) over seeds of the training duration curve."""
    curves = [e["learning_curve"] for e in group["evals"] if "learning_curve" in e]
    if not curves:
        return [], [], [], []
    edges = np.asarray(curves[0]["step_bin_edges"], dtype=float)
    centres = (edges[:-1] + edges[1:]) / 2
    ys = np.array([[_num(v) for v in c["duration_s"]] for c in curves if len(c["duration_s"]) == len(centres)])
    return (centres.tolist(), *mean_band(ys))


def curve_line(algo: str, c) -> str:
    """The report's line on a learning curve: the mean training duration in the first and last
    bins of the steps where a training episode ended (none may end early in a long session)."""
    centres, mean = c[0], c[1]
    ended = [i for i, v in enumerate(mean) if np.isfinite(v)]
    if not ended:
        return ""
    pct = 100 // len(centres)
    i, j = ended[0], ended[-1]
    start = (f"in the first {pct} % of the steps" if i == 0 else f"in the {i * pct}–{(i + 1) * pct} % bin of the "
             "steps (the first in which a training episode of every seed ended)")
    end = "in the last" if j == len(centres) - 1 else f"in the {j * pct}–{(j + 1) * pct} % bin"
    return f"- {algo}: training episode duration {mean[i]:.1f} s {start} → {mean[j]:.1f} s {end} (mean over seeds)."


STATIC = {"scripted": "no training", "bc": "learns from demonstrations, not env steps"}
"""The algorithms whose training episodes do not learn from env steps: the figure draws their level."""
SAMPLE_EFFICIENCY = ("ppo", "bc_ppo")
"""Where a task has both, the report compares how fast their training episodes' engagement grows
(the run named ``ppo`` against every run of ``--algo bc_ppo``, whatever its ``--name``)."""
BIN_STEPS = 50_000
REACH = 0.95


def read_episodes(run_dir: Path) -> list:
    """The rows of a run's ``episodes.csv``, or of ``episodes.csv.gz`` (the committed reference
    folders of long runs keep it gzipped, byte for byte the runner's file inside)."""
    import csv
    import gzip
    path = run_dir / "episodes.csv"
    if path.exists():
        with path.open(newline="") as f:
            return list(csv.DictReader(f))
    with gzip.open(run_dir / "episodes.csv.gz", "rt", newline="") as f:
        return list(csv.DictReader(f))


def engaged_curves(results: Path, task: str, algo: str, seeds) -> np.ndarray:
    """(seeds, bins) mean engaged seconds (duration x engaged fraction) of the training episodes
    that ended in each bin of :data:`BIN_STEPS` env steps (NaN where none did)."""
    runs = []
    for seed in seeds:
        rows = read_episodes(results / task / algo / f"seed_{seed}")
        steps = np.array([float(r["steps"]) for r in rows])
        eng = np.array([float(r["duration_s"]) * float(r["engaged_fraction"]) for r in rows])
        b = (np.maximum(steps - 1, 0) // BIN_STEPS).astype(int)
        runs.append([eng[b == k].mean() if (b == k).any() else math.nan for k in range(b.max() + 1)])
    width = max(len(r) for r in runs)
    return np.array([r + [math.nan] * (width - len(r)) for r in runs])


def sample_efficiency(results: Path, groups: dict, task: str) -> dict | None:
    """PPO's final engaged seconds (the mean of its seeds' last bin) and, per algorithm and seed,
    the env steps until a bin's mean first reaches :data:`REACH` of it."""
    base, other = SAMPLE_EFFICIENCY
    algos = [base] + sorted(a for a, g in groups.items() if g.get("seeds") and g["evals"][0].get("algo") == other)
    if not groups.get(base, {}).get("seeds") or len(algos) < 2:
        return None
    curves = {a: engaged_curves(results, task, a, groups[a]["seeds"]) for a in algos}
    final = float(np.nanmean([c[~np.isnan(c)][-1] for c in curves[base]]))
    reach = {}
    for a, c in curves.items():
        reach[a] = []
        for row in c:
            hit = np.flatnonzero(row >= REACH * final)
            reach[a].append(int((hit[0] + 1) * BIN_STEPS) if len(hit) else None)
    return {"final": final, "curves": curves, "reach": reach}


def sample_efficiency_lines(se: dict, groups: dict) -> list:
    base = SAMPLE_EFFICIENCY[0]
    lines = [f"### Sample efficiency: {', '.join(a for a in se['reach'] if a != base)} against {base}", "",
             f"Training episodes' engaged seconds (duration × engaged fraction), binned by {BIN_STEPS:,} env steps; "
             f"{base}'s final level is the mean of its seeds' last bin, {se['final']:.1f} s. Env steps until a "
             f"bin first reaches {100 * REACH:.0f} % of it ({REACH * se['final']:.1f} s), per seed:", "",
             "| algorithm | budget (env steps) | steps to reach, per seed | mean of the seeds that reach it |",
             "|---|---|---|---|"]
    for a in se["reach"]:
        r = se["reach"][a]
        got = [v for v in r if v is not None]
        budget = max(e["train_steps"] for e in groups[a]["evals"])
        per = ", ".join(f"{v:,}" if v is not None else "not reached" for v in r)
        mean = f"{np.mean(got):,.0f} ({len(got)} of {len(r)})" if got else "–"
        lines.append(f"| {a} | {budget:,} | {per} | {mean} |")
    return lines + ["", "![sample efficiency](sample_efficiency.png)", ""]


def commands(data: dict) -> list:
    seen = []
    for groups in data.values():
        for g in groups.values():
            for cfg in g["configs"]:
                cmds = [cfg["provenance"]["command"]] + [r["command"] for r in cfg.get("resumed", [])]
                for c in cmds:
                    line = " ".join(c)
                    if line not in seen:
                        seen.append(line)
    return seen


def commits(data: dict) -> list:
    out = set()
    for groups in data.values():
        for g in groups.values():
            for cfg in g["configs"]:
                p = cfg["provenance"]
                out.add(f"{p['git_commit']}{' (dirty tree)' if p.get('git_dirty') else ''}")
    return sorted(out)


def render(results: Path, data: dict, plots: dict, report_cmd: str, reference: bool = False,
           efficiency: dict | None = None) -> str:
    """The report's Markdown; `efficiency`: task -> :func:`sample_efficiency` where it has one."""
    lines = ["# Reference results" if reference else f"# Results under {results}", "",
             "Generated by `" + report_cmd + "` from the run folders below "
             "(`<task>/<algorithm>/seed_<n>/`: config.json, episodes.csv, eval.json, curves.png, checkpoints). "
             "Each cell is the mean over seeds of the runs' final evaluation means (held-out env seeds, "
             "greedy policies) ± the half-width of a 95 % Student-t interval over seeds. Metric definitions: "
             "`catmouse/core/metrics.py`.", "", "## How they were produced", "", "```bash"]
    lines += commands(data) + [report_cmd, "```", "",
              "The commands are as each run recorded them. The runner writes into `results/` only with "
              "`--out results --reference` (before that became so, `results/` was its default folder); without "
              "them the same command writes into `runs/`.", ""]
    cs = commits(data)
    if cs:
        lines += ["Git commit(s) of the runs: " + ", ".join(f"`{c}`" for c in cs) + ".", ""]
    for task, groups in data.items():
        lines += [f"## {task}", ""]
        cfgs = [c for g in groups.values() for c in g["configs"]]
        if cfgs:
            lines += [cfgs[0].get("task_description", ""), ""]
        lines += table(groups) + [""]
        if task in plots:
            lines += [f"![{task}: final duration and learning curves]({plots[task]})", ""]
        se = (efficiency or {}).get(task)
        if se is not None:
            lines += [line.replace("(sample_efficiency.png)", f"({task}/sample_efficiency.png)")
                      for line in sample_efficiency_lines(se, groups)]
        for algo, g in groups.items():
            line = curve_line(algo, curve(g))
            if line:
                lines.append(line)
            if g["unfinished"]:
                lines.append(f"- {algo}: unfinished seeds {sorted(g['unfinished'])} (not averaged).")
        lines.append("")
        notes = results / task / "NOTES.md"
        if notes.exists():
            lines += [notes.read_text().strip(), ""]
    speed = results / "runner_speed.json"
    if speed.exists():
        s = json.loads(speed.read_text())
        lines += ["## Speed", "", f"`{s.get('command', 'python -m benchmarks.runner_speed')}`", ""]
        lines += ["| measurement | env steps/s |", "|---|---|"]
        rows = s["steps_per_second"]
        for k, v in (rows.items() if isinstance(rows, dict) else rows):
            lines.append(f"| {k} | {v:,.0f} |")
        lines.append("")
    lines += batched_sections(results)
    lines += predictor_section(results)
    return "\n".join(lines)


def predictor_section(results: Path) -> list:
    """The cat-motion predictor against the two guesses, from ``predictor/metrics.json``."""
    path = results / "predictor" / "metrics.json"
    if not path.exists():
        return []
    m = json.loads(path.read_text())
    e = m["holdout_error_m"]
    lines = ["## Cat-motion predictor", "", f"`{' '.join(m['command'])}`: {m['sessions']} sessions, "
             f"{len(m['holdout_sessions'])} held out; the error (m) of the cat's position {m['horizon_s']:g} s ahead, "
             "the mean over held-out sessions ± the half-width of its 95 % interval across them "
             f"(the model of fold {m['best_fold']}, the best on its validation sessions).", "",
             "| predictor | error (m) |", "|---|---|"]
    for name in ("predictor", "constant_velocity", "last_position"):
        v = e[name]
        lines.append(f"| {name.replace('_', ' ')} | {v['mean']:.3f} ± {(v['ci95'][1] - v['ci95'][0]) / 2:.3f} |")
    v = e["predictor_over_folds"]
    lines += ["", f"Over the {len(m['folds'])} folds' models the predictor's error is {v['mean']:.3f} m "
              f"[{v['ci95'][0]:.3f}, {v['ci95'][1]:.3f}].", "", "![predictor](predictor/predictor.png)", ""]
    notes = results / "predictor" / "NOTES.md"
    if notes.exists():
        lines += [notes.read_text().strip(), ""]
    return lines


def batched_sections(results: Path) -> list:
    """The batched env's speed, the deep-RL training speed and the parity of the batch with the
    single env, from ``speed/batch.json``, ``speed/train.json`` and ``speed/parity.json``."""
    lines = []
    path = results / "speed" / "batch.json"
    if path.exists():
        b = json.loads(path.read_text())
        lines += ["## Batched env speed", "", f"`{b['command']}`", "",
                  "| task | single env (steps/s) | N | batched (env steps/s) | × single | µs per env step: pymunk + rest "
                  "| target |", "|---|---|---|---|---|---|---|"]
        for task, e in b["tasks"].items():
            for n, r in e["batched"].items():
                t = e.get("target")
                target = "" if t is None or str(t["num_envs"]) != n else \
                    f"≥ {t['steps_per_second']:,}: {'met' if t['met'] else 'not met'}"
                split = f"{r['physics_us']:.2f} + {r['rest_us']:.2f}" if "physics_us" in r else ""
                lines.append(f"| {task} | {e['single_env']:,.0f} | {n} | {r['steps_per_second']:,.0f} | "
                             f"{r['times_single']:.1f} | {split} | {target} |")
        lines.append("")
    path = results / "speed" / "train.json"
    if path.exists():
        t = json.loads(path.read_text())
        lines += ["## Deep-RL training speed", "", f"`{t['command']}` (task {t['task']})", "",
                  "| learner | frames/s |", "|---|---|"]
        lines += [f"| {k} | {v:,.0f} |" for k, v in t["frames_per_second"].items()]
        lines.append("")
        if "fast_config" in t:
            fast = ", ".join(f"{k}={v}" for k, v in t["fast_config"].items())
            lines += [f"ppo_batched_fast: the default config with {fast}.", ""]
        c = t.get("default_config_ceiling")
        if c:
            lines += [f"The default config's ceiling here: {c['ceiling']:,.0f} frames/s, its optimisation alone "
                      f"({c['optimisation_alone']:,.0f} frames/s, plain torch) and the batched env alone "
                      f"({c['env_alone']:,.0f}) in sequence; ppo_batched reaches {c['ppo_batched_of_ceiling']:.0%} "
                      "of it.", ""]
    path = results / "speed" / "parity.json"
    if path.exists():
        q = json.loads(path.read_text())
        lines += ["## The batched env against the single env", "", f"`{q['command']}`: the scripted cat against "
                  f"the {q['toy']} toy, {q['episodes']} episodes on each env", "",
                  "| task | figure | single env | batched | intervals overlap |", "|---|---|---|---|---|"]
        for task, e in q["tasks"].items():
            for key, v in e.items():
                if isinstance(v, dict):
                    (m1, c1), (m2, c2) = v["single"], v["batched"]
                    lines.append(f"| {task} | {key} | {m1:.3f} ± {c1:.3f} | {m2:.3f} ± {c2:.3f} | "
                                 f"{'yes' if v['intervals_overlap'] else 'no'} |")
        lines.append("")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.report", description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="runs", help="the runs to read (default: runs)")
    ap.add_argument("--out", help="Markdown file (default: <results>/README.md)")
    ap.add_argument("--no-plot", action="store_true", help="skip comparison.png")
    ap.add_argument("--reference", action="store_true",
                    help="allow writing inside results/ (the committed reference report and figures)")
    ap.add_argument("--serve", action="store_true", help="serve the results browser (benchmarks.browse) over "
                    "--results instead of writing the report: tables, curves, configs, evals, episode replays")
    ap.add_argument("--host", default="127.0.0.1", help="--serve: address to bind (default loopback)")
    ap.add_argument("--port", type=int, default=8766, help="--serve: TCP port (0: a free one, printed)")
    ap.add_argument("--cache", help="--serve: folder to keep rendered replays in (default: a temporary one, "
                    "removed at exit)")
    args = ap.parse_args(argv)
    results = Path(args.results)
    if args.serve:
        from benchmarks.browse import serve
        try:
            serve(results, args.host, args.port, Path(args.cache) if args.cache else None)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            pass
        return 0
    out = Path(args.out) if args.out else results / "README.md"
    try:
        check_output(out, args.reference, "--out" if args.out else f"--out (default for --results {args.results})",
                     folder=False)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    data = collect(results)
    if not data:
        print(f"error: no runs under {results} (expected <task>/<algo>/seed_<n>/config.json)", file=sys.stderr)
        return 2
    efficiency = {task: se for task, groups in data.items()
                  if (se := sample_efficiency(results, groups, task)) is not None}
    plots = {}
    if not args.no_plot:
        from benchmarks.plots import comparison
        for task, groups in data.items():
            fig = {}
            for a, g in groups.items():
                if g["evals"]:
                    d = aggregate(g, "duration_s")
                    fig[a] = {"duration": (d["mean"], *d["ci95"]), "curve": curve(g),
                              "static": STATIC.get(g["evals"][0].get("algo"))}
            if fig:
                path = (out.parent / task / "comparison.png").resolve()
                comparison(path, {task: fig})
                base = out.parent.resolve()
                plots[task] = str(path.relative_to(base)) if path.is_relative_to(base) else str(path)
            if task in efficiency:
                from benchmarks.plots import sample_efficiency as plot_se
                plot_se(out.parent / task / "sample_efficiency.png", task, efficiency[task], BIN_STEPS, REACH)
    cmd = f"python -m benchmarks.report --results {args.results}" + (" --reference" if args.reference else "")
    text = render(results, data, plots, cmd, reference=args.reference, efficiency=efficiency)
    write_text_atomic(out, text + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
