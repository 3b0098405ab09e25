"""How the benchmarks summarise episodes: evaluations, learning curves, and seeds.

The per-episode metrics themselves (duration, returns, catch rate, catches, bumps,
prohibited-zone events, engaged fraction, engagement, response latency, path efficiency) are
defined in one place, :mod:`catmouse.core.metrics`, and measured by its recorder
(:class:`catmouse.core.metrics.RecordEpisodeStatistics`), which the runner wraps around every
stepper, in training (``episodes.csv``) and in evaluation (``eval.json``).

Evaluation (``eval.json``)
--------------------------
The final policy (greedy for the tabular learners) plays ``eval_episodes`` episodes on held-out
env seeds (``benchmarks.tasks.eval_env_seeds``: disjoint from every training seed). Each metric
above is summarised over those episodes as ``{"mean", "ci95": [lo, hi], "n"}``: the mean and a
95 % Student-t interval of the mean (``mean ± t(0.975, n−1) · sd / √n``) over the episodes with a
finite value (NaN latencies and efficiencies are left out; ``n`` counts the rest). ``end_reasons``
counts how the episodes ended.

Learning curve
--------------
``eval_curve.csv`` (:mod:`benchmarks.experiment.curve`) is the learning curve: the policy of the
moment, evaluated every ``--eval-every`` env steps on held-out env seeds of its own, every metric
above averaged over those episodes. The report and its figure use it where every seed of a run
has one. ``episodes.csv`` holds every metric of a training episode against the ``episode``
number and the cumulative env ``steps`` at its end; ``eval.json`` adds ``learning_curve``: the
means of ``duration_s`` and ``return_<agent>`` over training episodes in 20 equal bins of env
steps, so curves of several seeds line up. Training episodes are a biased curve: a bin holds the
episodes that *ended* in it, so on N batched worlds no full-length episode ends before
N × ``max_cycles`` steps and the early bins hold only the episodes that ended early.

Comparisons (``benchmarks.stats``)
----------------------------------
A comparison of two algorithms takes one number per seed (its evaluation mean) and gives Welch's
95 % interval of the difference of the means; a claim that one beats the other is written only
where that interval excludes 0 (:func:`benchmarks.stats.claim`).

Across seeds (``python -m benchmarks.report``)
----------------------------------------------
Each run contributes one number per metric: its evaluation mean. The report gives the mean of
those over seeds with a 95 % Student-t interval over seeds (``n`` = number of seeds).
"""

from __future__ import annotations

import math

import numpy as np

from benchmarks import stats
from catmouse.core.metrics import BEHAVIOUR_METRICS, EPISODE_METRICS

CURVE_BINS = 20

EVAL_METRICS = EPISODE_METRICS + BEHAVIOUR_METRICS
"""The per-episode metrics an evaluation summarises (with ``return_<agent>`` and ``avg_reward_<agent>``)."""


def mean_ci(values, confidence: float = 0.95) -> dict:
    """``{"mean", "ci95": [lo, hi], "n"}`` of the finite `values`: a Student-t interval of the
    mean (:func:`benchmarks.stats.mean_ci`). An interval needs two values: with fewer its bounds
    are NaN."""
    iv = stats.mean_ci(values, confidence)
    return {"mean": iv.mean, "ci95": [iv.lo, iv.hi], "n": iv.n}


def mean_band(rows) -> tuple:
    """``(mean, lo, hi)`` lists, one entry per column of `rows` (seeds x bins): :func:`mean_ci`
    over the seeds, the bounds falling back to the mean where the interval is undefined."""
    stats = [mean_ci(list(col)) for col in np.asarray(rows, dtype=float).T]
    m = [s["mean"] for s in stats]
    lo = [s["ci95"][0] if math.isfinite(s["ci95"][0]) else s["mean"] for s in stats]
    hi = [s["ci95"][1] if math.isfinite(s["ci95"][1]) else s["mean"] for s in stats]
    return m, lo, hi


def summarize_episodes(rows: list, agents) -> dict:
    """Per-metric ``mean_ci`` over evaluation episodes, plus ``end_reasons`` counts."""
    keys = list(EVAL_METRICS) + [f"{p}_{a}" for a in agents for p in ("return", "avg_reward")]
    out = {k: mean_ci([r[k] for r in rows]) for k in keys}
    reasons = {}
    for r in rows:
        reasons[r["end_reason"]] = reasons.get(r["end_reason"], 0) + 1
    out["end_reasons"] = reasons
    return out


def learning_curve(steps, columns: dict, total_steps: int, bins: int = CURVE_BINS) -> dict:
    """Means of each column over training episodes in `bins` equal bins of env steps (by the
    episode's end step); a bin with no episode ends is NaN."""
    steps = np.asarray(steps, dtype=float)
    top = max(float(total_steps), float(steps.max()) if steps.size else 1.0)
    edges = np.linspace(0.0, top, bins + 1)
    idx = np.clip(np.searchsorted(edges, steps, side="left") - 1, 0, bins - 1)
    out = {"step_bin_edges": edges.tolist()}
    for name, col in columns.items():
        col = np.asarray(col, dtype=float)
        out[name] = [float(col[idx == b].mean()) if np.any(idx == b) else math.nan for b in range(bins)]
    return out
