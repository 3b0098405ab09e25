"""A results tree read and summarised, for the report (:mod:`benchmarks.report`) and the browser
(:mod:`benchmarks.browse`): :func:`collect` gathers the finished runs per task and algorithm folder,
:func:`aggregate` gives a metric's mean over seeds with its 95 % interval, :func:`fmt` writes it as
a table cell; :data:`COLUMNS` are the table's metrics."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

from benchmarks.metrics import mean_ci

COLUMNS = (
    ("duration_s", "duration (s)", 1),
    ("engaged_fraction", "engaged fraction", 3),
    ("engagement_s", "engaged (s)", 1),
    ("caught", "catch rate", 2),
    ("catches", "catches", 1),
    ("bumps", "bumps", 2),
    ("prohibited", "prohibited", 2),
    ("response_latency_s", "response latency (s)", 2),
    ("path_efficiency", "engagements per m", 2),
)


def _num(v):
    return math.nan if v is None else float(v)


ORDER = ("qlearning", "mc_control")
"""Rows come in this order, then the rest alphabetically (scripted baselines last)."""


def _order(algo: str):
    return (ORDER.index(algo) if algo in ORDER else len(ORDER) + algo.startswith("scripted"), algo)


def _read_json(path: Path) -> dict:
    """A JSON object from ``path``, or a ValueError naming the file and what is wrong."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: cannot be read as JSON: {e}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: not a JSON object")
    return doc


def collect(results: Path) -> dict:
    """task -> algo folder -> {"seeds": [...], "evals": [...], "configs": [...], "unfinished": [...],
    "damaged": [(seed, why), ...]}. A run whose config.json or eval.json cannot be read is left out
    of the figures, listed under "damaged" and warned about (a damaged file never stops the report)."""
    out = {}
    for cfg_path in sorted(results.glob("*/*/seed_*/config.json")):
        run_dir = cfg_path.parent
        task, algo = run_dir.parent.parent.name, run_dir.parent.name
        try:
            seed = int(run_dir.name.split("_", 1)[1])
        except ValueError:
            continue
        g = out.setdefault(task, {}).setdefault(
            algo, {"seeds": [], "evals": [], "configs": [], "unfinished": [], "damaged": []})
        ev_path = run_dir / "eval.json"
        try:
            cfg = _read_json(cfg_path)
            ev = _read_json(ev_path) if ev_path.exists() else None
        except ValueError as e:
            warnings.warn(str(e), stacklevel=2)
            g["damaged"].append((seed, str(e)))
            continue
        if ev is None:
            g["unfinished"].append(seed)
            continue
        g["seeds"].append(seed)
        g["evals"].append(ev)
        g["configs"].append(cfg)
    return {t: {a: groups[a] for a in sorted(groups, key=_order)} for t, groups in sorted(out.items())}


def aggregate(group: dict, metric: str) -> dict:
    """mean_ci over seeds of the per-seed evaluation means of `metric`."""
    return mean_ci([_num(e["metrics"][metric]["mean"]) for e in group["evals"] if metric in e["metrics"]])


def fmt(agg: dict, digits: int) -> str:
    m, (lo, hi) = agg["mean"], agg["ci95"]
    if not math.isfinite(m):
        return "–"
    if not math.isfinite(lo):
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} ± {(hi - lo) / 2:.{digits}f}"


def learners_of(group) -> list:
    return list(group["configs"][0]["run"]["task"]["learners"]) if group["configs"] else []
