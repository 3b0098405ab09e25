"""Behavioural cloning of a toy from demonstrations (PlayMeow's phase 1): ``python -m benchmarks.run --algo bc``.

The demonstrations are session logs (``python -m catmouse.demo --record DIR``, by a person or
``--expert NAME``), given as ``--set demos=DIR``. A session log holds positions and actions, not
observations, so each session is **replayed** on the task's env: the recorded start
(:func:`catmouse.record.replay_reset`), the recorded cat (``ReplayCat``, actions mode) and the
toy's recorded actions. The env is deterministic, so the replay is the session; it is checked
step by step (the toy where the log has it, else a ``ValueError`` naming the session and the
step), and each step gives one pair (the toy's observation, its action). A session recorded with
another env config (beyond its length, ``max_cycles``) is an error naming the field.

The toy's network is PlayMeow's actor (:func:`agents.nets.build_actor`: hidden 128, 256, 128,
ReLU), the one PPO trains, so ``--algo bc_ppo`` can start from it. Continuous actions: the mean
squared error between ``tanh(loc)`` and the demonstrated action (the policy's scale is left as it
starts); discrete: cross-entropy on the logits. PlayMeow's settings: minibatches of 32, Adam lr
1e-3, ×0.1 when the validation loss has not improved for ``plateau_patience`` epochs, early
stopping after ``patience`` (10) epochs without improvement, keeping the best epoch's weights.
The validation sessions are ``val_fraction`` of the sessions (``catmouse.data.holdout_split``,
by session, never by step). Every random draw comes from generators seeded by the run's seed.

Env steps: cloning uses none. The runner's budget (``default_steps``: 10,000) is spent afterwards
playing the cloned policy on the task's env (seeded training episodes, no learning), so that
``episodes.csv`` and the curves show what the clone does; ``bc_history.json`` holds the epochs.
The evaluation is the runner's, on held-out seeds, with the deterministic policy (the tanh'd
mean action; the most likely discrete one).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from agents.nets import (ActorPolicy, build_actor, check_hidden, check_number, pack_state, seeded_init, task_shapes,
                         unpack_state, write_policy)

DEMO_STEPS = 10_000
"""Env steps the runner spends playing the cloned policy after cloning (see the module docstring)."""


@dataclass
class BCConfig:
    """Arguments of behavioural cloning (``--set name=value``)."""

    demos: str = ""
    """Folder of demonstration session logs (required): ``python -m catmouse.demo --record DIR``."""
    val_fraction: float = 0.2
    """Fraction of the sessions kept for validation (early stopping), by session."""
    batch_size: int = 32
    lr: float = 1e-3
    """Adam's learning rate at the start."""
    lr_factor: float = 0.1
    """The learning rate is multiplied by this on a validation plateau."""
    plateau_patience: int = 5
    """Epochs without a better validation loss before the learning rate drops."""
    patience: int = 10
    """Epochs without a better validation loss before cloning stops (the best epoch is kept)."""
    max_epochs: int = 200
    hidden: tuple = (128, 256, 128)
    """Hidden layer sizes of the actor (PlayMeow's network)."""
    activation: str = "relu"
    threads: int = 2
    """``torch.set_num_threads`` for cloning."""

    def validate(self) -> None:
        o = type(self).__name__
        if not isinstance(self.demos, str) or not self.demos:
            raise ValueError(f"{o}.demos={self.demos!r}: give the folder of demonstrations, --set demos=DIR "
                             "(python -m catmouse.demo --record DIR --expert NAME --seeds ... records them)")
        check_number(o, "val_fraction", self.val_fraction, 0.0, 0.9, lo_open=True)
        check_number(o, "batch_size", self.batch_size, 1, 1 << 20, integer=True)
        check_number(o, "lr", self.lr, 0.0, 1.0, lo_open=True)
        check_number(o, "lr_factor", self.lr_factor, 0.0, 1.0, lo_open=True)
        check_number(o, "plateau_patience", self.plateau_patience, 1, 10_000, integer=True)
        check_number(o, "patience", self.patience, 1, 10_000, integer=True)
        check_number(o, "max_epochs", self.max_epochs, 1, 100_000, integer=True)
        check_hidden(o, self.hidden, self.activation)
        check_number(o, "threads", self.threads, 1, 1024, integer=True)


@dataclass
class Demonstrations:
    """Every step of the demonstrations: the toy's observation, its action, and the session's index."""

    obs: np.ndarray
    actions: np.ndarray
    session: np.ndarray
    names: list


