"""One benchmark run — (task, algorithm, seed) — from an empty folder to its evaluation.

The run folder ``<out>/<task>/<algo>/seed_<n>/`` (``<algo>`` is ``--name`` when given) holds:

``config.json``
    ``run``: everything that defines the result (the task and its full env config, the
    algorithm and its config, the seed, the step budget, the evaluation episodes): a folder whose
    ``run`` differs from the command line's is "another config"; ``task_description``;
    ``provenance``: git commit (and whether the tree was dirty), package versions, Python, the
    command line, the start time; ``resumed``: one entry per ``--resume``.
``episodes.csv``
    one row per training episode: ``episode, steps`` (env steps at its end), ``length,
    duration_s, return_<agent>`` (every agent), ``end_reason, bumps, prohibited, catches,
    engaged_fraction`` and the learner's extras (``epsilon``), as measured by the recorder
    around the stepper. Definitions: ``catmouse.core.metrics``.
``checkpoints/step_<steps>.npz``
    the learner's state (tables, RNG state) and the counters, at episode boundaries every
    ``checkpoint_every`` steps, at the start, on Ctrl-C and at the end (the last two kept); a
    batched learner's between its batches, with the state of its env's worlds (``env_state``,
    ``catmouse.envs.batched.BatchEnv.snapshot``), and not when it is stopped (it resumes from its last
    regular checkpoint, where an uninterrupted run gave its worlds a fresh Space too).
    ``--resume`` continues from the newest checkpoint that reads back whole; a damaged newer one
    (unreadable, truncated, another run's content) is skipped with a
    :class:`DamagedCheckpointWarning` and recorded in ``config.json``'s ``resumed`` entry.
``tables.npz`` (tabular) / the learner's policy files
    the final policy, which the evaluation reloads.
``eval_curve.csv``
    the learning curve from periodic evaluation: every ``--eval-every`` env steps (default: the
    checkpoint interval; none for scripted and bc) the current policy on held-out env seeds of
    its own (10 episodes a point, a batched learner's 5, fewer on a small budget), as
    :mod:`~benchmarks.experiment.curve` describes; it does not change training.
``eval.json``
    the final evaluation on held-out env seeds (every metric with its 95 % interval, every
    episode) and the learning curve in 20 step bins. Written last: its presence marks a finished run.
``curves.png``
    Game of Cat and Mouse's Figures 2 and 3 for this run.
``timing.json``
    wall time, env steps per second and the process's peak resident memory so far
    (``peak_rss_mib``) of each training segment (not part of the result). Each
    checkpoint holds its segment's time so far, so a run killed after a checkpoint resumes with
    the time up to it (written here when it resumes).

Determinism: episode k resets the env with ``train_env_seed(seed, k)`` and the learner's RNG is
seeded with ``seed``; a checkpoint holds the learner's whole state at an episode boundary, so a
run resumed from any checkpoint ends bit-identical to an uninterrupted one.

Every file is written atomically (``benchmarks.io``). ``episodes.csv`` is rewritten with each
checkpoint (rows are kept in memory in between), so it never holds fewer rows than the latest
checkpoint; on resume the rows after the checkpoint are dropped and played again.

The rooms: :mod:`~benchmarks.experiment.spec` (what a run is, checked before anything is
written), :mod:`~benchmarks.experiment.rows` (``episodes.csv``), :mod:`~benchmarks.experiment.session`
(what a learner's ``train`` sees) and :mod:`~benchmarks.experiment.run` (the stages).
"""

from benchmarks.experiment.curve import CURVE_FILE, EvalCurve, curve_env_seeds, read_curve
from benchmarks.experiment.rows import _digits, csv_columns, csv_row, format_rows, parse_rows
from benchmarks.experiment.run import Run, _Never, run_one
from benchmarks.experiment.session import Session
from benchmarks.experiment.spec import (CKPT_DIR, DOT_ONLY, PACKAGES, DamagedCheckpointWarning, Prepared,
                                        RunError, RunSpec, _Damaged, batch_frames, build_config, checkpoints,
                                        comparable, latest_checkpoint, normalise, parse_value,
                                        prepare, provenance)

__all__ = ["CKPT_DIR", "CURVE_FILE", "DOT_ONLY", "PACKAGES", "DamagedCheckpointWarning", "EvalCurve",
           "Prepared", "Run", "RunError", "RunSpec", "Session", "batch_frames", "build_config", "checkpoints",
           "comparable", "csv_columns", "csv_row", "curve_env_seeds", "format_rows", "latest_checkpoint",
           "normalise", "parse_rows", "parse_value", "prepare", "provenance", "read_curve", "run_one"]
