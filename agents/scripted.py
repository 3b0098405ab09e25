"""A scripted toy as a baseline: ``--algo scripted`` (``--set toy=random_walk``).

The toy follows one of ``catmouse.behaviours.SCRIPTED_TOYS`` (``still``, ``random_walk``,
``circle``, ``figure8``, ``run_away``: the "programmed behaviours" both papers compare against)
against the task's scripted cat. Nothing learns; "training" plays ``--steps`` env steps of
episodes so that ``episodes.csv`` and ``curves.png`` give the baseline's level as a flat reference
curve, then the evaluation plays the same held-out seeds as every other algorithm.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from catmouse.data.atomic import write_json_atomic

POLICY_FILE = "scripted.json"


@dataclass
class ScriptedConfig:
    """Arguments of the scripted toy (``--set name=value``)."""

    toy: str = "random_walk"
    """Behaviour name in ``catmouse.behaviours.SCRIPTED_TOYS``."""
    params: dict = field(default_factory=dict)
    """Keyword arguments of the behaviour (``--set 'params={"speed": 0.5}'``)."""

    def validate(self) -> None:
        if not isinstance(self.toy, str):
            raise ValueError(f"ScriptedConfig.toy={self.toy!r}: must be a behaviour name")
        if not isinstance(self.params, dict):
            raise ValueError(f"ScriptedConfig.params={self.params!r}: must be a dict of keyword arguments")
        try:
            from catmouse.behaviours import SCRIPTED_TOYS
        except ImportError:
            return  # the task's own check reports the missing package
        if self.toy not in SCRIPTED_TOYS:
            raise ValueError(f"ScriptedConfig.toy={self.toy!r}: must be one of {sorted(SCRIPTED_TOYS)}")


class Scripted:
    Config = ScriptedConfig
    csv_extras = ()

    def __init__(self, task, config, seed: int):
        config.validate()
        self.task, self.cfg, self.seed = task, config, seed

    @classmethod
    def check_task(cls, task) -> None:
        if tuple(task.learners) != ("mouse_0",) or not task.scripted:
            raise ValueError(f"scripted: task {task.name} has learners {list(task.learners)}; the scripted "
                             "baseline replaces a learning toy against a scripted cat (e.g. "
                             "toy_vs_stalker-v0)")

    @staticmethod
    def run_name(config) -> str:
        """The run folder's name: ``scripted_<toy>``, so the scripted toys sit side by side."""
        return f"scripted_{config.toy}"

    @classmethod
    def default_steps(cls, task) -> int:
        return min(task.steps, 50_000)

    def scripted_agents(self) -> dict:
        return {"mouse_0": (self.cfg.toy, dict(self.cfg.params))}

    def train(self, session) -> None:
        stepper = session.stepper
        while not session.done:
            stepper.reset(seed=session.env_seed(session.episodes))
            while True:
                _, _, term, trunc, _ = stepper.step({})
                if term["mouse_0"] or trunc["mouse_0"]:
                    break
            session.end_steps()

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass

    def save(self, run_dir) -> Path:
        return write_json_atomic(Path(run_dir) / POLICY_FILE, {"toy": self.cfg.toy,
                                                               "params": self.cfg.params})

    @classmethod
    def load_policy(cls, run_dir, task) -> "ScriptedPolicy":
        return ScriptedPolicy(json.loads((Path(run_dir) / POLICY_FILE).read_text()))


class ScriptedPolicy:
    """The evaluation policy: the driver plays the scripted toy; there is nothing to choose."""

    def __init__(self, spec: dict):
        self.spec = spec

    def scripted_agents(self) -> dict:
        return {"mouse_0": (self.spec["toy"], dict(self.spec["params"]))}

    def reset(self, seed: int) -> None:
        pass

    def act(self, obs: dict) -> dict:
        return {}


