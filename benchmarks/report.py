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
``<task>/comparison.png`` beside the README), a task's ``NOTES.md`` when there is one, and, when
present, the speed figures (``runner_speed.json``, ``speed/*.json``), the cat-motion predictor
(``predictor/metrics.json``, and on the population's held-out cats ``predictor_v1/metrics.json``)
and each task's suite (``suite/<task>/suite.json``). Unfinished runs (no ``eval.json``) are
listed, not averaged.

``--serve`` serves the same tables, every run's curves, config and evaluation, and episode
replays as a web page instead (:mod:`benchmarks.browse`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks import stats
from benchmarks.experiment.curve import STATIC  # the algorithms that do not learn from env steps
from benchmarks.io import check_output, write_text_atomic
from benchmarks.metrics import mean_band
from benchmarks.results import COLUMNS, _num, aggregate, collect, fmt, learners_of


def table_row(cells) -> str:
    """One row of a Markdown table: ``| a | b |``."""
    return "| " + " | ".join(str(c) for c in cells) + " |"


def table_head(cells) -> list:
    """A Markdown table's head: its row of names and the rule under it."""
    return [table_row(cells), "|" + "---|" * len(cells)]


def claim_row(text: str, detail: str = "") -> str:
    """A claim's line in the report: ``- <claim>; <detail>.`` (``- <claim>.`` without `detail`)."""
    return f"- {text}; {detail}." if detail else f"- {text}."


def table(groups: dict) -> list:
    learners = sorted({a for g in groups.values() for a in learners_of(g)})
    head = ["algorithm", "seeds", "train steps"] + [c[1] for c in COLUMNS] + [f"return {a}" for a in learners]
    head.append("how evaluation episodes ended")
    lines = table_head(head)
    for algo, g in groups.items():
        if not g["evals"]:
            continue
        steps = sorted({e["train_steps"] for e in g["evals"]})
        cells = [algo, str(len(g["evals"])), f"{steps[0]:,}" if len(steps) == 1
                 else f"{steps[0]:,}–{steps[-1]:,}"]
        cells += [fmt(aggregate(g, k), d) for k, _, d in COLUMNS]
        cells += [fmt(aggregate(g, f"return_{a}"), 1) for a in learners]
        cells.append(end_reasons(g))
        lines.append(table_row(cells))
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
    ys = np.array([[_num(v) for v in c["duration_s"]] for c in curves
                   if len(c["duration_s"]) == len(centres)])
    return (centres.tolist(), *mean_band(ys))


def eval_curve(run_dirs, metric: str = "duration_s") -> tuple | None:
    """(env steps, mean, lo, hi) over seeds of the periodic held-out evaluation (``eval_curve.csv``,
    :mod:`benchmarks.experiment.curve`) when every run has one, else None. Each seed's points are
    interpolated linearly onto the first seed's env steps (their points are the first episode
    ends past the same multiples of ``eval_every``)."""
    from benchmarks.experiment.curve import CURVE_FILE, read_curve
    curves = [read_curve(Path(d) / CURVE_FILE) for d in run_dirs]
    if not curves or any(c is None or not c.get("steps") for c in curves):
        return None
    x = np.asarray(curves[0]["steps"], dtype=float)
    ys = np.array([np.interp(x, c["steps"], c[metric]) for c in curves])
    return (x.tolist(), *mean_band(ys))


def eval_curve_line(algo: str, c) -> str:
    """The report's line on a learning curve from periodic held-out evaluation."""
    steps, mean = c[0], c[1]
    return (f"- {algo}: held-out evaluation duration {mean[0]:.1f} s at {steps[0]:,.0f} env steps → "
            f"{mean[-1]:.1f} s at {steps[-1]:,.0f} (`eval_curve.csv`, mean over seeds).")


def curve_line(algo: str, c) -> str:
    """The report's line on a learning curve: the mean training duration in the first and last
    bins of the steps where a training episode ended (none may end early in a long session)."""
    centres, mean = c[0], c[1]
    ended = [i for i, v in enumerate(mean) if np.isfinite(v)]
    if not ended:
        return ""
    pct = 100 // len(centres)
    i, j = ended[0], ended[-1]
    start = (f"in the first {pct} % of the steps" if i == 0 else f"in the {i * pct}–{(i + 1) * pct} "
             "% bin of the steps (the first in which a training episode of every seed ended)")
    end = "in the last" if j == len(centres) - 1 else f"in the {j * pct}–{(j + 1) * pct} % bin"
    return (f"- {algo}: training episode duration {mean[i]:.1f} s {start} → {mean[j]:.1f} s {end} (mean over "
            "seeds; training episodes binned by the env step at which they ended).")


SAMPLE_EFFICIENCY = ("ppo", "bc_ppo")
"""Where a task has both, the report compares how fast their training episodes' engagement grows
(the run named ``ppo`` against every run of ``--algo bc_ppo``, whatever its ``--name``)."""
BIN_STEPS = 50_000
REACH = 0.95
REACH_LEVELS = (0.90, 0.95)
REACH_BINS = (50_000, 100_000)
"""The levels (of PPO's final engagement) and bin widths at which the steps-to-reach difference is
also given: a claim that holds at one setting only is not shown."""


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


@dataclass(frozen=True)
class Claim:
    """A sentence of the notes that compares two runs' evaluation on one metric.

    ``a`` and ``b`` name an algorithm folder of the task, or ``"<task>/<folder>"`` of another,
    with ``":<file>"`` for another evaluation file of its seed folders (``eval_vs_stalker.json``);
    each seed contributes its evaluation mean of `metric`. ``kind``: ``"higher"`` (a's above b's),
    ``"lower"`` (a's below b's) or ``"same"`` (the notes say the two do not differ; `sentence`
    then names the pair: "no difference shown between <sentence>", or "<sentence> differ")."""

    a: str
    b: str
    metric: str
    sentence: str
    kind: str = "higher"
    unit: str = "s"


C = Claim
CLAIMS = {
    "cat_and_mouse-v0": (
        C("mc_control", "qlearning", "duration_s", "MC control's and Q-learning's durations", "same"),
        C("ippo", "qlearning", "duration_s", "IPPO's sessions last longer than Q-learning's"),
        C("mappo", "qlearning", "duration_s", "MAPPO's sessions last longer than Q-learning's"),
        C("mappo", "ippo", "duration_s", "MAPPO's and IPPO's durations (the centralised critic)", "same"),
        C("dqn", "qlearning", "duration_s", "DQN's sessions are shorter than Q-learning's", "lower"),
    ),
    "cat_and_mouse-v1": (
        C("qlearning", "cat_and_mouse-v0/qlearning", "duration_s",
          "Q-learning's duration with turns and without", "same"),
        C("mc_control", "cat_and_mouse-v0/mc_control", "duration_s",
          "MC control's duration with turns and without", "same"),
        C("qlearning", "cat_and_mouse-v0/qlearning", "engagement_s",
          "with turns Q-learning's cat is engaged less than without", "lower"),
    ),
    "dot_vs_predicted_cat-v0": (
        C("ppo:eval_vs_stalker.json", "playmeow_dot-v1/ppo", "duration_s",
          "against the stalking cat, the dot trained on PredictedCat lasts less than PPO trained on it",
          "lower"),
        C("ppo:eval_vs_stalker.json", "playmeow_dot-v1/ppo", "engagement_s",
          "against the stalking cat, the dot trained on PredictedCat engages it less than PPO trained on it",
          "lower"),
        C("ppo:eval_vs_stalker.json", "playmeow_dot-v1/scripted_circle", "duration_s",
          "against the stalking cat, the dot trained on PredictedCat lasts longer than the circle"),
    ),
    "playmeow_dot-v1": (
        C("mc_control", "scripted_circle", "duration_s",
          "MC control's dot keeps the cat playing longer than the circle"),
        C("qlearning", "scripted_circle", "duration_s",
          "Q-learning's dot keeps the cat playing longer than the circle"),
        C("mc_control", "scripted_random_walk", "engagement_s",
          "MC control's dot keeps the cat engaged longer than the random walk (the most engaging "
          "scripted dot)"),
        C("qlearning", "scripted_random_walk", "engagement_s",
          "Q-learning's dot keeps the cat engaged longer than the random walk"),
        C("ppo", "mc_control", "duration_s", "PPO's dot keeps the cat playing longer than MC control's"),
        C("ppo", "mc_control", "engagement_s", "PPO's dot keeps the cat engaged longer than MC control's"),
        C("ppo", "scripted_circle", "duration_s", "PPO's dot keeps the cat playing longer than the circle"),
        C("ppo_epochs5", "ppo", "duration_s", "5 epochs' and 10 epochs' durations", "same"),
        C("ppo_epochs5", "ppo", "engagement_s", "5 epochs' and 10 epochs' engaged seconds", "same"),
        C("bc", "scripted_random_walk", "engagement_s",
          "the engaged seconds of the random walk and its clone", "same"),
        C("bc", "scripted_random_walk", "duration_s", "the random walk's clone has shorter sessions than it",
          "lower"),
        C("bc_circle", "scripted_circle", "duration_s", "the circle's clone has shorter sessions than it",
          "lower"),
        C("bc_circle_dart", "scripted_circle", "duration_s",
          "the durations of the circle and the clone of its noisy (DART) demonstrations", "same"),
        C("bc_circle_dart", "bc_circle", "duration_s",
          "DART's clone lasts longer than the clone of noise-free demonstrations"),
        C("bc_ppo_scale1", "ppo", "engagement_s",
          "BC→PPO (scale 1.0, 1M steps) ends more engaged than PPO (2M steps)"),
        C("bc_ppo_scale1", "ppo", "duration_s",
          "BC→PPO (scale 1.0, 1M steps) ends with longer sessions than PPO (2M steps)"),
        C("bc_ppo", "ppo", "engagement_s", "the engaged seconds of BC→PPO (scale 0.3) and PPO", "same"),
    ),
    "toy_vs_stalker-v0": (
        C("qlearning", "scripted_random_walk", "duration_s",
          "Q-learning's toy keeps the cat playing longer than the random walk"),
        C("qlearning", "scripted_random_walk", "engagement_s",
          "Q-learning's toy keeps the cat engaged longer than the random walk"),
        C("mc_control", "scripted_random_walk", "duration_s",
          "MC control's toy keeps the cat playing longer than the random walk"),
        C("mc_control", "qlearning", "duration_s",
          "MC control's toy keeps the cat playing longer than Q-learning's"),
        C("scripted_run_away", "mc_control", "duration_s",
          "the run-away toy keeps the cat playing longer than MC control's"),
        C("ppo", "scripted_run_away", "duration_s",
          "PPO's toy keeps the cat playing longer than the run-away toy"),
        C("ppo", "scripted_run_away", "engagement_s",
          "PPO's toy keeps the cat engaged longer than the run-away toy"),
        C("ppo", "mc_control", "duration_s", "PPO's toy keeps the cat playing longer than MC control's"),
    ),
}
"""The comparisons the task notes make, which the report computes (:func:`claim_lines`)."""


@dataclass(frozen=True)
class Reach:
    """A sentence of the notes on how soon training gets somewhere: per seed, the env steps until a
    bin of `bin_steps` first has a mean training-episode `value` (``duration`` or ``engaged``
    seconds) of at least `level`; a's against b's over the seeds that reach it."""

    a: str
    b: str
    value: str
    level: float
    bin_steps: int
    sentence: str
    kind: str = "lower"
    unit: str = "env steps"


REACH_CLAIMS = {
    "playmeow_dot-v1": (
        Reach("ppo_epochs5", "ppo", "duration", 95.0, 100_000,
              "5 epochs take more env steps than 10 to training sessions of 95 s (100,000-step bins)",
              "higher"),
    ),
}
"""The notes' claims on steps to reach a level (besides the sample-efficiency section's)."""


def side_values(results: Path, data: dict, task: str, side: str, metric: str) -> list:
    """One number per seed of a :class:`Claim` side: the seed's evaluation mean of `metric`."""
    where, _, file = side.partition(":")
    other, _, folder = where.rpartition("/")
    task = other or task
    g = data.get(task, {}).get(folder)
    if g is None:
        return []
    if not file:
        return [_num(e["metrics"].get(metric, {}).get("mean")) for e in g["evals"]]
    out = []
    for seed in g["seeds"]:
        path = results / task / folder / f"seed_{seed}" / file
        if path.exists():
            out.append(_num(json.loads(path.read_text())["metrics"][metric]["mean"]))
    return out


def claim_text(c: Claim | Reach, d: stats.Diff) -> str:
    """The claim's sentence worded by its interval (:func:`benchmarks.stats.claim`)."""
    if c.kind == "same":
        text = stats.interval_text(d, c.unit)
        return f"{c.sentence} differ ({text})" if d.excludes_zero else \
            f"no difference shown between {c.sentence} ({text})"
    return stats.claim(d, c.sentence, c.unit, higher_is_better=c.kind == "higher")


def claim_lines(results: Path, data: dict, task: str) -> list:
    """The task's :data:`CLAIMS`, each with Welch's interval of the difference over seeds."""
    lines = []
    for c in CLAIMS.get(task, ()):
        a, b = (side_values(results, data, task, s, c.metric) for s in (c.a, c.b))
        a, b = [v for v in a if math.isfinite(v)], [v for v in b if math.isfinite(v)]
        if len(a) < 2 or len(b) < 2:
            continue
        d = stats.welch(a, b)
        lines.append(claim_row(claim_text(c, d), f"{c.metric}: {c.a} {d.mean_a:.3g}, {c.b} {d.mean_b:.3g} "
                               f"({d.n_a} and {d.n_b} seeds)"))
    for r in REACH_CLAIMS.get(task, ()):
        groups = data.get(task, {})
        if not (groups.get(r.a, {}).get("seeds") and groups.get(r.b, {}).get("seeds")):
            continue
        value = {"duration": duration, "engaged": engaged}[r.value]
        a, b = (first_reach(binned(results, task, x, groups[x]["seeds"], value, r.bin_steps), r.level,
                            r.bin_steps) for x in (r.a, r.b))
        d = _welch_reach(a, b)
        if d is not None:
            per = "; ".join(f"{x}: " + ", ".join(f"{v:,}" if v is not None else "not reached" for v in steps)
                            for x, steps in ((r.a, a), (r.b, b)))
            lines.append(claim_row(claim_text(r, d), f"per seed {per}"))
    if not lines:
        return []
    return ["### Claims and their intervals", "",
            "Each comparison the notes make, with the difference of the seeds' evaluation means (a − b) "
            "and its 95 % Welch interval over seeds (`benchmarks.stats.welch`). A claim is written only "
            "where the interval excludes 0; \"no difference shown\" is not a proof of equality.", "", *lines,
            ""]


def binned(results: Path, task: str, algo: str, seeds, value, bin_steps: int = BIN_STEPS) -> np.ndarray:
    """(seeds, bins) means of ``value(row)`` over the training episodes that ended in each bin of
    `bin_steps` env steps (NaN where none did)."""
    runs = []
    for seed in seeds:
        rows = read_episodes(results / task / algo / f"seed_{seed}")
        steps = np.array([float(r["steps"]) for r in rows])
        v = np.array([value(r) for r in rows])
        b = (np.maximum(steps - 1, 0) // bin_steps).astype(int)
        runs.append([v[b == k].mean() if (b == k).any() else math.nan for k in range(b.max() + 1)])
    width = max(len(r) for r in runs)
    return np.array([r + [math.nan] * (width - len(r)) for r in runs])


def engaged(row) -> float:
    """A training episode's engaged seconds (duration × engaged fraction)."""
    return float(row["duration_s"]) * float(row["engaged_fraction"])


def duration(row) -> float:
    return float(row["duration_s"])


def engaged_curves(results: Path, task: str, algo: str, seeds, bin_steps: int = BIN_STEPS) -> np.ndarray:
    """(seeds, bins) mean engaged seconds (duration x engaged fraction) of the training episodes
    that ended in each bin of `bin_steps` env steps (NaN where none did)."""
    return binned(results, task, algo, seeds, engaged, bin_steps)


def first_reach(curves: np.ndarray, level: float, bin_steps: int) -> list:
    """Per seed (row), the env steps at the end of the first bin whose mean reaches `level`, or None."""
    out = []
    for row in curves:
        hit = np.flatnonzero(row >= level)
        out.append(int((hit[0] + 1) * bin_steps) if len(hit) else None)
    return out


def sample_efficiency(results: Path, groups: dict, task: str) -> dict | None:
    """PPO's final engaged seconds (the mean of its seeds' last bin) and, per algorithm and seed,
    the env steps until a bin's mean first reaches :data:`REACH` of it; ``welch``: per algorithm,
    the Welch interval of its mean steps minus PPO's (over the seeds that reach it);
    ``sensitivity``: the same difference at each level of :data:`REACH_LEVELS` and bin width of
    :data:`REACH_BINS`."""
    base, other = SAMPLE_EFFICIENCY
    algos = [base] + sorted(a for a, g in groups.items() if g.get("seeds")
                            and g["evals"][0].get("algo") == other)
    if not groups.get(base, {}).get("seeds") or len(algos) < 2:
        return None

    def reach_at(level_of_final: float, bin_steps: int):
        curves = {a: engaged_curves(results, task, a, groups[a]["seeds"], bin_steps) for a in algos}
        final = float(np.nanmean([c[~np.isnan(c)][-1] for c in curves[base]]))
        reach = {a: first_reach(c, level_of_final * final, bin_steps) for a, c in curves.items()}
        return curves, final, reach

    curves, final, reach = reach_at(REACH, BIN_STEPS)
    welch_of = {a: _welch_reach(reach[a], reach[base]) for a in algos[1:]}
    sensitivity = []
    for level in REACH_LEVELS:
        for bin_steps in REACH_BINS:
            r = reach if (level, bin_steps) == (REACH, BIN_STEPS) else reach_at(level, bin_steps)[2]
            sensitivity.append({"level": level, "bin_steps": bin_steps,
                                "welch": {a: _welch_reach(r[a], r[base]) for a in algos[1:]}})
    return {"final": final, "curves": curves, "reach": reach, "welch": welch_of, "sensitivity": sensitivity,
            "earliest_full": earliest_full_episode(groups[base])}


def _welch_reach(a: list, b: list):
    """Welch's interval of mean steps to reach, over the seeds that reach it (None with fewer than two)."""
    x, y = [v for v in a if v is not None], [v for v in b if v is not None]
    return stats.welch(x, y) if len(x) >= 2 and len(y) >= 2 else None


def earliest_full_episode(group) -> int | None:
    """The env steps before which no full-length training episode can end on a batched learner:
    ``num_envs × max_cycles`` (every world starts at step 0); None for a one-world learner."""
    for cfg in group["configs"]:
        run = cfg.get("run", {})
        n = run.get("algo_config", {}).get("num_envs")
        cycles = run.get("task", {}).get("env_config", {}).get("max_cycles")
        if n and cycles:
            return int(n) * int(cycles)
    return None


def sample_efficiency_lines(se: dict, groups: dict) -> list:
    base = SAMPLE_EFFICIENCY[0]
    lines = [f"### Sample efficiency: {', '.join(a for a in se['reach'] if a != base)} against {base}", "",
             "Training episodes' engaged seconds (duration × engaged fraction), binned by "
             f"{BIN_STEPS:,} env steps; {base}'s final level is the mean of its seeds' last bin, "
             f"{se['final']:.1f} s. Env steps until a bin first reaches {100 * REACH:.0f} % of it "
             f"({REACH * se['final']:.1f} s), per seed:", "",
             *table_head(["algorithm", "budget (env steps)", "steps to reach, per seed",
                      "mean of the seeds that reach it"])]
    for a in se["reach"]:
        r = se["reach"][a]
        got = [v for v in r if v is not None]
        budget = max(e["train_steps"] for e in groups[a]["evals"])
        per = ", ".join(f"{v:,}" if v is not None else "not reached" for v in r)
        mean = f"{np.mean(got):,.0f} ({len(got)} of {len(r)})" if got else "–"
        lines.append(table_row([a, f"{budget:,}", per, mean]))
    lines.append("")
    for a, d in se.get("welch", {}).items():
        if d is not None:
            sentence = (f"{a} reaches it in fewer env steps than {base} (Welch over the {d.n_a} and {d.n_b} "
                        "seeds that reach it)")
            lines.append(claim_row(stats.claim(d, sentence, "env steps", higher_is_better=False)))
    if se.get("sensitivity"):
        algos = list(se["welch"])
        lines += ["", f"The same difference (steps to reach, minus {base}'s; Welch over seeds, 95 % "
                  "interval) at other levels and bin widths; a difference whose interval excludes 0 at some "
                  "settings only is not shown:", "",
                  *table_head(["level", "bin (env steps)", *algos])]
        for setting in se["sensitivity"]:
            cells = []
            for a in algos:
                d = setting["welch"][a]
                cells.append("–" if d is None else f"{d.diff:+,.0f} [{d.lo:,.0f}, {d.hi:,.0f}], p = {d.p:.2f}"
                             + (" (excludes 0)" if d.excludes_zero else ""))
            lines.append(table_row([f"{100 * setting['level']:.0f} %", f"{setting['bin_steps']:,}", *cells]))
    if se.get("earliest_full"):
        lines += ["", f"With {se['earliest_full']:,} env steps before the first full-length training episode "
                  "can end (the worlds × the time limit in steps), the bins before it hold only episodes "
                  "that ended early, which makes fast starters look slow; a run's `eval_curve.csv` (periodic "
                  "held-out evaluation), where there is one, has no such bias."]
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
             "(`<task>/<algorithm>/seed_<n>/`: config.json, episodes.csv, eval.json, curves.png, "
             "checkpoints). Each cell is the mean over seeds of the runs' final evaluation means "
             "(held-out env seeds, greedy policies) ± the half-width of a 95 % Student-t interval over "
             "seeds. Metric definitions: `catmouse/core/metrics.py`.", "",
             "## How they were produced", "", "```bash"]
    lines += commands(data) + [report_cmd, "```", "",
              "The commands are as each run recorded them. The runner writes into `results/` only with "
              "`--out results --reference` (before that became so, `results/` was its default "
              "folder); without them the same command writes into `runs/`.", ""]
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
        lines += claim_lines(results, data, task)
        se = (efficiency or {}).get(task)
        if se is not None:
            lines += [line.replace("(sample_efficiency.png)", f"({task}/sample_efficiency.png)")
                      for line in sample_efficiency_lines(se, groups)]
        for algo, g in groups.items():
            dirs = [results / task / algo / f"seed_{n}" for n in g["seeds"]]
            ev_curve = eval_curve(dirs) if dirs else None
            line = eval_curve_line(algo, ev_curve) if ev_curve else curve_line(algo, curve(g))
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
        lines += table_head(["measurement", "env steps/s"])
        rows = s["steps_per_second"]
        for k, v in (rows.items() if isinstance(rows, dict) else rows):
            lines.append(table_row([k, f"{v:,.0f}"]))
        lines.append("")
    lines += batched_sections(results)
    lines += predictor_section(results)
    lines += population_predictor_section(results)
    lines += suite_sections(results)
    return "\n".join(lines)


def predictor_section(results: Path) -> list:
    """The cat-motion predictor against the two guesses, from ``predictor/metrics.json``."""
    path = results / "predictor" / "metrics.json"
    if not path.exists():
        return []
    m = json.loads(path.read_text())
    e = m["holdout_error_m"]
    lines = ["## Cat-motion predictor", "", f"`{' '.join(m['command'])}`: {m['sessions']} sessions, "
             f"{len(m['holdout_sessions'])} held out; the error (m) of the cat's position "
             f"{m['horizon_s']:g} s ahead, the mean over held-out sessions ± the half-width of its 95 % "
             f"interval across them (the model of fold {m['best_fold']}, the best on its "
             "validation sessions).", "",
             *error_table(e)]
    v = e["predictor_over_folds"]
    lines += ["", f"Over the {len(m['folds'])} folds' models the predictor's error is {v['mean']:.3f} m "
              f"[{v['ci95'][0]:.3f}, {v['ci95'][1]:.3f}].", "", "![predictor](predictor/predictor.png)", ""]
    notes = results / "predictor" / "NOTES.md"
    if notes.exists():
        lines += [notes.read_text().strip(), ""]
    return lines


def error_table(errors: dict) -> list:
    """The predictor's and the two guesses' held-out error: mean ± the half-width of its interval."""
    lines = table_head(["predictor", "error (m)"])
    for name in ("predictor", "constant_velocity", "last_position"):
        v = errors[name]
        half = (v["ci95"][1] - v["ci95"][0]) / 2
        lines.append(table_row([name.replace("_", " "), f"{v['mean']:.3f} ± {half:.3f}"]))
    return lines


PREDICTOR_V1 = "predictor_v1"
"""The predictor trained on the population's train cats, scored on its held-out cats (issue 24); the report
reads the newest ``predictor_v<N>`` there is (:func:`newest_predictor`)."""


def newest_predictor(results: Path) -> str:
    """The name of the ``predictor_v<N>`` folder of `results` with a ``metrics.json`` and the largest N
    (:data:`PREDICTOR_V1` where there is none)."""
    found = [(int(p.parent.name.removeprefix("predictor_v")), p.parent.name)
             for p in results.glob("predictor_v*/metrics.json")
             if p.parent.name.removeprefix("predictor_v").isdigit()]
    return max(found)[1] if found else PREDICTOR_V1


