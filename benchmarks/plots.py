"""Plots: a run's ``curves.png`` (Game of Cat and Mouse's Figures 2 and 3) and the report's
comparison figure. matplotlib is imported lazily, with the Agg backend (no window)."""

from __future__ import annotations

import numpy as np

from benchmarks.io import write_figure_atomic


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def moving_average(y, window: int):
    y = np.asarray(y, dtype=float)
    if y.size == 0 or window <= 1:
        return y
    window = min(window, y.size)
    c = np.cumsum(np.insert(y, 0, 0.0))
    out = (c[window:] - c[:-window]) / window
    head = c[1:window] / np.arange(1, window)  # running mean before the window is full
    return np.concatenate([head, out])


def curves(path, columns: dict, learners, title: str, max_duration_s: float):
    """Figure 2 (episode duration against episodes) and Figure 3 (average reward per step against
    episodes, each agent) of one training run; thin lines are episodes, thick a moving average over
    2 % of the episodes, dashed the average over all episodes so far."""
    plt = _plt()
    ep = np.asarray(columns["episode"], dtype=float)
    n = ep.size
    w = max(1, n // 50)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    ax = axes[0]
    dur = np.asarray(columns["duration_s"], dtype=float)
    ax.plot(ep, dur, lw=0.3, alpha=0.35, color="C0")
    ax.plot(ep, moving_average(dur, w), lw=1.8, color="C0", label=f"moving average ({w} episodes)")
    # the time limit only when the episodes come near it: a line at 100 s would squash 5-20 s curves
    if dur.size and dur.max() >= 0.5 * max_duration_s:
        ax.axhline(max_duration_s, color="grey", ls=":", lw=1, label="time limit")
    else:
        ax.plot([], [], " ", label=f"time limit {max_duration_s:g} s (off the scale)")
    ax.set_ylim(bottom=0)
    ax.set_xlabel("episode")
    ax.set_ylabel("episode duration (s)")
    ax.set_title("Figure 2: duration of episodes")
    ax.legend(fontsize=8)
    ax = axes[1]
    length = np.maximum(np.asarray(columns["length"], dtype=float), 1.0)
    for j, a in enumerate(columns["agents"]):
        avg = np.asarray(columns[f"return_{a}"], dtype=float) / length
        c = f"C{j + 1}"
        tag = a + ("" if a in learners else " (scripted)")
        ax.plot(ep, avg, lw=0.3, alpha=0.25, color=c)
        ax.plot(ep, moving_average(avg, w), lw=1.8, color=c, label=f"{tag}: moving average")
        ax.plot(ep, np.cumsum(avg) / np.arange(1, n + 1), lw=1.2, ls="--", color=c,
                label=f"{tag}: running mean")
    ax.set_xlabel("episode")
    ax.set_ylabel("average reward per step")
    ax.set_title("Figure 3: average reward")
    ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    write_figure_atomic(path, fig, dpi=110)
    plt.close(fig)


def comparison(path, tasks: dict):
    """One row per task: final evaluation (duration, mean ± 95 % CI over seeds, per algorithm) and
    the mean learning curve of the episode duration against env steps. A duration is never
    negative, so the intervals are drawn clipped at 0 (a t-interval over 2 seeds easily reaches
    below it).

    `tasks`: task -> {run name: {"duration": (mean, lo, hi), "curve": (steps, mean, lo, hi),
    "source": "held-out evaluation" (``eval_curve.csv``) or "training episodes" (the default),
    "static": why it does not learn from env steps, or None}}: a static run's curve is drawn as
    its mean level. Colours come from a 20-colour cycle, the same for a run's bar and curve. A
    curve's legend entry says its source when the task's curves do not all share one.
    """
    plt = _plt()
    names = list(tasks)
    fig, axes = plt.subplots(len(names), 2, figsize=(13, 3.6 * len(names)), squeeze=False)
    colour = plt.get_cmap("tab20")
    for r, task in enumerate(names):
        algos = tasks[task]
        ax = axes[r][0]
        xs = np.arange(len(algos))
        for i, (algo, d) in enumerate(algos.items()):
            m, lo, hi = d["duration"]
            err = [[m - max(lo, 0.0) if np.isfinite(lo) else 0], [hi - m if np.isfinite(hi) else 0]]
            ax.bar(i, m, color=colour(i % 20), yerr=err, capsize=5)
        ax.set_xticks(xs, list(algos), rotation=40, ha="right", fontsize=8)
        ax.set_ylabel("evaluation episode duration (s)")
        ax.set_ylim(bottom=0)
        ax.set_title(f"{task}: evaluation (mean, 95 % CI over seeds)", fontsize=10)
        ax = axes[r][1]
        top = max((max(d["curve"][0]) for d in algos.values() if len(d["curve"][0])), default=1.0)
        sources = {d.get("source", "training episodes") for d in algos.values() if not d.get("static")}
        for i, (algo, d) in enumerate(algos.items()):
            steps, m, lo, hi = (np.asarray(v, dtype=float) for v in d["curve"])
            if d.get("static"):  # nothing learns from env steps: its mean level
                ax.hlines(np.nanmean(m), 0, top, color=colour(i % 20), ls="--", lw=1.2,
                          label=f"{algo} ({d['static']})")
                continue
            source = d.get("source", "training episodes")
            ax.plot(steps, m, color=colour(i % 20), label=algo if len(sources) < 2 else f"{algo} ({source})",
                    marker="o" if source == "held-out evaluation" else None, ms=3)
            ax.fill_between(steps, np.maximum(lo, 0.0), hi, color=colour(i % 20), alpha=0.2)
        ax.set_xlabel("env steps")
        if sources == {"held-out evaluation"}:
            ax.set_ylabel("held-out evaluation duration (s)")
        elif sources == {"held-out evaluation", "training episodes"}:
            ax.set_ylabel("episode duration (s)")
        else:
            ax.set_ylabel("training episode duration (s)")
        ax.set_ylim(bottom=0)
        ax.set_title(f"{task}: learning curve (mean, 95 % CI over seeds)", fontsize=10)
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))  # beside the curves, not on them
    fig.tight_layout()
    write_figure_atomic(path, fig, dpi=100)
    plt.close(fig)


def sample_efficiency(path, task: str, se: dict, bin_steps: int, reach: float):
    """Mean engaged seconds of the training episodes against env steps (95 % CI over seeds) of
    each algorithm of ``se["curves"]``, with the level to reach."""
    from benchmarks.metrics import mean_band
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    for i, (algo, c) in enumerate(se["curves"].items()):
        x = (np.arange(c.shape[1]) + 0.5) * bin_steps
        m, lo, hi = mean_band(c)
        ax.plot(x, m, color=f"C{i}", label=f"{algo} ({c.shape[0]} seeds)")
        ax.fill_between(x, lo, hi, color=f"C{i}", alpha=0.2)
    ax.axhline(reach * se["final"], color="grey", ls="--", lw=1,
               label=f"{100 * reach:.0f} % of ppo's final level")
    ax.set_xlabel("env steps")
    ax.set_ylabel("engaged seconds per training episode")
    ax.set_ylim(bottom=0)
    ax.set_title(f"{task}: sample efficiency (mean, 95 % CI over seeds)", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    write_figure_atomic(path, fig, dpi=100)
    plt.close(fig)
