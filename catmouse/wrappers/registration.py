"""Gymnasium ids of the single-agent tasks (:mod:`catmouse.tasks`).

``import catmouse`` registers ``catmouse/<task>`` for every task with one learner — the task's
env config, its learner as the controlled agent and its scripted opponents, through
:class:`catmouse.wrappers.SingleAgentEnv` — so ``gymnasium.make("catmouse/toy_vs_stalker-v0")``
plays exactly the game the benchmark runner trains on (keyword arguments override the env's,
e.g. ``render_mode="rgb_array"``). The tasks are documented in :mod:`catmouse.tasks`.

Episodes end through the env (``max_cycles`` truncation), so no ``TimeLimit`` is added.

A task with two learners (``cat_and_mouse-v0``, ``cat_and_mouse-v1``) has no Gymnasium env:
its id is registered too (:data:`MULTI_LEARNER_IDS`), and ``gymnasium.make`` of it raises
:class:`MultiLearnerTaskError`, which names the PettingZoo and TorchRL calls that make it.

Before env v1 the ids were ``catmouse/ToyVsStalker-v0``, ``ToyVsChaser-v0``, ``DotVsPlayMeow-v0``
and ``CatVsRandomToy-v0``; they played the env's default rewards, not the runner's tasks, and are
gone. Their games are now the tasks ``toy_vs_stalker-v0`` (with that task's rewards),
``toy_vs_chaser-v0``, ``dot_vs_playmeow_cat-v0`` and ``cat_vs_random_toy-v0``.
"""

from __future__ import annotations

import gymnasium as gym

from catmouse.tasks import TASKS

ENTRY_POINT = "catmouse.wrappers.single_agent:SingleAgentEnv"

ENV_IDS = {t.gym_id: t.name for t in TASKS.values() if t.gym_id is not None}
"""Gymnasium id -> task name."""

MULTI_LEARNER_IDS = {f"catmouse/{t.name}": t.name for t in TASKS.values() if t.gym_id is None}
"""``catmouse/<task>`` -> task name, for the tasks with several learners: ``gymnasium.make`` of
one raises :class:`MultiLearnerTaskError`."""


class MultiLearnerTaskError(gym.error.Error):
    """``gymnasium.make`` of a task with several learners: a Gymnasium env controls one agent."""


def multi_learner_task(task: str, **_kwargs):
    """The entry point of :data:`MULTI_LEARNER_IDS`: raises :class:`MultiLearnerTaskError`."""
    learners = TASKS[task].learners
    raise MultiLearnerTaskError(
        f"catmouse/{task} has {len(learners)} learners ({', '.join(learners)}): it is a PettingZoo/TorchRL "
        "task, not a Gymnasium env (which controls one agent). Use "
        f"catmouse.tasks.get_task({task!r}).make_env() (a PettingZoo ParallelEnv) or "
        f"catmouse.torchrl.make_env({task!r}, num_envs) (TorchRL, the 'rl' extra); the single-learner "
        f"Gymnasium ids are {', '.join(sorted(ENV_IDS))}")


def register_envs() -> None:
    """Register :data:`ENV_IDS` and :data:`MULTI_LEARNER_IDS` with Gymnasium (once; later calls do
    nothing)."""
    for env_id, task in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=ENTRY_POINT, kwargs=TASKS[task].gym_kwargs(),
                         disable_env_checker=False)
    for env_id, task in MULTI_LEARNER_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=multi_learner_task, kwargs={"task": task})


register_envs()