PAIRED_GROUPS = ("overall", "still", "moving")
"""The session groups of the paired table the report gives (the per-cat rows are in its NOTES.md)."""


def paired_diff(entry: dict) -> stats.Diff | None:
    """A paired-table entry of ``predictor_v1/metrics.json`` (predictor minus guess) as a
    :class:`benchmarks.stats.Diff`; None where it has no interval (too few sessions)."""
    if "ci95" not in entry:
        return None
    lo, hi = entry["ci95"]
    return stats.Diff(entry["predictor_m"], entry["guess_m"], entry["diff_m"], lo, hi, entry["p"], 0.95,
                      entry["method"], entry["n"], entry["n"])


def population_predictor_section(results: Path) -> list:
    """The predictor on the population's held-out cats, from the newest ``predictor_v<N>/metrics.json``
    (:func:`newest_predictor`): its error and the guesses', and the paired differences with their
    intervals, worded by :func:`benchmarks.stats.claim` (lower error is better)."""
    folder = newest_predictor(results)
    path = results / folder / "metrics.json"
    if not path.exists():
        return []
    m = json.loads(path.read_text())
    p = m["provenance"]
    dirty = " (dirty tree)" if p.get("git_dirty") else ""
    lines = ["## Cat-motion predictor on the population's held-out cats", "",
             f"`{' '.join(m['command'])}` at commit `{p['git_commit']}`{dirty}: {m['sessions']} sessions "
             f"({len(m['train_sessions'])} to train on, {len(m['holdout_sessions'])} held out) with the toys "
             f"{', '.join(m['toys'])}; trained on the cats {', '.join(m['cats']['train'])}, scored on the "
             f"held-out cats {', '.join(m['cats']['holdout'])}. The error (m) of the cat's position "
             f"{m['horizon_s']:g} s ahead, the mean over held-out sessions ± the half-width of its 95 % "
             f"interval across them (the model of fold {m['best_fold']}, the best on its validation "
             "sessions):", "", *error_table(m["holdout_error_m"]), "",
             "Per held-out session, the predictor's mean error minus the guess's, averaged over the "
             "sessions, with its 95 % paired bootstrap interval (below 0: the predictor's error is the "
             f"smaller); the per-cat rows are in `{folder}/NOTES.md`:", "",
             *table_head(["sessions", "n", "predictor − last position (m) [95 %]",
                          "predictor − constant velocity (m) [95 %]"])]
    paired = m["paired"]
    for group in PAIRED_GROUPS:
        cells = [group, paired["last_position"][group]["n"]]
        for guess in ("last_position", "constant_velocity"):
            d = paired_diff(paired[guess][group])
            cells.append("–" if d is None else f"{d.diff:+.3f} [{d.lo:+.3f}, {d.hi:+.3f}]")
        lines.append(table_row(cells))
    lines.append("")
    for group in PAIRED_GROUPS:
        for guess in ("last_position", "constant_velocity"):
            d = paired_diff(paired[guess][group])
            if d is not None:
                name = f"the {guess.replace('_', '-')} guess"
                lines.append(claim_row(f"{group}: " + stats.claim(
                    d, f"the predictor beats {name}", "m", higher_is_better=False,
                    opposite=f"{name} beats the predictor")))
    return lines + ["", f"![predictor on the population]({folder}/predictor.png)", ""]


