"""Q-table policies: the self-describing file a tabular learner saves, and the player that reads it.

Whoever plays a learned toy — the benchmark's evaluation, the turret — needs only this module,
numpy and the env's observation code: not the learners, not the runner.

The file (``tables.npz``, written atomically) holds one float64 array per learning agent, named
by the agent, of shape (states, ``N_ACTIONS``): row ``Discretize.index(obs)``, column the action.
Its ``meta`` entry is JSON:

``format``, ``version``
    ``"catmouse.qtable"``, 1 (the format's name, not a module path).
``agents``
    the agents with a table, in order.
``n_actions``, ``continuous``
    9; on a continuous-action env, action index i is the movement vector ``DISCRETE_ACTIONS[i]``
    at full speed (:data:`ACTION_VECTORS`), else it is the env's discrete action i.
``config``
    the learner's arguments; the discretiser's are ``sectors``, ``distance_edges`` and
    ``obstacle_near``, and ``eval_epsilon`` the evaluation's ε (0: greedy).
``env_config``
    the env config the tables were learned in (:func:`catmouse.core.config.jsonable`), so that the
    observations they index can be rebuilt anywhere.

Files from before version 1 (no ``format``), and the runner's checkpoints (``checkpoints/step_*.npz``,
tables under ``state__q_<agent>``), carry no env config: :func:`read_q_tables` then reads it from
the ``config.json`` of the run folder they sit in (``run.task.env_config`` and ``run.algo_config``).
"""

from __future__ import annotations

import json
import random
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from catmouse.core.config import EnvConfig, config_from_jsonable, jsonable
from catmouse.data.atomic import write_npz_atomic
from catmouse.core.rules import DISCRETE_ACTIONS, N_ACTIONS
from catmouse.learning.discretize import Discretize

FORMAT, VERSION = "catmouse.qtable", 1
ACTION_VECTORS = tuple(np.array(a, dtype=np.float32) for a in DISCRETE_ACTIONS)
"""Continuous-action envs: action index -> movement vector."""


def discretize_kwargs(cfg: dict) -> dict:
    """The ``Discretize`` arguments in a learner's config dict."""
    return {"sectors": int(cfg["sectors"]), "distance_edges": tuple(float(e) for e in cfg["distance_edges"]),
            "obstacle_near": float(cfg["obstacle_near"])}


def greedy(row: list, rnd) -> int:
    """argmax of a row, ties broken uniformly at random with ``rnd()`` (a float in [0, 1))."""
    m = max(row)
    if row.count(m) == 1:
        return row.index(m)
    ties = [i for i, v in enumerate(row) if v == m]
    return ties[int(rnd() * len(ties))]


def epsilon_greedy(row: list, eps: float, rnd) -> int:
    if rnd() < eps:
        return int(rnd() * N_ACTIONS)
    return greedy(row, rnd)


def write_q_tables(path, tables: dict, env_config: EnvConfig, config: dict, **extra) -> Path:
    """Write `tables` (agent -> (states, N_ACTIONS) array) with their meta (see the module)."""
    meta = {"format": FORMAT, "version": VERSION, "agents": list(tables), "n_actions": N_ACTIONS,
            "continuous": env_config.action_mode == "continuous", "config": config,
            "env_config": jsonable(env_config), **extra}
    arrays = {a: np.asarray(t, dtype=np.float64) for a, t in tables.items()}
    return write_npz_atomic(path, meta=np.array(json.dumps(meta)), **arrays)


@dataclass
class QTables:
    """What :func:`read_q_tables` found."""

    tables: dict
    """agent -> (states, N_ACTIONS) float64 array."""
    env_config: EnvConfig
    discretize: dict
    """The ``Discretize`` arguments."""
    eval_epsilon: float
    meta: dict
    """The file's meta (for a checkpoint: the run's algorithm and its config)."""
    path: Path


