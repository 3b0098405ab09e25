"""The algorithm registry: ``--algo NAME`` -> a learner class, imported only when used.

Adding an algorithm (a TorchRL PPO, say) is one entry in :data:`ALGORITHMS` and a module under
``agents/`` that defines a class following the protocol below; the runner's core does not change.

The learner protocol
--------------------
``Learner(task, config, seed)`` with

* ``Config`` (class attribute): a dataclass, one documented field per argument, with
  ``validate()`` raising ``ValueError`` that names the field and the value. ``--set k=v`` on the
  command line overrides a field.
* ``check_task(task)`` (classmethod): raise ``ValueError`` when the algorithm cannot run `task`.
* ``default_steps(task)`` (classmethod): the training budget when ``--steps`` is not given.
* ``scripted_agents()``: agent -> (behaviour, params) that the learner adds to the task's scripted
  agents (``scripted`` uses it for its toy; ``{}`` for learners).
* ``train(session)``: run whole episodes until ``session.done``; after each episode call
  ``session.end_episode(extras)`` with the values of ``csv_extras`` (it takes the episode's
  figures from the recorder around the stepper, logs the row, draws the progress bar, writes
  checkpoints and tells when to stop). ``session.stepper`` is what to step,
  ``session.env_seed(k)`` the seed of episode k, ``session.steps`` the env steps so far. A
  learner imports nothing from ``benchmarks``: the session is all it sees of the runner.
* ``state_dict() -> dict`` / ``load_state_dict(d)``: everything needed to continue exactly
  (arrays as numpy, the rest JSON-able), for checkpoints and ``--resume``.
* ``save(run_dir)``: the final policy artefacts; ``load_policy(run_dir, task)`` (classmethod):
  an evaluation policy rebuilt from those files, with ``reset(seed)`` and ``act(obs) -> actions``
  for the task's learners.
* ``csv_extras``: names of extra per-episode columns the learner passes to ``end_episode``.
* ``run_name(config)`` (optional, static): the run folder's name when ``--name`` is not given
  (default: the algorithm's name; ``scripted`` gives ``scripted_<toy>``).

Batched learners (``batched = True``: the deep-RL baselines) train on many worlds at once
instead of the stepper. ``env = session.make_env(num_envs)`` gives the task's native TorchRL env
(:mod:`catmouse.torchrl`), seeded by the run's seed, or on ``--resume`` restored from the
checkpoint mid-episode (its ``reset()`` then returns the restored observations). After each batch
of ``frames`` env steps (all worlds together) and its update the learner calls
``session.end_batch(frames, extras)``: the session logs the episodes that ended in the batch
(``episodes.csv``; ``extras`` as above, the batch's values), counts the frames, draws the
progress bar and, when one is due, checkpoints the learner's ``state_dict`` and the env's worlds
(``env.snapshot()``), then gives the env a fresh Space (``env.refresh()``), which is what a
resumed run starts from: so a resumed run equals an uninterrupted one. The final evaluation is
the same as for every learner: ``load_policy`` on the single pymunk env, on held-out seeds.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class AlgoEntry:
    name: str
    module: str
    cls: str
    summary: str

    def load(self):
        return getattr(importlib.import_module(self.module), self.cls)


ALGORITHMS = {e.name: e for e in (
    AlgoEntry("qlearning", "agents.qlearning", "QLearning",
              "tabular Q-learning, Game of Cat and Mouse §3.3, epsilon-greedy with a decay, every learner independent"),
    AlgoEntry("mc_control", "agents.mc_control", "MCControl",
              "every-visit Monte Carlo control, epsilon-soft (0.1), gamma 0.99: the authors' code (main.py)"),
    AlgoEntry("ppo", "agents.ppo", "PPO",
              "PPO (clip, GAE) with PlayMeow's network on the batched env: the toy against the task's scripted cat"),
    AlgoEntry("ippo", "agents.ppo", "IPPO",
              "independent PPO: cat and toy each learn with their own actor and critic (cat_and_mouse-v0)"),
    AlgoEntry("mappo", "agents.ppo", "MAPPO",
              "PPO with centralised critics on the global state: cat and toy both learn (cat_and_mouse-v0)"),
    AlgoEntry("dqn", "agents.dqn", "DQN",
              "DQN (replay, target network) on the discrete tasks: the paper's neural net on top of Q-learning"),
    AlgoEntry("bc", "agents.bc", "BC",
              "behavioural cloning of the toy from demonstrations (--set demos=DIR), PlayMeow's phase 1"),
    AlgoEntry("bc_ppo", "agents.bc_ppo", "BCPPO",
              "behavioural cloning (--set demos=DIR), then PPO fine-tuning from the cloned actor, critic warmed up"),
    AlgoEntry("scripted", "agents.scripted", "Scripted",
              "a scripted toy from catmouse.behaviours (--set toy=random_walk|still|circle|figure8|run_away)"),
)}


def get_algorithm(name: str):
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; known algorithms: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name].load()