def _config_differences(a, b, prefix="") -> list:
    from dataclasses import fields, is_dataclass
    out = []
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if is_dataclass(x) and is_dataclass(y):
            out += _config_differences(x, y, f"{prefix}{f.name}.")
        elif x != y:
            out.append(f"{prefix}{f.name}: {x!r} in the session, {y!r} in the task")
    return out


def replay_session(task, log) -> tuple:
    """(observations, actions) of the toy at every step of session `log`, by replaying it on the
    task's env (see the module docstring)."""
    from catmouse.behaviours import ReplayCat, ScriptedDriver
    from catmouse.config import config_from_jsonable
    from catmouse.env import parallel_env
    from catmouse.record import action_columns, replay_reset

    where = str(log.path)
    if "env_config" not in log.meta:
        raise ValueError(f"{where}: the sidecar has no env_config (not recorded by catmouse.record / catmouse.demo)")
    cfg = config_from_jsonable(log.meta["env_config"])
    diff = _config_differences(replace(cfg, max_cycles=task.config.max_cycles, render_mode=None),
                               replace(task.config, render_mode=None))
    if diff:
        raise ValueError(f"{where}: recorded with another env config than task {task.name}'s: " + "; ".join(diff[:4]))
    toy, cats = task.learners[0], list(cfg.cats)
    if list(task.scripted) != cats:
        raise ValueError(f"task {task.name}: behavioural cloning needs every cat scripted and the toy learning")
    env = parallel_env(replace(cfg, render_mode=None))
    driver = ScriptedDriver(env, {c: ReplayCat(env.config, c, log=log, mode="actions") for c in cats})
    obs, _ = driver.reset(**replay_reset(log))
    cols = action_columns([toy], cfg.action_mode)
    acts = np.stack([log.column(c) for c in cols], axis=1)
    xs, ys = log.column(f"{toy}_x"), log.column(f"{toy}_y")
    m = cfg.substeps
    n_steps = int(log.meta.get("steps", (log.n_rows - 1) // m))
    ti = env.possible_agents.index(toy)
    O, A = [], []
    for k in range(n_steps):
        a = acts[k * m + 1]
        action = int(a[0]) if cfg.action_mode == "discrete" else a.astype(np.float32)
        O.append(np.asarray(obs[toy], dtype=np.float32))
        A.append(a[0] if cfg.action_mode == "discrete" else a)
        obs, *_ = driver.step({toy: action})
        end = (k + 1) * m
        if (env.world.x[ti], env.world.y[ti]) != (xs[end], ys[end]):
            raise ValueError(f"{where}: the replay leaves the recorded path at step {k + 1} (the toy at "
                             f"({env.world.x[ti]:.6f}, {env.world.y[ti]:.6f}), the log at ({xs[end]:.6f}, "
                             f"{ys[end]:.6f})): not a session of this env")
        if not env.agents:
            break
    return np.asarray(O, dtype=np.float32), np.asarray(A)


def load_demonstrations(task, folder) -> Demonstrations:
    """Every session log in `folder` (sorted by name), replayed (:func:`replay_session`)."""
    from catmouse.data import read_session

    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"demos={str(folder)!r}: no such folder")
    paths = sorted(p for p in folder.glob("*.csv") if p.with_suffix(".json").exists())
    if len(paths) < 2:
        raise ValueError(f"demos={str(folder)!r}: {len(paths)} session log(s) there; cloning needs at least 2 "
                         "(one to validate on)")
    obs, acts, sess = [], [], []
    for i, p in enumerate(paths):
        o, a = replay_session(task, read_session(p))
        obs.append(o)
        acts.append(a)
        sess.append(np.full(len(o), i))
    return Demonstrations(np.concatenate(obs), np.concatenate(acts), np.concatenate(sess), [p.name for p in paths])


def cloning_loss(net, obs, actions, continuous: bool) -> torch.Tensor:
    """Mean squared error of tanh(loc) (continuous) or cross-entropy of the logits (discrete)."""
    if continuous:
        loc, _ = net(obs)
        return ((torch.tanh(loc) - actions) ** 2).mean()
    return torch.nn.functional.cross_entropy(net(obs), actions)


def clone(net, demos: Demonstrations, train_sessions, val_sessions, cfg: BCConfig, continuous: bool,
          seed: int) -> list:
    """Train `net` in place on the steps of `train_sessions`, early-stopped on `val_sessions`;
    returns one dict per epoch (losses, learning rate)."""
    tr = np.isin(demos.session, train_sessions)
    va = np.isin(demos.session, val_sessions)
    dtype = torch.float32 if continuous else torch.int64
    X, y = torch.as_tensor(demos.obs[tr]), torch.as_tensor(demos.actions[tr], dtype=dtype)
    Xv, yv = torch.as_tensor(demos.obs[va]), torch.as_tensor(demos.actions[va], dtype=dtype)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=cfg.lr_factor, patience=cfg.plateau_patience)
    g = torch.Generator().manual_seed(seed)
    best, best_state, since, history = math.inf, None, 0, []
    for epoch in range(1, cfg.max_epochs + 1):
        net.train()
        order = torch.randperm(len(X), generator=g)
        total = 0.0
        for i in range(0, len(X), cfg.batch_size):
            idx = order[i:i + cfg.batch_size]
            loss = cloning_loss(net, X[idx], y[idx], continuous)
            if not torch.isfinite(loss):
                raise FloatingPointError(f"behavioural cloning: loss {loss.item()} at epoch {epoch}")
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        net.eval()
        with torch.no_grad():
            val = cloning_loss(net, Xv, yv, continuous).item()
        sched.step(val)
        history.append({"epoch": epoch, "train_loss": total / len(X), "val_loss": val,
                        "lr": opt.param_groups[0]["lr"]})
        if val < best:
            best, since = val, 0
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
        else:
            since += 1
            if since >= cfg.patience:
                break
    net.load_state_dict(best_state)
    net.eval()
    return history


