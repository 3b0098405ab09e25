"""The cat-motion predictor, trained and measured: ``python -m benchmarks.predict``.

PlayMeow §IV-F2: predict the cat's position 5 steps (1 s at 5 Hz) ahead from a 10-step window,
and compare with two guesses, the last position and constant velocity, on sessions never seen
in training. The steps:

1. **Sessions.** ``--sessions DIR``: every session log in DIR (the simulator's, the turret's,
   PlayMeow's imports). Else recorded against every scripted toy, ``--per-toy`` seeds each, into a
   temporary folder that is removed afterwards (``--keep-sessions DIR``: into DIR, kept for a later
   ``--sessions DIR``): with ``--cats task`` (the default) the task's
   scripted cat (``playmeow_dot-v1``: the stalking cat, seeds 0, 1, ...); with ``--cats population``
   each train cat of the population (:mod:`catmouse.behaviours.population`, seeds 0, 1, ...) and
   each held-out cat (``--holdout-per-toy`` seeds from 10000), one fresh day per session. The
   sidecar names the ``cat`` and the ``toy_policy``.
2. **Splits by session** (``catmouse.data``): ``--cats task``: 20 % held out at random;
   ``--cats population``: the held-out cats' sessions held out (a cat never seen in training).
   Then ``--folds``-fold cross-validation on the rest, by session (``--fold-by session``, the default) or by
   cat (``--fold-by cat``: each fold validates on cats it did not train on).
3. **Training**, one model per fold (``catmouse.learning.predictor``: PlayMeow's network and
   settings, early stopping on the fold's validation sessions; features: the cat's and the dot's
   x, y, vx, vy, ax, ay, scaled on the fold's training sessions; ``--inputs``, ``--loss``,
   ``--gate-m``, ``--weigh``, ``--shrink``: the options for still cats, PlayMeow's by default).
4. **Measure** on the held-out sessions, with the fold model of the best validation loss: each
   session's mean error in metres 1 s ahead of the model and of the two guesses; the mean over
   sessions with a 95 % Student-t interval; and the **paired comparison** (:func:`paired_table`):
   per session the model's error minus a guess's, the mean of those differences with a 95 %
   paired bootstrap interval over sessions (:func:`benchmarks.stats.bootstrap_diff`, seeded by
   ``--seed``), overall, by kind of session (``still``: the still toy; ``moving``: the others) and
   by cat. The verdict is ``beats`` only where the interval lies below 0.

Writes into ``--out`` (default ``runs/predictor``; inside ``results/`` only with ``--reference``):
``metrics.json`` (the figures, the paired table, one row per held-out session, the command, the
sessions), ``NOTES.md`` (the table in words, from those numbers), ``predictor.pt`` (that model:
``catmouse.learning.predictor.load_predictor``, ``PredictedCat(model=...)``) and ``predictor.png``
(the paired differences and the learning curves)."""

from __future__ import annotations

import argparse
from dataclasses import asdict
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.experiment import provenance
from benchmarks import stats
from benchmarks.io import SCRATCH, check_output, write_figure_atomic, write_json_atomic, write_text_atomic
from benchmarks.metrics import mean_ci
from catmouse.behaviours import SCRIPTED_CATS, SCRIPTED_TOYS
from catmouse.data import (ProcessingConfig, build_dataset, holdout_split, kfold_by_session, make_windows,
                           read_session, session_features)
from catmouse.learning.predictor import (INPUTS, LOSSES, PredictorTraining, errors_m, guesses, save_predictor,
                                         train_predictor)
from catmouse.record import record_session
from catmouse.tasks import get_task


