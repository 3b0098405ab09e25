"""The cat-motion predictor, trained and measured: ``python -m benchmarks.predict``.

PlayMeow §IV-F2: predict the cat's position 5 steps (1 s at 5 Hz) ahead from a 10-step window,
and compare with two guesses, the last position and constant velocity, on sessions never seen
in training. The steps:

1. **Sessions.** ``--sessions DIR``: every session log in DIR (the simulator's, the turret's,
   PlayMeow's imports). By default the task's scripted cat (``playmeow_dot-v1``: the stalking
   cat) is recorded against every scripted toy, ``--per-toy`` seeds each (seeds 0, 1, …), into a
   temporary folder that is removed afterwards.
2. **Splits by session** (``catmouse.data``): 20 % held out, 5-fold cross-validation on the rest.
3. **Training**, one model per fold (``catmouse.learning.predictor``: PlayMeow's network and settings, early
   stopping on the fold's validation sessions; features: the cat's and the dot's x, y, vx, vy,
   ax, ay, scaled on the fold's training sessions).
4. **Measure** on the held-out sessions: the error in metres 1 s ahead of each fold's model and of
   the two guesses; each figure is the mean over held-out sessions of the session's mean error,
   with a 95 % Student-t interval across sessions.

Writes into ``--out`` (default ``runs/predictor``; ``results/predictor`` with ``--reference``):
``metrics.json`` (the figures, the command, the sessions), ``predictor.pt`` (the fold model with
the best validation loss: ``catmouse.learning.predictor.load_predictor``, ``PredictedCat(model=...)``) and
``predictor.png`` (errors and learning curves).
"""

from __future__ import annotations

import argparse
from dataclasses import asdict
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.experiment import provenance
from benchmarks.io import SCRATCH, check_output, write_figure_atomic, write_json_atomic
from benchmarks.metrics import mean_ci
from catmouse.behaviours import SCRIPTED_CATS, SCRIPTED_TOYS
from catmouse.data import (ProcessingConfig, build_dataset, holdout_split, kfold_by_session, make_windows,
                           read_session, session_features)
from catmouse.learning.predictor import PredictorTraining, errors_m, guesses, save_predictor, train_predictor
from catmouse.record import record_session
from catmouse.tasks import get_task


def record_sessions(task_name: str, toys, per_toy: int, folder: Path) -> list:
    """The task's scripted cat against each toy, `per_toy` seeds each, recorded and read back."""
    task = get_task(task_name)
    env = task.make_env()
    ((cat_agent, (cat_name, cat_params)),) = task.scripted.items()
    logs = []
    for toy in toys:
        for seed in range(per_toy):
            cat = SCRIPTED_CATS[cat_name](env.config, cat_agent, **cat_params)
            path = folder / f"{toy}_seed{seed}"
            record_session(env, {cat_agent: cat, "mouse_0": SCRIPTED_TOYS[toy](env.config)}, path, seed=seed,
                           meta={"demonstrator": f"expert:{toy}", "task": task_name})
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