class BC:
    """Behavioural cloning through the runner (see the module docstring)."""

    Config = BCConfig
    csv_extras = ("bc_val_loss",)

    @classmethod
    def check_task(cls, task) -> None:
        if len(task.learners) != 1 or task.learners[0] != "mouse_0":
            raise ValueError(f"behavioural cloning clones the toy; task {task.name} has learners {task.learners}")

    @classmethod
    def default_steps(cls, task) -> int:
        return DEMO_STEPS

    def scripted_agents(self) -> dict:
        return {}

    def __init__(self, task, config: BCConfig, seed: int):
        config.validate()
        self.task, self.cfg, self.seed = task, config, seed
        self.shapes = task_shapes(task)
        (self.group,) = self.shapes.groups
        self.agent = self.shapes.agents[self.group]
        self.net = seeded_init(seed, lambda: build_actor(self.shapes.obs_dim[self.group], self.shapes.continuous,
                                                         config.hidden, config.activation))
        self.history = []
        self.sessions = {}
        self.policy = None

    def fit(self) -> list:
        """Load the demonstrations and clone them (no env steps); returns the epochs' history."""
        from catmouse.data import holdout_split

        demos = load_demonstrations(self.task, self.cfg.demos)
        ids = list(range(len(demos.names)))
        train, val = holdout_split(ids, self.cfg.val_fraction, self.seed)
        torch.set_num_threads(self.cfg.threads)
        self.history = clone(self.net, demos, train, val, self.cfg, self.shapes.continuous, self.seed)
        self.sessions = {"train": [demos.names[i] for i in train], "val": [demos.names[i] for i in val],
                         "steps": int(len(demos.obs))}
        return self.history

    def train(self, session) -> None:
        if not self.history:
            self.fit()
        self.policy = ActorPolicy({self.group: self.net}, {self.group: self.agent}, self.shapes.continuous)
        val = min(h["val_loss"] for h in self.history)
        while not session.done:
            seed = session.env_seed(session.episodes)
            self.policy.reset(seed)
            obs, _ = session.stepper.reset(seed=seed)
            while True:
                obs, _, term, trunc, _ = session.stepper.step(self.policy.act(obs))
                if term[self.agent] or trunc[self.agent]:
                    break
            session.end_episode((val,))

    def state_dict(self) -> dict:
        return pack_state({"net": self.net.state_dict()},
                          {"history": json.loads(json.dumps(self.history)), "sessions": self.sessions})

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(unpack_state(state)["net"])
        self.history = list(state["history"])
        self.sessions = dict(state["sessions"])

    def save(self, run_dir):
        """``policy.pt``/``policy.json`` (as PPO's: :class:`agents.nets.ActorPolicy` loads them) and
        ``bc_history.json`` (the epochs and the sessions)."""
        s = self.shapes
        from catmouse.data.atomic import write_json_atomic
        write_json_atomic(Path(run_dir) / "bc_history.json", {"epochs": self.history, "sessions": self.sessions})
        return write_policy(run_dir, {self.group: self.net},
                            {"algo": type(self).__name__, "task": self.task.name, "seed": self.seed,
                             "continuous": s.continuous, "agents": s.agents, "obs_dim": s.obs_dim,
                             "hidden": list(self.cfg.hidden), "activation": self.cfg.activation,
                             "config": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self.cfg).items()}})

    @classmethod
    def load_policy(cls, run_dir, task) -> ActorPolicy:
        """The cloned actor, deterministic (the tanh'd mean action; the most likely discrete one)."""
        return ActorPolicy.load(run_dir)
