"""The benchmark's tasks and its seed protocol.

The tasks themselves — their env configs, learners and scripted agents, and their versions —
are :mod:`catmouse.tasks`, the one registry (the Gymnasium ids ``catmouse/<task>`` come from it
too). Here: which env seeds a run's training and evaluation episodes use. Episode ``k`` of a
training run with seed ``s`` resets the env with :func:`train_env_seed` ``(s, k)``; the final
evaluation uses :func:`eval_env_seeds` ``(s, n)``, a disjoint range (held out: no training
episode ever sees those layouts and spawn points).
"""

from __future__ import annotations

from catmouse.tasks import TASKS, Task, get_task

__all__ = ["TASKS", "Task", "get_task", "train_env_seed", "eval_env_seeds",
           "TRAIN_SEED_STRIDE", "EVAL_SEED_BASE"]

TRAIN_SEED_STRIDE = 1_000_000
"""Training episode k of seed s uses env seed s * TRAIN_SEED_STRIDE + k (k < TRAIN_SEED_STRIDE)."""
EVAL_SEED_BASE = 2_000_000_000
"""Evaluation episode i of seed s uses env seed EVAL_SEED_BASE + s * 1000 + i: never a training seed."""


def train_env_seed(seed: int, episode: int) -> int:
    if episode >= TRAIN_SEED_STRIDE:
        raise ValueError(f"episode={episode}: at most {TRAIN_SEED_STRIDE} training episodes per run")
    return seed * TRAIN_SEED_STRIDE + episode


def eval_env_seeds(seed: int, n: int) -> list:
    if n > 1000:
        raise ValueError(f"eval episodes={n}: at most 1000")
    return [EVAL_SEED_BASE + seed * 1000 + i for i in range(n)]
