"""Cat and Mouse with both agents learning: cross-play and exploitability (issue 24).

Cross-play (``python -m benchmarks.crossplay --task cat_and_mouse-v0 --algos qlearning mc_control
ippo mappo dqn --out results/cat_and_mouse-v0/crossplay --reference``): for each algorithm, every
seed's toy plays every seed's cat (5 × 5 pairs) on the same held-out env seeds: the first
``--episodes`` K evaluation seeds of every run seed (``benchmarks.tasks.eval_env_seeds``), so 5K
episodes per pair. A pair plays the toy's final policy (``load_policy`` of its run) for
``mouse_0`` and the cat's for ``cat_0``, each loaded on its own and reset with the episode's seed;
a seed's own pair (the diagonal) is its run's policy itself, so its block of its own seeds is that
run's evaluation, episode for episode (the tool checks it against ``eval.json`` and records
the result). Reported per pair: episode duration, catch rate and both returns; per algorithm:
the diagonal's mean against the off-diagonal's (one number per pair) and the Welch interval of
their difference (:func:`benchmarks.stats.welch`). Written atomically: ``crossplay.json``,
``crossplay.md`` and the per-episode figures ``crossplay_episodes.npz``.

Across algorithms (``... --algo-table --episodes 2``): each algorithm's toys against each
algorithm's cats, toy seed s against cat seed s, on the same held-out episodes; per cell the mean
over the seed pairs and its t interval (``algorithms.json``, ``algorithms.md``).

Exploitability (``... --exploit --cat-seeds 0 1 2 --steps 200000 [--resume]``): for each
algorithm and cat seed j, a fresh PPO toy (the runner's ``ppo``, run seed j) trains against cat j
frozen (its final policy as a scripted cat: :class:`FrozenAgent` through
:mod:`catmouse.behaviours.external`), in run folders ``OUT/exploit/frozen_<algo>_cat/ppo/seed_<j>``
(checkpointed; ``--resume`` continues them; the checkpoints are removed once a run is done). Its
evaluation uses run seed j's held-out env seeds, the very episodes of run j's own ``eval.json``,
so the gain (the exploiter's duration and toy return minus those of the toy the cat was trained
with) is paired episode by episode (:func:`benchmarks.stats.bootstrap_diff`, paired). The
control: the trained toy against its cat frozen and scripted (the same cat, driven through the
scripted path: its random tie-breaks or samples come from another generator). Written:
``exploit.json`` and ``exploit.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks import stats
from benchmarks.evaluate import clean, differences, play, run_entry
from benchmarks.io import check_output, write_json_atomic, write_npz_atomic, write_text_atomic
from benchmarks.registry import get_algorithm
from benchmarks.tasks import Task, eval_env_seeds, get_task

__all__ = ["PairPolicy", "FrozenAgent", "load_run", "crossplay", "algorithm_table", "frozen_cat_task",
           "exploit_run", "recorded_task", "main"]

METRICS = ("duration_s", "caught", "return_mouse_0", "return_cat_0")
"""Per-episode figures kept for every pair (``caught`` averages to the catch rate)."""
TOY, CAT = "mouse_0", "cat_0"
ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- loading runs
def load_run(run_dir) -> tuple:
    """``(policy, run)``: a run folder's evaluation policy (its algorithm's ``load_policy``) and
    its ``config.json`` run entry."""
    run = run_entry(run_dir)
    task = get_task(run["task"]["name"])
    return get_algorithm(run["algo"]).load_policy(run_dir, task), run


class PairPolicy:
    """The toy of one run against the cat of another: ``act`` takes each agent's action from its
    own policy (each computes its whole action dict; the other agent's part is dropped)."""

    def __init__(self, toy, cat):
        self.toy, self.cat = toy, cat
        self.kind = getattr(toy, "kind", None)

    def scripted_agents(self) -> dict:
        return {}

    def reset(self, seed: int) -> None:
        self.toy.reset(seed)
        self.cat.reset(seed)

    def act(self, obs: dict) -> dict:
        return {CAT: self.cat.act(obs)[CAT], TOY: self.toy.act(obs)[TOY]}


class FrozenAgent:
    """One agent of a run's final policy as a callable ``policy(obs, rng) -> actions`` on (N, d)
    observations, for :mod:`catmouse.behaviours.external`: a Q table played greedily (its
    ``eval_epsilon``), ties broken at random from `rng`; an actor network's most likely action, or
    a sample from it drawn with `rng` when the run's evaluation samples (PPO's default). Its
    ``str()`` names the run, so a run's ``config.json`` that records it stays the same."""

    def __init__(self, run_dir, agent: str = CAT):
        policy, run = load_run(run_dir)
        self.label = f"{run['algo']} {agent} of {Path(run_dir).as_posix()}"
        self.algo = run["algo"]
        tables = getattr(policy, "tables", None)
        nets = getattr(policy, "nets", None)
        if tables is not None and agent in tables:  # catmouse.learning.qtable.QTablePolicy
            self.table = np.asarray(tables[agent], dtype=np.float64)
            self.index = policy.disc[agent].index
            self.eps = float(policy.eps)
            self.net = None
        elif nets is not None and agent in policy.agents.values():  # agents.nets.ActorPolicy
            group = next(g for g, a in policy.agents.items() if a == agent)
            self.net, self.table = nets[group], None
            self.stochastic, self.continuous = bool(policy.stochastic), bool(policy.continuous)
        else:
            raise ValueError(f"{run_dir}: its policy ({type(policy).__name__}) has no {agent!r} to freeze")

    def __str__(self) -> str:
        return self.label

    __repr__ = __str__

    def __call__(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if self.table is not None:
            return self._table_actions(obs, rng)
        import torch
        with torch.no_grad():
            out = self.net(torch.as_tensor(obs, dtype=torch.float32))
        if self.continuous:
            loc, scale = (t.numpy().astype(np.float64) for t in out)
            z = loc + scale * rng.standard_normal(loc.shape) if self.stochastic else loc
            return np.tanh(z).astype(np.float32)
        logits = out.numpy().astype(np.float64)
        if not self.stochastic:
            return logits.argmax(axis=1)
        p = np.exp(logits - logits.max(axis=1, keepdims=True))
        cdf = np.cumsum(p / p.sum(axis=1, keepdims=True), axis=1)
        return np.minimum((cdf < rng.random((len(obs), 1))).sum(axis=1), logits.shape[1] - 1)

    def _table_actions(self, obs, rng) -> np.ndarray:
        rows = self.table[[self.index(o) for o in obs]]
        best = rows == rows.max(axis=1, keepdims=True)
        k = (rng.random(len(rows)) * best.sum(axis=1)).astype(np.int64)  # which of the tied best
        act = (np.cumsum(best, axis=1) > k[:, None]).argmax(axis=1)
        if self.eps > 0:
            explore = rng.random(len(rows)) < self.eps
            act[explore] = rng.integers(rows.shape[1], size=int(explore.sum()))
        return act


# --------------------------------------------------------------------------- cross-play
def _figures(rows) -> np.ndarray:
    """(episodes, len(METRICS)) float64 of per-episode rows (``caught`` as 0/1)."""
    return np.array([[float(r[m]) for m in METRICS] for r in rows], dtype=np.float64)


def crossplay(task: Task, run_dirs: dict, episodes: int) -> dict:
    """Every toy of `run_dirs` (seed -> run folder, one algorithm) against every cat, on the first
    `episodes` held-out env seeds of every run seed. Returns ``{"env_seeds", "figures"}`` (toys ×
    cats × episodes × METRICS, in seed order), ``"diagonal"`` (per seed: the differences of its
    own block from its ``eval.json``, [] when it reproduces) and ``"seconds"``."""
    seeds = sorted(run_dirs)
    env_seeds = [e for s in seeds for e in eval_env_seeds(s, episodes)]
    figures = np.zeros((len(seeds), len(seeds), len(env_seeds), len(METRICS)))
    diagonal = {}
    t0 = time.perf_counter()
    for i, toy_seed in enumerate(seeds):
        for j, cat_seed in enumerate(seeds):
            if i == j:
                policy = load_run(run_dirs[toy_seed])[0]
            else:
                policy = PairPolicy(load_run(run_dirs[toy_seed])[0], load_run(run_dirs[cat_seed])[0])
            rows = play(task, policy, env_seeds)
            figures[i, j] = _figures(rows)
            if i == j:
                old = json.loads((Path(run_dirs[toy_seed]) / "eval.json").read_text())["per_episode"]
                block = rows[i * episodes:(i + 1) * episodes]
                diagonal[toy_seed] = differences(old[:episodes], clean(block), added_ok=True)
    return {"seeds": seeds, "env_seeds": env_seeds, "figures": figures, "diagonal": diagonal,
            "seconds": time.perf_counter() - t0}


def summarize(result: dict) -> dict:
    """Per metric: the pair means (toys × cats), the diagonal's and the off-diagonal's means, and
    the Welch interval of their difference (one number per pair)."""
    means = result["figures"].mean(axis=2)  # (toys, cats, metrics)
    n = means.shape[0]
    on = np.eye(n, dtype=bool)
    out = {}
    for k, m in enumerate(METRICS):
        d = stats.welch(means[:, :, k][on], means[:, :, k][~on])
        out[m] = {"pairs": means[:, :, k].tolist(), "diagonal_mean": d.mean_a, "off_diagonal_mean": d.mean_b,
                  "difference": dataclasses.asdict(d)}
    return out


def _cross_markdown(doc: dict) -> str:
    lines = [f"# Cross-play on {doc['task']}", "",
             f"Every seed's toy (rows) against every seed's cat (columns), {doc['episodes_per_pair']} "
             f"held-out episodes per pair (the first {doc['episodes_per_seed']} evaluation seeds of each run "
             "seed); the diagonal, in bold, is each run's own pair. Mean episode duration (s); below each "
             "table, the diagonal's mean against the off-diagonal's, with the Welch 95 % interval of the "
             "difference (one number per pair).", "",
             _command_line(doc), ""]
    labels = {"duration_s": ("duration", "s"), "caught": ("catch rate", ""),
              "return_mouse_0": ("toy return", ""), "return_cat_0": ("cat return", "")}
    for algo, a in doc["algorithms"].items():
        seeds = a["seeds"]
        lines += [f"## {algo}", "", "| toy \\ cat | " + " | ".join(f"seed {s}" for s in seeds) + " |",
                  "|---|" + "---|" * len(seeds)]
        for i, row in enumerate(a["metrics"]["duration_s"]["pairs"]):
            cells = [f"**{v:.1f}**" if i == j else f"{v:.1f}" for j, v in enumerate(row)]
            lines.append(f"| seed {seeds[i]} | " + " | ".join(cells) + " |")
        lines += ["", "| figure | diagonal | off-diagonal | difference [95 %] | Welch p |",
                  "|---|---|---|---|---|"]
        for m, (name, unit) in labels.items():
            d = a["metrics"][m]["difference"]
            name = f"{name} ({unit})" if unit else name
            lines.append(f"| {name} | {d['mean_a']:.3g} | {d['mean_b']:.3g} | "
                         f"{d['diff']:.3g} [{d['lo']:.3g}, {d['hi']:.3g}] | {d['p']:.2g} |")
        same = [s for s, diff in a["diagonal_differences"].items() if not diff]
        lines += ["", f"Diagonal blocks identical to their run's `eval.json` (first "
                  f"{doc['episodes_per_seed']} episodes): {len(same)} of {len(seeds)}.", ""]
    return "\n".join(lines)


def run_crossplay(task: Task, algos, root: Path, out: Path, episodes: int, command,
                  resume: bool = False) -> dict:
    """The cross-play table of `algos` into `out`; with `resume`, the algorithms that `out` holds
    already (same task and episodes) are kept, not played again, and the others added."""
    from benchmarks.experiment.spec import provenance
    doc = {"task": task.name, "episodes_per_seed": episodes, "metrics": list(METRICS), "algorithms": {},
           "provenance": provenance(command)}
    arrays = {}
    if resume and (out / "crossplay.json").exists():
        old = json.loads((out / "crossplay.json").read_text())
        if (old["task"], old["episodes_per_seed"]) != (task.name, episodes):
            raise ValueError(f"--resume: {out / 'crossplay.json'} is of {old['task']} with --episodes "
                             f"{old['episodes_per_seed']}, not {task.name} with {episodes}")
        with np.load(out / "crossplay_episodes.npz") as z:
            arrays = {a: z[a] for a in old["algorithms"]}
        doc = dict(old, resumed=old.get("resumed", []) + [provenance(command)])
    for algo in algos:
        if algo in doc["algorithms"]:
            print(f"{algo}: kept from {out / 'crossplay.json'}", flush=True)
            continue
        run_dirs = finished_runs(root, algo)
        if len(run_dirs) < 2:
            raise ValueError(f"--algos {algo}: {root / algo} holds {len(run_dirs)} finished runs; "
                             "cross-play needs 2")
        res = crossplay(task, run_dirs, episodes)
        doc["episodes_per_pair"] = len(res["env_seeds"])
        doc["env_seeds"] = res["env_seeds"]
        doc["algorithms"][algo] = {
            "seeds": res["seeds"], "runs": {str(s): p.as_posix() for s, p in run_dirs.items()},
            "metrics": summarize(res), "seconds": round(res["seconds"], 1),
            "git_commit": (doc.get("resumed") or [doc["provenance"]])[-1]["git_commit"],
            "diagonal_differences": {str(s): d[:5] for s, d in res["diagonal"].items()}}
        arrays[algo] = res["figures"]
        print(f"{algo}: {len(run_dirs)}x{len(run_dirs)} pairs in {res['seconds']:.0f} s", flush=True)
        _write_crossplay(out, clean(doc), arrays)  # after each algorithm: a stopped run keeps the ones done
    return clean(doc)


def _write_crossplay(out: Path, doc: dict, arrays: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_npz_atomic(out / "crossplay_episodes.npz", metrics=np.array(METRICS), **arrays)
    write_json_atomic(out / "crossplay.json", doc)
    write_text_atomic(out / "crossplay.md", _cross_markdown(doc))


def finished_runs(root: Path, algo: str) -> dict:
    """Seed -> run folder of the finished runs (with ``eval.json``) in ``root/algo/seed_*``."""
    return {int(p.name.split("_")[1]): p for p in sorted((root / algo).glob("seed_*"))
            if (p / "eval.json").exists()}


def algorithm_table(task: Task, dirs: dict, episodes: int) -> dict:
    """Each algorithm's toys against each algorithm's cats (`dirs`: algorithm -> seed -> run
    folder): toy seed s of one against cat seed s of the other (an algorithm against itself: its
    own runs), on the first `episodes` held-out env seeds of every seed. Returns the per-cell
    duration, catch rate and returns: the mean over the seed pairs with its t interval."""
    algos = list(dirs)
    seeds = sorted(set.intersection(*(set(d) for d in dirs.values())))
    env_seeds = [e for s in seeds for e in eval_env_seeds(s, episodes)]
    figures = np.zeros((len(algos), len(algos), len(seeds), len(env_seeds), len(METRICS)))
    for a, toy in enumerate(algos):
        for b, cat in enumerate(algos):
            for k, s in enumerate(seeds):
                own = load_run(dirs[toy][s])[0]
                policy = own if a == b else PairPolicy(own, load_run(dirs[cat][s])[0])
                figures[a, b, k] = _figures(play(task, policy, env_seeds))
        print(f"algorithm table: {toy}'s toys done", flush=True)
    means = figures.mean(axis=3)  # (toy algos, cat algos, seed pairs, metrics)
    cells = {m: [[dataclasses.asdict(stats.mean_ci(means[a, b, :, k])) for b in range(len(algos))]
                 for a in range(len(algos))] for k, m in enumerate(METRICS)}
    return {"algos": algos, "seeds": seeds, "env_seeds": env_seeds, "cells": cells, "figures": figures}


def _algorithm_markdown(doc: dict) -> str:
    algos = doc["algos"]
    lines = [f"# Algorithms against algorithms on {doc['task']}", "",
             f"Each algorithm's toys (rows) against each algorithm's cats (columns): toy seed s against cat "
             f"seed s, seeds {doc['seeds']}, on {len(doc['env_seeds'])} held-out episodes (the first "
             f"{doc['episodes_per_seed']} evaluation seeds of each seed). Mean episode duration (s) over "
             "the seed pairs, with its 95 % t interval over them; the diagonal is each algorithm's own "
             "pairs.", "",
             _command_line(doc), ""]
    for m, title in (("duration_s", "duration (s)"), ("caught", "catch rate")):
        lines += [f"## {title}", "", "| toy \\ cat | " + " | ".join(algos) + " |",
                  "|---|" + "---|" * len(algos)]
        for a, row in zip(algos, doc["cells"][m]):
            lines.append(f"| {a} | " + " | ".join(f"{c['mean']:.3g} [{_g(c['lo'])}, {_g(c['hi'])}]"
                                                   for c in row) + " |")
        lines.append("")
    return "\n".join(lines)


def _g(v) -> str:
    return "–" if v is None else f"{v:.3g}"


def run_algorithm_table(task: Task, algos, root: Path, out: Path, episodes: int, command) -> dict:
    from benchmarks.experiment.spec import provenance
    res = algorithm_table(task, {a: finished_runs(root, a) for a in algos}, episodes)
    doc = clean({"task": task.name, "episodes_per_seed": episodes, "metrics": list(METRICS),
                 "provenance": provenance(command), **{k: v for k, v in res.items() if k != "figures"}})
    out.mkdir(parents=True, exist_ok=True)
    write_npz_atomic(out / "algorithms_episodes.npz", metrics=np.array(METRICS), algos=np.array(res["algos"]),
                     figures=res["figures"])
    write_json_atomic(out / "algorithms.json", doc)
    write_text_atomic(out / "algorithms.md", _algorithm_markdown(doc))
    return doc


# --------------------------------------------------------------------------- exploitability
def frozen_cat_task(base: Task, cat_run_dir) -> Task:
    """`base` with its toy the one learner and its cat the final policy of `cat_run_dir`, frozen."""
    frozen = FrozenAgent(cat_run_dir, CAT)
    return Task(f"frozen_{frozen.algo}_cat",
                f"{base.name} with cat_0 frozen: the final policy of {Path(cat_run_dir).as_posix()} acts "
                "as a scripted cat (catmouse.behaviours.external); the toy learns.",
                env=base.env, learners=(TOY,), scripted={CAT: ("external", {"policy": frozen})},
                steps=base.steps, eval_episodes=base.eval_episodes)


def recorded_task(task_entry: dict) -> Task | None:
    """The task of an exploit run folder rebuilt from its ``config.json`` task entry, or None when
    the entry is not one: a name ``frozen_<algo>_cat`` whose ``cat_0`` is ``external`` with a
    :class:`FrozenAgent`'s label, ``"<algo> cat_0 of <cat run folder>"``. The folder is read as
    recorded, a relative one from the repository root (where the runner ran)."""
    cat = task_entry.get("scripted", {}).get(CAT, {})
    label = cat.get("params", {}).get("policy") if cat.get("behaviour") == "external" else None
    m = re.fullmatch(rf"(\w+) {CAT} of (.+)", label) if isinstance(label, str) else None
    if m is None or task_entry.get("name") != f"frozen_{m.group(1)}_cat":
        return None
    cat_dir = Path(m.group(2))
    if not cat_dir.is_absolute() and not cat_dir.exists():
        cat_dir = ROOT / cat_dir
    return frozen_cat_task(get_task(run_entry(cat_dir)["task"]["name"]), cat_dir)


def exploit_run(base: Task, cat_run_dir, out: Path, steps: int, seed: int, resume: bool, command,
                quiet: bool = True, overrides: dict | None = None, eval_episodes: int | None = None) -> dict:
    """A fresh PPO toy against the frozen cat of `cat_run_dir` (run seed `seed`; PPO's defaults with
    one torch thread, and `overrides`), in ``out/frozen_<algo>_cat/ppo/seed_<seed>``, evaluated on
    `eval_episodes` (default: the task's) held-out seeds; the runner's result dict. A finished run
    is skipped with `resume`; its checkpoints are removed once it is done."""
    from benchmarks.experiment import RunSpec, run_one
    task = frozen_cat_task(base, cat_run_dir)
    extra = {"eval_every": 0} if "eval_every" in {f.name for f in dataclasses.fields(RunSpec)} else {}
    spec = RunSpec(task=task.name, algo="ppo", seed=seed, out=str(out), steps=steps, name="ppo",
                   overrides={"threads": 1, **(overrides or {})}, quiet=quiet,
                   eval_episodes=base.eval_episodes if eval_episodes is None else eval_episodes,
                   command=list(command), **extra)
    spec = dataclasses.replace(spec, resume=resume and (spec.run_dir / "config.json").exists())
    res = run_one(spec, task=task)
    if (spec.run_dir / "eval.json").exists():
        shutil.rmtree(spec.run_dir / "checkpoints", ignore_errors=True)
    return dict(res, dir=spec.run_dir.as_posix())


def exploit_summary(base: Task, root: Path, out: Path, algos, cat_seeds, command) -> dict:
    """The gains of every finished exploiter over the toy its cat was trained with, and the
    control (that toy against its frozen, scripted cat), on the same held-out episodes."""
    from benchmarks.evaluate import evaluate
    from benchmarks.experiment.spec import provenance
    doc = {"task": base.name, "provenance": provenance(command), "algorithms": {}, "missing": []}
    for algo in algos:
        entry = {"cats": {}}
        for j in cat_seeds:
            cat_dir = root / algo / f"seed_{j}"
            ex_dir = out / "exploit" / f"frozen_{algo}_cat" / "ppo" / f"seed_{j}"
            if not (ex_dir / "eval.json").exists():
                doc["missing"].append(ex_dir.as_posix())
                continue
            own = json.loads((cat_dir / "eval.json").read_text())
            ex = json.loads((ex_dir / "eval.json").read_text())
            if ex["env_seeds"] != own["env_seeds"]:
                raise ValueError(f"{ex_dir}: its evaluation seeds are not those of {cat_dir}")
            task = frozen_cat_task(base, cat_dir)
            control = evaluate(task, _ToyOnly(load_run(cat_dir)[0]), j, len(own["env_seeds"]))["per_episode"]
            cat = {"exploiter": ex_dir.as_posix(), "train_steps": ex["train_steps"]}
            for m in ("duration_s", "return_mouse_0"):
                a, b, c = ([r[m] for r in rows] for rows in (ex["per_episode"], own["per_episode"], control))
                cat[m] = {"exploiter": float(np.mean(a)), "trained_toy": float(np.mean(b)),
                          "control": float(np.mean(c)),
                          "gain": dataclasses.asdict(stats.bootstrap_diff(a, b, rng_seed=j, paired=True)),
                          "control_minus_trained_toy": dataclasses.asdict(
                              stats.bootstrap_diff(c, b, rng_seed=j, paired=True))}
            entry["cats"][str(j)] = cat
        gains = {m: [c[m]["gain"]["diff"] for c in entry["cats"].values()]
                 for m in ("duration_s", "return_mouse_0")}
        entry["mean_gain"] = {m: dataclasses.asdict(stats.mean_ci(v)) for m, v in gains.items()}
        doc["algorithms"][algo] = entry
    doc = clean(doc)
    write_json_atomic(out / "exploit.json", doc)
    write_text_atomic(out / "exploit.md", _exploit_markdown(doc))
    return doc


class _ToyOnly:
    """A run's policy acting for the toy alone (the cat is scripted)."""

    def __init__(self, policy):
        self.policy = policy

    def scripted_agents(self) -> dict:
        return {}

    def reset(self, seed: int) -> None:
        self.policy.reset(seed)

    def act(self, obs: dict) -> dict:
        return {TOY: self.policy.act(obs)[TOY]}


def _exploit_markdown(doc: dict) -> str:
    lines = [f"# Exploitability on {doc['task']}", "",
             "A fresh PPO toy trained against each cat, frozen, against the toy that cat was trained with, "
             "on the same held-out episodes (the cat's run seed's evaluation seeds): mean episode duration "
             "(s) and toy return; the gain with its paired-bootstrap 95 % interval over episodes. Control: "
             "the trained toy against its own cat frozen and scripted (should be near the trained toy's "
             "figure).", "", _command_line(doc), "",
             "| algorithm | cat seed | PPO steps | exploiter (s) | trained toy (s) | control (s) | "
             "gain (s) [95 %] | toy return gain [95 %] |", "|---|---|---|---|---|---|---|---|"]
    for algo, a in doc["algorithms"].items():
        for j, c in a["cats"].items():
            d, r = c["duration_s"], c["return_mouse_0"]
            gd, gr = d["gain"], r["gain"]
            lines.append(f"| {algo} | {j} | {c['train_steps']:,} | {d['exploiter']:.1f} | "
                         f"{d['trained_toy']:.1f} | {d['control']:.1f} | "
                         f"{gd['diff']:.1f} [{gd['lo']:.1f}, {gd['hi']:.1f}] | "
                         f"{gr['diff']:.0f} [{gr['lo']:.0f}, {gr['hi']:.0f}] |")
        g = a["mean_gain"]["duration_s"]
        if a["cats"]:
            lines.append(f"| {algo} | mean of {g['n']} | | | | | "
                         f"{g['mean']:.1f} [{_f(g['lo'])}, {_f(g['hi'])}] | |")
    if doc["missing"]:
        lines += ["", "Not run yet: " + ", ".join(f"`{m}`" for m in doc["missing"])]
    return "\n".join(lines) + "\n"


def _command_line(doc) -> str:
    return "; ".join(f"Command: `{' '.join(p['command'])}` at `{p['git_commit']}`"
                     for p in [doc["provenance"], *doc.get("resumed", [])]) + "."


def _f(v) -> str:
    return "–" if v is None else f"{v:.1f}"


# --------------------------------------------------------------------------- command line
def _one_thread() -> None:
    """One torch thread, where torch is installed: the networks here are small and act on one
    world or a few hundred; on a busy machine two threads' spin-waits cost 30 times the work."""
    try:
        import torch
    except ModuleNotFoundError:
        return
    torch.set_num_threads(1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.crossplay", description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="cat_and_mouse-v0", help="a task where cat and toy both learn")
    ap.add_argument("--algos", nargs="+", default=["qlearning", "mc_control", "ippo", "mappo", "dqn"])
    ap.add_argument("--runs", default="results", help="where the runs are: RUNS/<task>/<algo>/seed_<n>")
    ap.add_argument("--out", required=True, help="output folder (inside results/ only with --reference)")
    ap.add_argument("--episodes", type=int, default=None,
                    help="cross-play: held-out episodes of each run seed (default: the task's evaluation "
                    "episodes)")
    ap.add_argument("--algo-table", action="store_true",
                    help="instead: each algorithm's toys against each algorithm's cats (seed s against "
                    "seed s)")
    ap.add_argument("--exploit", action="store_true",
                    help="train (or resume) the exploiters, then summarise them")
    ap.add_argument("--cat-seeds", type=int, nargs="+", default=[0, 1, 2],
                    help="exploit: the cats to exploit")
    ap.add_argument("--steps", type=int, default=200_000, help="exploit: PPO's env steps against each cat")
    ap.add_argument("--resume", action="store_true",
                    help="exploit: continue unfinished runs, skip finished ones; cross-play: keep the "
                    "algorithms the output holds, add the others")
    ap.add_argument("--summary-only", action="store_true", help="exploit: only summarise the finished runs")
    ap.add_argument("--reference", action="store_true", help="allow --out inside results/")
    args = ap.parse_args(argv)
    from benchmarks.experiment import RunError
    try:
        task = get_task(args.task)
        out = check_output(args.out, args.reference)
    except ValueError as e:
        ap.error(str(e))
    if len(task.learners) != 2:
        ap.error(f"--task {args.task}: its learners are {list(task.learners)}; cross-play needs cat and toy "
                 "both learning")
    episodes = task.eval_episodes if args.episodes is None else args.episodes
    if not 1 <= episodes <= task.eval_episodes:
        ap.error(f"--episodes={episodes}: must be in 1..{task.eval_episodes} (the runs' evaluation episodes)")
    if args.steps < 1:
        ap.error(f"--steps={args.steps}: must be at least 1")
    root = Path(args.runs) / task.name
    _one_thread()
    command = ["python", "-m", "benchmarks.crossplay", *(sys.argv[1:] if argv is None else argv)]
    try:
        if args.algo_table:
            run_algorithm_table(task, args.algos, root, out, episodes, command)
            return 0
        if not args.exploit:
            run_crossplay(task, args.algos, root, out, episodes, command, resume=args.resume)
            return 0
        if not args.summary_only:  # cat seed by cat seed: a stopped session leaves every algorithm some cats
            for j in args.cat_seeds:
                for algo in args.algos:
                    res = exploit_run(task, root / algo / f"seed_{j}", out / "exploit", args.steps, j,
                                      args.resume, command)
                    print(f"{res['dir']}: {res['status']}", flush=True)
        exploit_summary(task, root, out, args.algos, args.cat_seeds, command)
    except (ValueError, RunError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