def record_sessions(task_name: str, toys, per_toy: int, folder: Path, cats=None, first_seed: int = 0) -> list:
    """Each cat against each toy, `per_toy` seeds each (``first_seed``, ``first_seed + 1``, ...), recorded
    and read back; the sidecar names the ``cat`` and the ``toy_policy``. `cats`: name -> ``make(config,
    agent)`` (a scripted cat); by default the task's scripted cat."""
    task = get_task(task_name)
    env = task.make_env()
    ((cat_agent, (cat_name, cat_params)),) = task.scripted.items()
    if cats is None:
        cats = {cat_name: lambda config, agent: SCRIPTED_CATS[cat_name](config, agent, **cat_params)}
    logs = []
    for name, make in cats.items():
        for toy in toys:
            for seed in range(first_seed, first_seed + per_toy):
                cat = make(env.config, cat_agent)
                own = len(cats) == 1 and name == cat_name  # the task's cat: the names of before
                path = folder / (f"{toy}_seed{seed}" if own else f"{name}_{toy}_seed{seed}")
                record_session(env, {cat_agent: cat, "mouse_0": SCRIPTED_TOYS[toy](env.config)}, path,
                               seed=seed, meta={"demonstrator": f"expert:{toy}", "task": task_name,
                                                "cat": name, "toy_policy": toy})
                logs.append(read_session(path))
    return logs


def read_sessions(folder: Path) -> list:
    """Every session log (``*.csv`` with its ``.json`` sidecar) in `folder`, by name."""
    paths = sorted(p for p in folder.glob("*.csv") if p.with_suffix(".json").exists())
    if not paths:
        raise ValueError(f"--sessions {folder}: no session logs (<name>.csv with <name>.json) there")
    return [read_session(p) for p in paths]


def session_windows(logs, ids, cfg) -> list:
    """``(X, y)`` windows and targets (metres, unscaled) of each session of `ids`."""
    out = []
    for sid in ids:
        pairs = [make_windows(f, cfg.window, cfg.stride, cfg.horizon)
                 for f in session_features(logs[sid], cfg, str(sid))]
        out.append((np.concatenate([X for X, _ in pairs]), np.concatenate([y for _, y in pairs])))
    return out


def session_weights(logs, ids, cfg) -> np.ndarray:
    """One weight per window of the sessions `ids`, in :func:`catmouse.data.build_dataset`'s order: one
    over the number of windows of its session (every session weighs the same, as in the comparison)."""
    return np.concatenate([np.full(len(X), 1.0 / len(X)) for X, _ in session_windows(logs, ids, cfg)])


def per_session_errors(model, ds, windows, cfg) -> dict:
    """Mean error (m) of the model and of each guess on each session's `windows`."""
    import torch

    out = {"predictor": [], "constant_velocity": [], "last_position": []}
    for X, y in windows:
        Xz = ds.scaler.transform(X)
        with torch.no_grad():
            z = model(torch.as_tensor(Xz, dtype=torch.float32)).double().numpy()
        pred = ds.scaler.inverse_transform(z, ds.target_names)
        out["predictor"].append(float(errors_m(pred, y).mean()))
        for name, g in guesses(Xz, ds.scaler, cfg).items():
            out[name].append(float(errors_m(g, y).mean()))
    return out


GUESSES = ("last_position", "constant_velocity")
"""The two guesses the predictor is compared with, session by session."""
GUESS_NAMES = {"last_position": "the last-position guess", "constant_velocity": "the constant-velocity guess"}


def session_info(log, index: int) -> dict:
    """A session's name, ``cat``, ``toy`` (the toy policy) and ``kind``: ``still`` (the still toy: a cat
    that sits and watches, then walks away), ``moving`` (any other toy) or ``unknown``."""
    meta = log.meta
    toy = meta.get("toy_policy") or str(meta.get("demonstrator", "")).removeprefix("expert:") or "unknown"
    kind = "still" if toy == "still" else "unknown" if toy == "unknown" else "moving"
    return {"session": log.path.name if log.path else str(index), "cat": str(meta.get("cat", "unknown")),
            "toy": toy, "kind": kind}