def _fixed(x, digits: int = 1) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _score(n: dict) -> str:
    """A suite's normalised score and its interval: ``0.36 [0.27, 0.44]``."""
    return f"{_fixed(n['score'], 2)} [{_fixed(n['lo'], 2)}, {_fixed(n['hi'], 2)}]"


def _engaged(m: dict) -> str:
    """A suite's engaged seconds per day and their interval: ``18.8 [15.5, 22.0]``."""
    lo, hi = m["engaged_ci95"]
    return f"{_fixed(m['engaged_s'])} [{_fixed(lo)}, {_fixed(hi)}]"


def suite_sections(results: Path) -> list:
    """The suite of each task (``suite/<task>/suite.json``, :mod:`benchmarks.suite`): per policy,
    its normalised score on the train cats, and its engaged seconds per day and normalised score
    on the held-out cats, each with its interval; the full table is the folder's ``suite.md``."""
    lines = []
    for path in sorted((results / "suite").glob("*/suite.json")):
        s = json.loads(path.read_text())
        dirty = " (dirty tree)" if s.get("git_dirty") else ""
        cut = f", sessions cut to {s['max_cycles']} steps" if s.get("max_cycles") else ""
        again = (f" (its summaries rewritten by `{s['summary']['command']}` at commit "
                 f"`{s['summary']['git_commit']}`)" if s.get("summary") else "")
        days = s["days"]
        lines += [f"## The suite on `{s['task']}`", "",
                  f"`{s['command']}` at commit `{s['git_commit']}`{dirty}{again}: {days['train']} days "
                  "with the "
                  f"train cats and {days['heldout']} with the held-out cats, {s['sessions']} sessions a "
                  f"day{cut}. Engaged: seconds the cat was engaged per day [95 % t interval over days]. "
                  f"Normalised: (policy − floor) / (ceiling − floor) of the means, floor `{s['floor']}`, "
                  f"ceiling `{s['ceiling']}` [95 % paired bootstrap interval over days]. The full table "
                  f"(seconds played, latency, path efficiency, tiredness): "
                  f"`{path.parent.relative_to(results).as_posix()}/suite.md`.", "",
                  *table_head(["policy", "train: normalised", "held-out: engaged s/day",
                               "held-out: normalised"])]
        for r in s["rows"]:
            lines.append(table_row([f"`{r['name']}`", _score(r["train_normalised"]), _engaged(r["heldout"]),
                                    _score(r["heldout_normalised"])]))
        lines.append("")
        if s.get("algorithms"):
            lines += ["By algorithm: the mean of its seeds' normalised scores [95 % t interval over seeds] "
                      "and the generalisation gap (train − held-out, seed by seed).", "",
                      *table_head(["algorithm", "seeds", "train: normalised", "held-out: normalised",
                                   "gap"])]
            for a in s["algorithms"]:
                lines.append(table_row([f"`{a['name']}`", str(len(a["runs"])),
                                        *(_score({"score": a[k]["mean"], "lo": a[k]["lo"], "hi": a[k]["hi"]})
                                          for k in ("train", "heldout", "gap"))]))
            lines += ["", *(f"- {c['claim']}." for c in s.get("comparisons") or [])]
            h = s.get("headroom")
            if h:
                lines.append(f"- Headroom: the best algorithm on the held-out cats, `{h['best']}`, scores "
                             f"{_fixed(h['score'], 2)} ({'below' if h['headroom'] else 'not below'} "
                             f"{h['threshold']}).")
            lines.append("")
    return lines