def read_q_tables(path) -> QTables:
    """The tables of a Q-table file (or of a run's checkpoint), checked against their discretiser.

    Every problem — no such file, not a Q-table file, no env config to be found, a table of the
    wrong shape or with non-finite values — is a ``ValueError`` that names the file and says which.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    checkpoint = path.parent.name == "checkpoints"
    prefix = "state__q_" if checkpoint else ""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if checkpoint:
                arrays = {k[len(prefix):]: z[k] for k in z.files if k.startswith(prefix)}
            else:
                arrays = {a: z[a] for a in meta.get("agents", [])}
    except (OSError, ValueError, KeyError) as e:
        raise ValueError(f"{path}: not a Q-table file ({type(e).__name__}: {e})") from None
    if not arrays:
        raise ValueError(f"{path}: holds no Q tables")
    if meta.get("format") == FORMAT:
        env_config, cfg = config_from_jsonable(meta["env_config"]), meta["config"]
    else:  # an older tables.npz, or a checkpoint: the run folder's config.json has the rest
        run_dir = path.parent.parent if checkpoint else path.parent
        cfg_path = run_dir / "config.json"
        try:
            run = json.loads(cfg_path.read_text())["run"]
            env_config, cfg = config_from_jsonable(run["task"]["env_config"]), run["algo_config"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ValueError(f"{path} carries no env config, and {cfg_path} does not give one "
                             f"(run.task.env_config, run.algo_config): {type(e).__name__}: {e}") from None
        meta = dict(meta, config=cfg, task=run["task"].get("name"), seed=run.get("seed"))
        meta.setdefault("algo", run.get("algo"))  # older files name the learner's class; checkpoints nothing
    try:
        kw = discretize_kwargs(cfg)
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{path}: the discretiser's arguments are incomplete "
                         f"({type(e).__name__}: {e})") from None
    for agent, table in arrays.items():
        n = Discretize(env_config, agent, **kw).n
        if table.shape != (n, N_ACTIONS):
            raise ValueError(f"{path}: the Q table for {agent} has shape {table.shape}, but its discretiser "
                             f"({kw}) has {n} states x {N_ACTIONS} actions")
        if not np.isfinite(table).all():
            raise ValueError(f"{path}: the Q table for {agent} has non-finite values")
    return QTables({a: np.asarray(t, dtype=np.float64) for a, t in arrays.items()}, env_config, kw,
                   float(cfg.get("eval_epsilon", 0.0)), meta, path)


class QTablePolicy:
    """Greedy (or ``eval_epsilon``-greedy) play from Q tables: ``reset(seed)``, ``act(obs)``.

    ``act`` takes the env's observation dict and returns the actions of the agents with a table;
    ties between equal values are broken at random by the policy's own RNG, reseeded by ``reset``.
    """

    def __init__(self, env_config: EnvConfig, tables: dict, discretize: dict, eval_epsilon: float = 0.0):
        self.agents = tuple(tables)
        self.disc = {a: Discretize(env_config, a, **discretize) for a in self.agents}
        for a, t in tables.items():
            if t.shape != (self.disc[a].n, N_ACTIONS):
                raise ValueError(f"Q table for {a} has shape {t.shape}, expected "
                                 f"{(self.disc[a].n, N_ACTIONS)}")
        self.tables = {a: np.asarray(t).tolist() for a, t in tables.items()}
        self.eps = eval_epsilon
        self.values = ACTION_VECTORS if env_config.action_mode == "continuous" else range(N_ACTIONS)
        self.rng = random.Random(0)

    @classmethod
    def load(cls, path) -> "QTablePolicy":
        """The policy of a Q-table file, in the env config it names."""
        q = read_q_tables(path)
        return cls(q.env_config, q.tables, q.discretize, q.eval_epsilon)

    def scripted_agents(self) -> dict:
        return {}

    def reset(self, seed: int) -> None:
        self.rng.seed(seed)

    def act(self, obs: dict) -> dict:
        rnd = self.rng.random
        return {a: self.values[epsilon_greedy(self.tables[a][self.disc[a].index(obs[a])], self.eps, rnd)]
                for a in self.agents}