def session_groups(rows) -> dict:
    """Group name -> the rows in it: ``overall``, each kind (``still``, ``moving``), ``cat <name>`` for
    each cat (in the order first seen)."""
    groups = {"overall": list(rows)}
    for kind in ("still", "moving", "unknown"):
        if any(r["kind"] == kind for r in rows):
            groups[kind] = [r for r in rows if r["kind"] == kind]
    for cat in dict.fromkeys(r["cat"] for r in rows):
        groups[f"cat {cat}"] = [r for r in rows if r["cat"] == cat]
    return groups


def paired_table(rows, seed: int = 0, resamples: int = 10_000) -> dict:
    """Guess -> group -> the paired comparison of the predictor with that guess over the group's
    sessions: each session's mean error of the predictor minus the guess's, their mean ``diff_m`` and
    its 95 % interval (:func:`benchmarks.stats.bootstrap_diff`, ``paired=True``: resampling sessions,
    seeded by `seed`). ``verdict``: ``beats`` where the interval lies below 0, ``loses`` above, ``not
    shown`` where it holds 0, ``too few sessions`` under two."""
    out = {}
    for guess in GUESSES:
        out[guess] = {}
        for name, group in session_groups(rows).items():
            a, b = [r["predictor"] for r in group], [r[guess] for r in group]
            if len(group) < 2:
                out[guess][name] = {"n": len(group), "verdict": "too few sessions"}
                continue
            d = stats.bootstrap_diff(a, b, rng_seed=seed, n=resamples, paired=True)
            out[guess][name] = {"n": d.n_a, "predictor_m": d.mean_a, "guess_m": d.mean_b, "diff_m": d.diff,
                                "ci95": [d.lo, d.hi], "p": d.p, "method": d.method,
                                "verdict": "beats" if d.hi < 0 else "loses" if d.lo > 0 else "not shown",
                                "claim": stats.claim(d, f"the predictor beats {GUESS_NAMES[guess]}", "m",
                                                     higher_is_better=False,
                                                     opposite=f"{GUESS_NAMES[guess]} beats the predictor")}
    return out