def batched_sections(results: Path) -> list:
    """The batched env's speed, the deep-RL training speed and the parity of the batch with the
    single env, from ``speed/batch.json``, ``speed/train.json`` and ``speed/parity.json``."""
    lines = []
    path = results / "speed" / "batch.json"
    if path.exists():
        b = json.loads(path.read_text())
        lines += ["## Batched env speed", "", f"`{b['command']}`", "",
                  *table_head(["task", "single env (steps/s)", "N", "batched (env steps/s)", "× single",
                           "µs per env step: pymunk + rest", "target"])]
        for task, e in b["tasks"].items():
            for n, r in e["batched"].items():
                t = e.get("target")
                target = "" if t is None or str(t["num_envs"]) != n else \
                    f"≥ {t['steps_per_second']:,}: {'met' if t['met'] else 'not met'}"
                split = f"{r['physics_us']:.2f} + {r['rest_us']:.2f}" if "physics_us" in r else ""
                lines.append(table_row([task, f"{e['single_env']:,.0f}", n, f"{r['steps_per_second']:,.0f}",
                                  f"{r['times_single']:.1f}", split, target]))
        lines.append("")
    path = results / "speed" / "train.json"
    if path.exists():
        t = json.loads(path.read_text())
        lines += ["## Deep-RL training speed", "", f"`{t['command']}` (task {t['task']})", "",
                  *table_head(["learner", "frames/s"])]
        lines += [table_row([k, f"{v:,.0f}"]) for k, v in t["frames_per_second"].items()]
        lines.append("")
        if "fast_config" in t:
            fast = ", ".join(f"{k}={v}" for k, v in t["fast_config"].items())
            lines += [f"ppo_batched_fast: the default config with {fast}.", ""]
        c = t.get("default_config_ceiling")
        if c:
            lines += [f"The default config's ceiling here: {c['ceiling']:,.0f} frames/s, its "
                      f"optimisation alone ({c['optimisation_alone']:,.0f} frames/s, plain torch) and the "
                      f"batched env alone ({c['env_alone']:,.0f}) in sequence; ppo_batched reaches "
                      f"{c['ppo_batched_of_ceiling']:.0%} of it.", ""]
    path = results / "speed" / "parity.json"
    if path.exists():
        q = json.loads(path.read_text())
        lines += ["## The batched env against the single env", "", f"`{q['command']}`: the "
                  f"scripted cat against the {q['toy']} toy, {q['episodes']} episodes on each env", "",
                  *table_head(["task", "figure", "single env", "batched", "intervals overlap"])]
        for task, e in q["tasks"].items():
            for key, v in e.items():
                if isinstance(v, dict):
                    (m1, c1), (m2, c2) = v["single"], v["batched"]
                    lines.append(table_row([task, key, f"{m1:.3f} ± {c1:.3f}", f"{m2:.3f} ± {c2:.3f}",
                                      "yes" if v["intervals_overlap"] else "no"]))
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
                    "--results instead of writing the report: tables, curves, configs, evals, "
                    "episode replays")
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
        check_output(out, args.reference,
                     "--out" if args.out else f"--out (default for --results {args.results})",
                     folder=False)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    data = collect(results)
    if not data:
        print(f"error: no runs under {results} (expected <task>/<algo>/seed_<n>/config.json)",
              file=sys.stderr)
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
                    ev_curve = eval_curve(results / task / a / f"seed_{n}" for n in g["seeds"])
                    fig[a] = {"duration": (d["mean"], *d["ci95"]), "curve": ev_curve or curve(g),
                              "source": "held-out evaluation" if ev_curve else "training episodes",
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
