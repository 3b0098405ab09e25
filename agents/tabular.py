"""What the tabular learners share: tables, epsilon-greedy choice, the episode loop, .npz files.

A table is a list of rows, one per state (``Discretize.index`` of the agent's observation), each a
list of 9 Python floats, one per action: row lookups, ``max`` and in-place updates on plain
lists are several times faster than numpy scalar indexing, and the hot loop is all there is.
Tables become float64 arrays only in checkpoints and in ``tables.npz``.

Actions are the env's ``Discrete(9)`` indices (``catmouse.core.rules.DISCRETE_ACTIONS``: each changes
the velocity level by (a_x, a_y) ∈ {−1, 0, 1}²); on a continuous-action task index i is the
movement vector (a_x, a_y) itself, at full speed (capped to v_max), index 4 standing still.
"""

from __future__ import annotations

import random
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from catmouse.learning.qtable import (ACTION_VECTORS, QTablePolicy, discretize_kwargs, epsilon_greedy, greedy,
                             write_q_tables)
from catmouse.core.rules import N_ACTIONS
from catmouse.core.validate import check_number as _check
from catmouse.core.validate import fail, is_int
from catmouse.learning.discretize import Discretize

__all__ = ["TabularConfig", "TabularLearner", "QTablePolicy", "epsilon_greedy", "greedy", "N_ACTIONS",
           "VECTORS", "TABLES_FILE"]

TABLES_FILE = "tables.npz"
VECTORS = ACTION_VECTORS
"""Continuous-action tasks: action index -> movement vector."""


def config_dict(cfg) -> dict:
    d = asdict(cfg)
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def new_table(n_states: int, init: float) -> list:
    return [[init] * N_ACTIONS for _ in range(n_states)]


def rng_state(rng: random.Random) -> list:
    v, internal, gauss = rng.getstate()
    return [v, list(internal), gauss]


def set_rng_state(rng: random.Random, state) -> None:
    rng.setstate((state[0], tuple(state[1]), state[2]))


class TabularLearner:
    """Base of the tabular learners (see ``benchmarks.registry`` for the learner protocol).

    Subclasses set ``Config`` and write ``train(session)``: the hot loop, kept inline (plain
    lists and locals, no per-step calls beyond the env and the discretiser) for speed.
    """

    Config = None
    csv_extras = ("epsilon",)
    extra_tables = ()
    """Names of further per-agent tables a subclass keeps (e.g. visit counts)."""

    def __init__(self, task, config, seed: int):
        config.validate()
        self.task = task
        self.cfg = config
        self.seed = seed
        self.agents = tuple(task.learners)
        env_cfg = task.config
        self.disc = [Discretize(env_cfg, a, **discretize_kwargs(config_dict(config))) for a in self.agents]
        self.n_states = self.disc[0].n
        self.q = [new_table(d.n, float(config.q_init)) for d in self.disc]
        self.rng = random.Random(seed)
        self.continuous = env_cfg.action_mode == "continuous"

    # ------------------------------------------------------------------ protocol
    @classmethod
    def check_task(cls, task) -> None:
        if not task.learners:
            raise ValueError(f"{cls.__name__}: task {task.name} has no learning agent")

    @classmethod
    def default_steps(cls, task) -> int:
        return task.steps

    def scripted_agents(self) -> dict:
        return {}

    def train(self, session) -> None:
        """Whole episodes until ``session.done`` (the loop is each algorithm's own, top to bottom)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        out = {"rng": rng_state(self.rng)}
        for i, a in enumerate(self.agents):
            out[f"q_{a}"] = np.array(self.q[i], dtype=np.float64)
            for name in self.extra_tables:
                out[f"{name}_{a}"] = np.array(getattr(self, name)[i], dtype=np.float64)
        return out

    def load_state_dict(self, state: dict) -> None:
        set_rng_state(self.rng, state["rng"])
        for i, a in enumerate(self.agents):
            self.q[i] = self._table(state, f"q_{a}")
            for name in self.extra_tables:
                getattr(self, name)[i] = self._table(state, f"{name}_{a}")

    def _table(self, state, key):
        arr = np.asarray(state[key], dtype=np.float64)
        if arr.shape != (self.n_states, N_ACTIONS):
            raise ValueError(f"checkpoint table {key} has shape {arr.shape}, expected "
                             f"{(self.n_states, N_ACTIONS)}")
        return arr.tolist()

    def save(self, run_dir) -> Path:
        """``tables.npz``: one (states × 9) float64 Q table per learning agent, self-describing
        (:mod:`catmouse.learning.qtable`: the algorithm, its config, the discretiser and the env config)."""
        return write_q_tables(Path(run_dir) / TABLES_FILE, {a: self.q[i] for i, a in enumerate(self.agents)},
                              self.task.config, config_dict(self.cfg), algo=type(self).__name__,
                              task=self.task.name, seed=self.seed)

    @classmethod
    def load_policy(cls, run_dir, task) -> QTablePolicy:
        return QTablePolicy.load(Path(run_dir) / TABLES_FILE)


@dataclass
class TabularConfig:
    """The fields every tabular learner's config has (``--set name=value``); the learners'
    configs add their own."""

    gamma: float = 0.99
    """Discount factor γ."""
    q_init: float = 0.0
    """Initial value of every Q(s, a)."""
    eval_epsilon: float = 0.0
    """ε of the evaluation policy (0: greedy)."""
    sectors: int = 8
    """Discretiser: direction sectors of the other agent."""
    distance_edges: tuple = (0.4, 1.0, 2.0)
    """Discretiser: distance bin edges (m) of the other agent."""
    obstacle_near: float = 0.3
    """Discretiser: a range sensor under this distance (m) names the nearest obstacle's direction."""

    def validate(self) -> None:
        """Checks of these fields; a ``ValueError`` names the config, the field and the value."""
        owner = type(self).__name__
        _check(owner, "gamma", self.gamma, 0.0, 1.0)
        _check(owner, "eval_epsilon", self.eval_epsilon, 0.0, 1.0)
        _check(owner, "q_init", self.q_init, -1e9, 1e9)
        if not is_int(self.sectors, lo=1):
            fail(owner, "sectors", self.sectors, "must be an integer >= 1")
        _check(owner, "obstacle_near", self.obstacle_near, 0.0, 10.0)