def plot(path: Path, paired: dict, histories: list) -> None:
    """Left: the paired differences (predictor minus each guess) and their intervals, by group;
    right: the validation loss of each fold's training."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5))
    names = [g for g, v in paired["last_position"].items() if "diff_m" in v]
    for k, (guess, colour) in enumerate(zip(GUESSES, ["#d95f02", "#7570b3"])):
        rows = [paired[guess][g] for g in names]
        y = np.arange(len(names)) + (k - 0.5) * 0.3
        err = np.array([[r["diff_m"] - r["ci95"][0] for r in rows],
                        [r["ci95"][1] - r["diff_m"] for r in rows]])
        a.errorbar([r["diff_m"] for r in rows], y, xerr=err, fmt="o", capsize=4, color=colour,
                   label=f"predictor − {guess.replace('_', ' ')}")
    a.axvline(0, color="k", lw=0.8)
    a.set_yticks(np.arange(len(names)), [f"{g} ({paired['last_position'][g]['n']})" for g in names])
    a.invert_yaxis()
    a.set_xlabel("error difference 1 s ahead (m), 95 % paired bootstrap interval")
    a.set_title("held-out sessions: below 0, the predictor is better")
    a.legend(fontsize=8)
    for k, h in enumerate(histories):
        b.plot([r["epoch"] for r in h], [r["val_loss"] for r in h], label=f"fold {k}")
    b.set_xlabel("epoch")
    b.set_ylabel("validation loss")
    b.set_yscale("log")
    b.legend()
    b.set_title("training, one model per fold")
    fig.tight_layout()
    write_figure_atomic(path, fig, dpi=110)
    plt.close(fig)


def notes_text(m: dict) -> str:
    """NOTES.md of a run, from its metrics (every number from ``metrics.json``)."""
    t = m["training"]
    lines = ["### The cat-motion predictor: a paired comparison on held-out sessions", "",
             f"Made by `{' '.join(m['command'])}` at commit `{m['provenance']['git_commit']}` "
             f"({m['seconds']:.0f} s; training {m['train_cpu_s']:.0f} CPU-s). Every number here is in "
             "`metrics.json`, written by that command.", "",
             f"- **Sessions**: {m['sessions']} ({len(m['train_sessions'])} to train on, "
             f"{len(m['holdout_sessions'])} held out); cats to train on: {', '.join(m['cats']['train'])}; "
             f"held-out cats: {', '.join(m['cats']['holdout'])}; toys: {', '.join(m['toys'])}.",
             f"- **Model**: inputs `{t['inputs']}`, loss `{t['loss']}`, every {t['weigh']} weighed alike, "
             f"gate {t['gate_m']:g} m, hidden {t['hidden']}, "
             + (f"the displacement shrunk by {', '.join(str(f['shrink']) for f in m['folds'])} (by fold, fit "
                "on its validation sessions), " if t.get("shrink") else "")
             + f"{len(m['folds'])} folds by {t.get('fold_by', 'session')}, fold {m['best_fold']}'s model "
             "(the best validation loss) is `predictor.pt`.",
             f"- **Measure**: per held-out session, the mean error (m) {m['horizon_s']:g} s ahead of the "
             "predictor and of each guess; the difference predictor minus guess, averaged over sessions, "
             "with a 95 % paired bootstrap interval over sessions (seeded). *Beats* only where the interval "
             "lies below 0.", "",
             "| sessions | n | predictor (m) | last position (m) | predictor − last [95 %] | verdict "
             "| constant velocity (m) | predictor − constant velocity [95 %] | verdict |",
             "|---|---|---|---|---|---|---|---|---|"]
    lp, cv = m["paired"]["last_position"], m["paired"]["constant_velocity"]
    for g, r in lp.items():
        if "diff_m" not in r:
            lines.append(f"| {g} | {r['n']} | | | | {r['verdict']} | | | |")
            continue
        c = cv[g]
        lines.append(f"| {g} | {r['n']} | {r['predictor_m']:.3f} | {r['guess_m']:.3f} | {r['diff_m']:+.3f} "
                     f"[{r['ci95'][0]:+.3f}, {r['ci95'][1]:+.3f}] | {r['verdict']} | {c['guess_m']:.3f} | "
                     f"{c['diff_m']:+.3f} [{c['ci95'][0]:+.3f}, {c['ci95'][1]:+.3f}] | {c['verdict']} |")
    lines += ["", "In words (overall, then still and moving sessions):", ""]
    for g in ("overall", "still", "moving"):
        for guess in GUESSES:
            if "claim" in m["paired"][guess].get(g, {}):
                lines.append(f"- {g}: {m['paired'][guess][g]['claim']}")
    return "\n".join(lines) + "\n"


def split_sessions(args, logs, infos):
    """``(train_ids, hold_ids)``: by session (``--cats task``) or by cat (``--cats population``)."""
    ids = list(range(len(logs)))
    if args.cats == "population":
        held = set(population_sets()[1])
        return [i for i in ids if infos[i]["cat"] not in held], [i for i in ids if infos[i]["cat"] in held]
    return holdout_split(ids, args.holdout, args.seed)


def cross_folds(ids, infos, k: int, seed: int, by: str = "session") -> list:
    """``k`` folds ``(train, val)`` of the session ids `ids`: :func:`catmouse.data.kfold_by_session` of the
    sessions themselves (``by="session"``), or of their cats (``by="cat"``: a fold validates on every
    session of its cats and trains on the other cats' sessions)."""
    if by == "session":
        return kfold_by_session(ids, k, seed)
    cats = list(dict.fromkeys(infos[i]["cat"] for i in ids))
    if not 2 <= k <= len(cats):
        raise ValueError(f"--folds {k} by cat: needs 2 to {len(cats)} (the cats to train on)")
    folds = []
    for tr, va in kfold_by_session(cats, k, seed):
        folds.append(([i for i in ids if infos[i]["cat"] in tr], [i for i in ids if infos[i]["cat"] in va]))
    return folds


def population_sets(version: str = "v0") -> tuple:
    """``(train, held_out)``: name -> ``make(config, agent)`` of the population's train and held-out cats;
    each session is a fresh day of that one cat (:class:`~catmouse.behaviours.population.PopulationCat`
    with ``cats=[name]``, ``sessions=1``: its own parameters and a fresh habituation)."""
    from catmouse.behaviours.population import PopulationCat, get_population

    def make(name):
        return lambda config, agent: PopulationCat(config, agent, cats=[name], sessions=1, population=version)
    pop = get_population(version)
    return {n: make(n) for n in pop.train}, {n: make(n) for n in pop.heldout}


def collect(args, folder: Path) -> list:
    """The sessions: read from ``--sessions``, or recorded (the task's cat; or the population's train
    cats, then its held-out cats on other seeds)."""
    if args.sessions:
        return read_sessions(args.sessions)
    if args.cats == "population":
        train, held = population_sets()
        return (record_sessions(args.task, args.toys, args.per_toy, folder, train)
                + record_sessions(args.task, args.toys, args.holdout_per_toy, folder, held, HOLDOUT_SEED))
    return record_sessions(args.task, args.toys, args.per_toy, folder)


HOLDOUT_SEED = 10_000
"""The held-out cats' sessions use env seeds from here on: other spawn points than the training sessions'."""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.predict",
                                 description="Train PlayMeow's cat-motion predictor (1 s ahead) by "
                                 "session-level cross-validation and compare it, session by session, with "
                                 "the last-position and constant-velocity guesses on held-out sessions.",
                                 epilog="Steps and outputs: see the module docstring "
                                 "(benchmarks/predict.py).")
    ap.add_argument("--sessions", type=Path, help="session logs to learn from (default: record "
                    "the task's cat)")
    ap.add_argument("--keep-sessions", type=Path, metavar="DIR",
                    help="record the sessions into DIR and keep them there (it must hold no session logs "
                    "yet), for a later --sessions DIR; default: a temporary folder, removed afterwards")
    ap.add_argument("--task", default="playmeow_dot-v1", help="task whose scripted cat is recorded")
    ap.add_argument("--cats", choices=("task", "population"), default="task",
                    help="task: the task's scripted cat, sessions held out at random (--holdout); "
                    "population: the population's train cats to train on, its held-out cats held out")
    ap.add_argument("--toys", nargs="+", default=sorted(SCRIPTED_TOYS), choices=sorted(SCRIPTED_TOYS),
                    help="the scripted toys the cat is recorded against")
    ap.add_argument("--per-toy", type=int, default=16,
                    help="sessions recorded per cat and toy (seeds 0, 1, ...)")
    ap.add_argument("--holdout-per-toy", type=int, default=4,
                    help=f"with --cats population: sessions per held-out cat and toy "
                    f"(seeds {HOLDOUT_SEED}, ...)")
    ap.add_argument("--folds", type=int, default=5, help="cross-validation folds")
    ap.add_argument("--holdout", type=float, default=0.2,
                    help="with --cats task: fraction of sessions held out")
    ap.add_argument("--inputs", choices=INPUTS, default="absolute",
                    help="what the network sees: the scaled window (absolute, PlayMeow's) or positions as "
                    "offsets from the cat's last one (relative)")
    ap.add_argument("--loss", choices=LOSSES, default="mse",
                    help="what training minimises: scaled squared error (mse, PlayMeow's) or metres "
                    "(distance)")
    ap.add_argument("--gate-m", type=float, default=0.0,
                    help="0: no gate; else the network also learns whether the cat stays within this many "
                    "metres of its last position, and predicts exactly the last position where it says so")
    ap.add_argument("--weigh", choices=("window", "session"), default="window",
                    help="the training loss weighs every window alike (window, PlayMeow's) or every session "
                    "alike (session: a short session, such as a cat that walks away from a still toy, "
                    "counts as much as a long one, as in the per-session comparison)")
    ap.add_argument("--shrink", action="store_true",
                    help="after training, multiply the predicted displacement by the factor in [0, 1] that "
                    "fits the fold's validation sessions best (0: the last-position guess)")
    ap.add_argument("--fold-by", choices=("session", "cat"), default="session",
                    help="cross-validation folds of sessions (session) or of whole cats (cat: each fold "
                    "validates on cats it never trained on, as the held-out cats are)")
    ap.add_argument("--max-epochs", type=int, default=200, help="epochs at most per fold (early stopping)")
    ap.add_argument("--seed", type=int, default=0,
                    help="seed of the splits, of training and of the bootstrap")
    ap.add_argument("--threads", type=int, help="torch's intra-op threads for training (default: torch's "
                    "own choice); 1 on a shared machine")
    ap.add_argument("--out", type=Path, help="output folder (default runs/predictor)")
    ap.add_argument("--reference", action="store_true",
                    help="allow --out inside results/ (results/predictor_v1)")
    args = ap.parse_args(argv)
    if (args.per_toy < 1 or args.holdout_per_toy < 1 or args.folds < 2 or not 0 < args.holdout < 1
            or args.max_epochs < 1):
        ap.error("--per-toy >= 1, --holdout-per-toy >= 1, --folds >= 2, 0 < --holdout < 1 and "
                 "--max-epochs >= 1 are needed")
    if args.threads is not None and args.threads < 1:
        ap.error(f"--threads {args.threads}: must be >= 1")
    if args.keep_sessions and args.sessions:
        ap.error(f"--keep-sessions {args.keep_sessions}: only for sessions recorded here, not with "
                 "--sessions")
    if args.keep_sessions and any(args.keep_sessions.glob("*.csv")):
        ap.error(f"--keep-sessions {args.keep_sessions}: holds session logs already; name an empty folder")
    out = args.out or SCRATCH / "predictor"
    try:
        check_output(out, args.reference)
        get_task(args.task)
        training = PredictorTraining(max_epochs=args.max_epochs, seed=args.seed, inputs=args.inputs,
                                     loss=args.loss, gate_m=args.gate_m, shrink=args.shrink)
    except ValueError as e:
        ap.error(str(e))
    t0 = time.perf_counter()
    command = ["python", "-m", "benchmarks.predict", *(argv if argv is not None else sys.argv[1:])]
    made_by = provenance(command)  # the commit, at the start
    try:
        if args.keep_sessions:
            args.keep_sessions.mkdir(parents=True, exist_ok=True)
            logs = collect(args, args.keep_sessions)
        else:
            with tempfile.TemporaryDirectory() as tmp:
                logs = collect(args, Path(tmp))
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    cfg = ProcessingConfig(toy="mouse_0")
    infos = [session_info(log, i) for i, log in enumerate(logs)]
    train_ids, hold_ids = split_sessions(args, logs, infos)
    if len(train_ids) < args.folds or not hold_ids:
        print(f"error: {len(train_ids)} training sessions for {args.folds} folds and {len(hold_ids)} "
              "held out", file=sys.stderr)
        return 2
    folds, histories, best = [], [], None
    try:
        # the same for every fold: only the scaler differs
        held_windows = session_windows(logs, hold_ids, cfg)
        datasets = [(tr, va, build_dataset(logs, tr, va, hold_ids, cfg))
                    for tr, va in cross_folds(train_ids, infos, args.folds, args.seed, args.fold_by)]
        weights = [(session_weights(logs, tr, cfg), session_weights(logs, va, cfg)) if args.weigh == "session"
                   else None for tr, va, _ in datasets]
    except ValueError as e:  # a session too short for a window, a gap, a non-finite value
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    cpu0 = time.process_time()
    for k, (tr, va, ds) in enumerate(datasets):
        model, hist = train_predictor(ds, training, weights=weights[k])
        histories.append(hist)
        val = min(r["val_loss"] for r in hist)
        errs = per_session_errors(model, ds, held_windows, cfg)
        folds.append({"fold": k, "train_sessions": len(tr), "val_sessions": len(va), "epochs": len(hist),
                      "val_loss": val, "windows": {"train": len(ds.train[0]), "val": len(ds.val[0])},
                      "holdout_error_m": {n: float(np.mean(v)) for n, v in errs.items()}})
        if training.shrink:
            folds[-1]["shrink"] = hist[-1]["shrink"]
        print(f"fold {k}: {len(hist)} epochs, validation loss {val:.5f}; held-out error 1 s ahead: "
              + ", ".join(f"{n} {np.mean(v):.3f} m" for n, v in errs.items()), flush=True)
        if best is None or val < best[0]:
            best = (val, k, model, ds, errs)
    train_cpu_s = time.process_time() - cpu0
    _, k_best, model, ds, errs = best
    figures = {n: mean_ci(v) for n, v in errs.items()}
    figures["predictor_over_folds"] = mean_ci([f["holdout_error_m"]["predictor"] for f in folds])
    per_session = [{**infos[sid], "windows": len(X), **{n: errs[n][j] for n in errs}}
                   for j, (sid, (X, _)) in enumerate(zip(hold_ids, held_windows))]
    paired = paired_table(per_session, args.seed)
    Path(out).mkdir(parents=True, exist_ok=True)
    info = {"command": command, "fold": k_best, "task": args.task, "git_commit": made_by["git_commit"]}
    save_predictor(Path(out) / "predictor.pt", model, ds, info)
    metrics = {
        "command": info["command"], "provenance": made_by, "horizon_s": cfg.horizon / cfg.rate_hz,
        "processing": asdict(cfg), "training": {**asdict(training), "hidden": list(training.hidden),
                                                "weigh": args.weigh, "fold_by": args.fold_by},
        "sessions": len(logs), "toys": list(args.toys),
        "cats": {"train": list(dict.fromkeys(infos[i]["cat"] for i in train_ids)),
                 "holdout": list(dict.fromkeys(infos[i]["cat"] for i in hold_ids))},
        "train_sessions": [infos[i]["session"] for i in train_ids],
        "holdout_sessions": [infos[i]["session"] for i in hold_ids],
        "holdout_error_m": figures, "paired": paired, "per_session": per_session,
        "best_fold": k_best, "folds": folds, "train_cpu_s": round(train_cpu_s, 1),
        "seconds": round(time.perf_counter() - t0, 1)}
    write_json_atomic(Path(out) / "metrics.json", metrics)
    write_text_atomic(Path(out) / "NOTES.md", notes_text(metrics))
    plot(Path(out) / "predictor.png", paired, histories)
    f = figures
    print(f"held-out error 1 s ahead ({len(hold_ids)} sessions, fold {k_best}'s model): predictor "
          f"{f['predictor']['mean']:.3f} m [{f['predictor']['ci95'][0]:.3f}, "
          f"{f['predictor']['ci95'][1]:.3f}], constant velocity {f['constant_velocity']['mean']:.3f} m, "
          f"last position {f['last_position']['mean']:.3f} m -> {out}")
    for g in ("overall", "still", "moving"):
        r = paired["last_position"].get(g)
        if r and "diff_m" in r:
            print(f"  {g} ({r['n']} sessions): predictor − last position {r['diff_m']:+.3f} m "
                  f"[{r['ci95'][0]:+.3f}, {r['ci95'][1]:+.3f}]: {r['verdict']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