def plot(path: Path, figures: dict, histories: list) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    names = ["last_position", "constant_velocity", "predictor"]
    means = [figures[n]["mean"] for n in names]
    err = np.array([[m - figures[n]["ci95"][0] for n, m in zip(names, means)],
                    [figures[n]["ci95"][1] - m for n, m in zip(names, means)]])
    a.bar(["last position", "constant velocity", "predictor"], means, yerr=err, capsize=6,
          color=["#bbbbbb", "#999999", "#d95f02"])
    a.set_ylabel("error 1 s ahead on held-out sessions (m)")
    a.set_title("cat position, 1 s ahead")
    for k, h in enumerate(histories):
        b.plot([r["epoch"] for r in h], [r["val_loss"] for r in h], label=f"fold {k}")
    b.set_xlabel("epoch")
    b.set_ylabel("validation loss (scaled MSE)")
    b.set_yscale("log")
    b.legend()
    b.set_title("training, one model per fold")
    fig.tight_layout()
    write_figure_atomic(path, fig, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.predict",
                                 description="Train PlayMeow's cat-motion predictor (1 s ahead) by session-level "
                                 "cross-validation and measure it on held-out sessions against the last-position "
                                 "and constant-velocity guesses.",
                                 epilog="Steps and outputs: see the module docstring (benchmarks/predict.py).")
    ap.add_argument("--sessions", type=Path, help="session logs to learn from (default: record the task's cat)")
    ap.add_argument("--task", default="playmeow_dot-v1", help="task whose scripted cat is recorded")
    ap.add_argument("--toys", nargs="+", default=sorted(SCRIPTED_TOYS), choices=sorted(SCRIPTED_TOYS),
                    help="the scripted toys the cat is recorded against")
    ap.add_argument("--per-toy", type=int, default=16, help="sessions recorded per toy (seeds 0, 1, ...)")
    ap.add_argument("--folds", type=int, default=5, help="cross-validation folds")
    ap.add_argument("--holdout", type=float, default=0.2, help="fraction of sessions held out")
    ap.add_argument("--max-epochs", type=int, default=200, help="epochs at most per fold (early stopping)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the splits and of training")
    ap.add_argument("--out", type=Path, help="output folder (default runs/predictor)")
    ap.add_argument("--reference", action="store_true", help="allow --out inside results/ (results/predictor)")
    args = ap.parse_args(argv)
    if args.per_toy < 1 or args.folds < 2 or not 0 < args.holdout < 1 or args.max_epochs < 1:
        ap.error("--per-toy >= 1, --folds >= 2, 0 < --holdout < 1 and --max-epochs >= 1 are needed")
    out = args.out or SCRATCH / "predictor"
    try:
        check_output(out, args.reference)
        get_task(args.task)
    except ValueError as e:
        ap.error(str(e))
    t0 = time.perf_counter()
    command = ["python", "-m", "benchmarks.predict", *(argv if argv is not None else sys.argv[1:])]
    made_by = provenance(command)  # the commit, at the start
    try:
        if args.sessions:
            logs = read_sessions(args.sessions)
        else:
            with tempfile.TemporaryDirectory() as tmp:
                logs = record_sessions(args.task, args.toys, args.per_toy, Path(tmp))
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    cfg = ProcessingConfig(toy="mouse_0")
    ids = list(range(len(logs)))
    train_ids, hold_ids = holdout_split(ids, args.holdout, args.seed)
    if len(train_ids) < args.folds:
        print(f"error: {len(train_ids)} training sessions for {args.folds} folds", file=sys.stderr)
        return 2
    training = PredictorTraining(max_epochs=args.max_epochs, seed=args.seed)
    folds, histories, best = [], [], None
    try:
        held_windows = session_windows(logs, hold_ids, cfg)  # the same for every fold: only the scaler differs
        datasets = [(tr, va, build_dataset(logs, tr, va, hold_ids, cfg))
                    for tr, va in kfold_by_session(train_ids, args.folds, args.seed)]
    except ValueError as e:  # a session too short for a window, a gap, a non-finite value
        print(f"error: {e}", file=sys.stderr)
        return 2
    for k, (tr, va, ds) in enumerate(datasets):
        model, hist = train_predictor(ds, training)
        histories.append(hist)
        val = min(r["val_loss"] for r in hist)
        errs = per_session_errors(model, ds, held_windows, cfg)
        folds.append({"fold": k, "train_sessions": len(tr), "val_sessions": len(va), "epochs": len(hist),
                      "val_loss": val, "windows": {"train": len(ds.train[0]), "val": len(ds.val[0])},
                      "holdout_error_m": {n: float(np.mean(v)) for n, v in errs.items()}})
        print(f"fold {k}: {len(hist)} epochs, validation loss {val:.5f}; held-out error 1 s ahead: "
              + ", ".join(f"{n} {np.mean(v):.3f} m" for n, v in errs.items()), flush=True)
        if best is None or val < best[0]:
            best = (val, k, model, ds, errs)
    _, k_best, model, ds, errs = best
    figures = {n: mean_ci(v) for n, v in errs.items()}
    figures["predictor_over_folds"] = mean_ci([f["holdout_error_m"]["predictor"] for f in folds])
    Path(out).mkdir(parents=True, exist_ok=True)
    info = {"command": command, "fold": k_best, "task": args.task, "git_commit": made_by["git_commit"]}
    save_predictor(Path(out) / "predictor.pt", model, ds, info)
    sessions = [str(log.path.name) if log.path else str(i) for i, log in enumerate(logs)]
    write_json_atomic(Path(out) / "metrics.json", {
        "command": info["command"], "provenance": made_by, "horizon_s": cfg.horizon / cfg.rate_hz,
        "processing": asdict(cfg),
        "sessions": len(logs), "holdout_sessions": [sessions[i] for i in hold_ids],
        "holdout_error_m": figures, "best_fold": k_best, "folds": folds,
        "seconds": round(time.perf_counter() - t0, 1)})
    plot(Path(out) / "predictor.png", figures, histories)
    f = figures
    print(f"held-out error 1 s ahead ({len(hold_ids)} sessions, fold {k_best}'s model): predictor "
          f"{f['predictor']['mean']:.3f} m [{f['predictor']['ci95'][0]:.3f}, {f['predictor']['ci95'][1]:.3f}], "
          f"constant velocity {f['constant_velocity']['mean']:.3f} m, last position "
          f"{f['last_position']['mean']:.3f} m -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
