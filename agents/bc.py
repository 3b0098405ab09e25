"""Behavioural cloning of a toy from demonstrations (PlayMeow's phase 1):
``python -m benchmarks.run --algo bc``.

The demonstrations are session logs (``python -m catmouse.demo --record DIR``, by a person or
``--expert NAME``), given as ``--set demos=DIR``. A session log holds positions and actions, not
observations, so each session is **replayed** on the task's env: the recorded start
(:func:`catmouse.record.replay_reset`), the recorded cat (``ReplayCat``, actions mode) and the
toy's recorded actions. The env is deterministic, so the replay is the session; it is checked
step by step (the toy where the log has it, else a ``ValueError`` naming the session and the
step), and each step gives one pair (the toy's observation, its action). Where the log has the
actions the demonstrator *meant* to play (``mouse_0_intended_*``: an expert recorded with
injected noise, ``python -m catmouse.demo --expert NAME --noise SIGMA``, DART), those are the
targets, and the played ones only drive the replay. A session recorded with
another env config (beyond its length, ``max_cycles``) is an error naming the field.

The toy's network is PlayMeow's actor (:func:`agents.nets.build_actor`: hidden 128, 256, 128,
ReLU), the one PPO trains, so ``--algo bc_ppo`` can start from it. Continuous actions: the mean
squared error between ``tanh(loc)`` and the demonstrated action (the policy's scale is left as it
starts); discrete: cross-entropy on the logits. PlayMeow's settings: minibatches of 32, Adam lr
1e-3, ×0.1 when the validation loss has not improved for ``plateau_patience`` epochs, early
stopping after ``patience`` (10) epochs without improvement, keeping the best epoch's weights.

Splits by session, never by step (``catmouse.data``): ``holdout_fraction`` (20 %) of the sessions
are held out of all cloning; the rest are cut into ``folds`` (5) for cross-validation, and one
clone is trained per fold, early-stopped on its fold. The policy is the **ensemble** of the fold
clones (:class:`BCPolicy`: the mean of their actions; the most voted discrete one), and their
disagreement is its confidence. ``bc_history.json`` holds every fold's epochs, the
cross-validation losses and the held-out loss of each clone and of the ensemble. Every random
draw comes from generators seeded by the run's seed.

Env steps: cloning uses none. The runner's budget (``default_steps``: 10,000) is spent afterwards
playing the policy on the task's env (seeded training episodes, no learning), so that
``episodes.csv`` and the curves show what the clone does. With ``--set expert=NAME`` those
episodes follow **PlayMeow's progressive responsibility protocol** (§IV-E) with that scripted toy
as the human (:class:`Responsibility`): the expert plays at first while the clone only watches,
then the clone takes the steps where its fold clones agree, more of them as the budget goes on,
and at last it plays on its own, the expert stepping in when the cat's engagement declines. The
share of steps the clone played is the ``autonomous`` column of ``episodes.csv`` and is plotted in
``responsibility.png``. The evaluation is the runner's, on held-out seeds, with the ensemble alone.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
try:
    import torch
except ModuleNotFoundError as _e:  # without the 'rl' extra
    from catmouse.core.extras import missing_rl
    raise missing_rl(__name__, _e) from _e

from agents.nets import (N_DISCRETE, build_actor, check_hidden, check_number, pack_state, policy_config,
                         read_policy, seeded_init, task_shapes, unpack_state, write_policy)
from catmouse.learning.supervised import EarlyStopping, train_early_stopping

DEMO_STEPS = 10_000
"""Env steps the runner spends playing the cloned policy after cloning (see the module docstring)."""


@dataclass
class BCConfig(EarlyStopping):
    """Arguments of behavioural cloning (``--set name=value``): PlayMeow's training settings
    (:class:`catmouse.learning.supervised.EarlyStopping`: ``batch_size``, ``lr``, ``lr_factor``,
    ``plateau_patience``, ``patience``, ``max_epochs``) and these."""

    demos: str = ""
    """Folder of demonstration session logs (required): ``python -m catmouse.demo --record DIR``."""
    holdout_fraction: float = 0.2
    """Fraction of the sessions held out of all cloning (their loss is reported), by session."""
    folds: int = 5
    """Cross-validation folds of the other sessions: one clone per fold, early-stopped on it."""
    hidden: tuple = (128, 256, 128)
    """Hidden layer sizes of the actor (PlayMeow's network)."""
    activation: str = "relu"
    """Activation after each hidden layer: relu, tanh or elu."""
    threads: int = 2
    """``torch.set_num_threads`` for cloning."""
    expert: str = ""
    """A scripted toy (``catmouse.behaviours.SCRIPTED_TOYS``) standing in for the human of the
    progressive responsibility protocol during the runner's episodes; empty: the clone plays alone."""
    observe_fraction: float = 0.2
    """Protocol phase 1: the first this fraction of the budget, the expert plays every step."""
    autonomy_fraction: float = 0.7
    """Protocol phase 2 ends here: until then the clone takes the steps where its disagreement is
    below a threshold rising from 0 to the 90th percentile of the held-out steps' disagreement."""
    disengaged_s: float = 3.0
    """Protocol phase 3: the expert steps in when the cat has not been engaged for this long..."""
    intervention_s: float = 2.0
    """... and plays for this long."""

    def validate(self) -> None:
        o = type(self).__name__
        if not isinstance(self.demos, str) or not self.demos:
            raise ValueError(f"{o}.demos={self.demos!r}: give the folder of demonstrations, --set demos=DIR "
                             "(python -m catmouse.demo --record DIR --expert NAME --seeds ... records them)")
        if not Path(self.demos).is_dir():
            raise ValueError(f"{o}.demos={self.demos!r}: no such folder")
        check_number(o, "holdout_fraction", self.holdout_fraction, 0.0, 0.9, lo_open=True)
        check_number(o, "folds", self.folds, 2, 100, integer=True)
        if self.expert:
            from catmouse.behaviours import SCRIPTED_TOYS
            if self.expert not in SCRIPTED_TOYS:
                raise ValueError(f"{o}.expert={self.expert!r}: not a scripted toy; one of "
                                 f"{sorted(SCRIPTED_TOYS)}")
        check_number(o, "observe_fraction", self.observe_fraction, 0.0, 1.0)
        check_number(o, "autonomy_fraction", self.autonomy_fraction, self.observe_fraction, 1.0)
        check_number(o, "disengaged_s", self.disengaged_s, 0.0, 1e6, lo_open=True)
        check_number(o, "intervention_s", self.intervention_s, 0.0, 1e6)
        self.check(o)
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
    from catmouse.core.config import config_from_jsonable
    from catmouse.env import parallel_env
    from catmouse.record import action_columns, intended_columns, replay_reset

    where = str(log.path)
    if "env_config" not in log.meta:
        raise ValueError(f"{where}: the sidecar has no env_config (not recorded by catmouse.record / "
                         "catmouse.demo)")
    cfg = config_from_jsonable(log.meta["env_config"])
    diff = _config_differences(replace(cfg, max_cycles=task.config.max_cycles, render_mode=None),
                               replace(task.config, render_mode=None))
    if diff:
        raise ValueError(f"{where}: recorded with another env config than task "
                         f"{task.name}'s: " + "; ".join(diff[:4]))
    toy, cats = task.learners[0], list(cfg.cats)
    if list(task.scripted) != cats:
        raise ValueError(f"task {task.name}: behavioural cloning needs every cat scripted and "
                         "the toy learning")
    env = parallel_env(replace(cfg, render_mode=None))
    driver = ScriptedDriver(env, {c: ReplayCat(env.config, c, log=log, mode="actions") for c in cats})
    obs, _ = driver.reset(**replay_reset(log))
    cols = action_columns([toy], cfg.action_mode)
    acts = np.stack([log.column(c) for c in cols], axis=1)
    wanted = intended_columns([toy], cfg.action_mode)
    labels = (np.stack([log.column(c) for c in wanted], axis=1) if all(c in log.columns for c in wanted)
              else acts)
    xs, ys = log.column(f"{toy}_x"), log.column(f"{toy}_y")
    m = cfg.substeps
    n_steps = int(log.meta.get("steps", (log.n_rows - 1) // m))
    ti = env.possible_agents.index(toy)
    O, A = [], []
    for k in range(n_steps):
        a, label = acts[k * m + 1], labels[k * m + 1]
        action = int(a[0]) if cfg.action_mode == "discrete" else a.astype(np.float32)
        O.append(np.asarray(obs[toy], dtype=np.float32))
        A.append(label[0] if cfg.action_mode == "discrete" else label)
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
        raise ValueError(f"demos={str(folder)!r}: {len(paths)} session log(s) there; cloning "
                         "needs at least 2 (one to validate on)")
    obs, acts, sess = [], [], []
    for i, p in enumerate(paths):
        o, a = replay_session(task, read_session(p))
        obs.append(o)
        acts.append(a)
        sess.append(np.full(len(o), i))
    return Demonstrations(np.concatenate(obs), np.concatenate(acts), np.concatenate(sess),
                          [p.name for p in paths])


def _check_folds(folder, n_pool: int, folds: int) -> None:
    if n_pool < folds:
        raise ValueError(f"demos={str(folder)!r}: {n_pool} sessions left after the hold-out, fewer than "
                         f"folds={folds}")


def check_demonstrations(task, folder, holdout_fraction: float, folds: int = 1) -> None:
    """Raise ``ValueError`` unless every session log in `folder` replays on `task` (what
    :func:`load_demonstrations` does) and at least `folds` sessions are left after holding out
    `holdout_fraction` of them: a runner's check before a run folder is made."""
    from catmouse.data import holdout_split

    demos = load_demonstrations(task, folder)
    pool, _ = holdout_split(len(demos.names), holdout_fraction)  # how many are held out: not the seed's
    _check_folds(folder, len(pool), folds)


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
    return train_early_stopping(net, lambda m, xb, yb: cloning_loss(m, xb, yb, continuous), X, y,
                                lambda m: cloning_loss(m, Xv, yv, continuous).item(), cfg, seed,
                                "behavioural cloning")


class BCPolicy:
    """The fold clones as one policy: ``act(obs)`` gives the mean of their actions (continuous) or
    the action most of them pick (discrete); :meth:`decide` also says how much they differ. It acts
    one way only (no ``both_actions``): a continuous clone learns the mean action (the squared error
    of tanh(loc)), never a spread to sample from, and the discrete ones vote."""

    kind = "deterministic"

    def __init__(self, nets: list, agent: str, continuous: bool):
        self.nets, self.agent, self.continuous = nets, agent, continuous

    @classmethod
    def load(cls, run_dir) -> "BCPolicy":
        states, cfg = read_policy(run_dir)
        ((group, agent),) = cfg["agents"].items()
        nets = []
        for k in range(cfg["ensemble"]):
            net = build_actor(cfg["obs_dim"][group], cfg["continuous"],
                              tuple(cfg["hidden"]), cfg["activation"])
            net.load_state_dict(states[f"{group}.{k}"])
            nets.append(net.eval())
        return cls(nets, agent, cfg["continuous"])

    def scripted_agents(self) -> dict:
        return {}

    def reset(self, seed: int) -> None:
        pass

    @torch.no_grad()
    def proposals(self, obs) -> np.ndarray:
        """Every clone's action for one observation: (K, 2) in [-1, 1], or (K,) indices."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(1, -1)
        if self.continuous:
            return np.stack([torch.tanh(net(x)[0][0]).numpy() for net in self.nets])
        return np.array([int(net(x)[0].argmax()) for net in self.nets])

    def decide(self, obs) -> tuple:
        """(the ensemble's action, the clones' disagreement): the mean over axes of the standard
        deviation of their actions, or the share of clones not voting for the action."""
        p = self.proposals(obs)
        if self.continuous:
            return p.mean(axis=0).astype(np.float32), float(p.std(axis=0).mean())
        votes = np.bincount(p, minlength=N_DISCRETE)
        a = int(votes.argmax())
        return a, 1.0 - votes[a] / len(p)

    def act(self, obs: dict) -> dict:
        return {self.agent: self.decide(obs[self.agent])[0]}


class Responsibility:
    """PlayMeow's progressive responsibility protocol (§IV-E) over the runner's budget of `total`
    env steps, with a scripted `expert` standing in for the human (see :class:`BCConfig`'s
    ``observe_fraction`` … ``intervention_s``): :meth:`choose` says who plays a step."""

    def __init__(self, cfg: BCConfig, total: int, reference: float, control_hz: float):
        self.cfg, self.total, self.reference = cfg, total, reference
        self.quiet_steps = int(round(cfg.disengaged_s * control_hz))
        self.help_steps = int(round(cfg.intervention_s * control_hz))
        self.reset()

    def reset(self) -> None:
        self.disengaged = 0
        self.helping = 0

    def threshold(self, steps: int) -> float:
        """The disagreement below which the clone plays, at `steps` of the budget (phase 2)."""
        c = self.cfg
        f = steps / max(1, self.total)
        if f < c.observe_fraction:
            return -1.0
        if f >= c.autonomy_fraction:
            return float("inf")
        return (self.reference * (f - c.observe_fraction)
                / max(1e-12, c.autonomy_fraction - c.observe_fraction))

    def choose(self, steps: int, disagreement: float, engaged: bool) -> bool:
        """True: the clone plays this step; False: the expert does."""
        self.disengaged = 0 if engaged else self.disengaged + 1
        tau = self.threshold(steps)
        if tau == float("inf"):  # phase 3: the expert steps in when the engagement declines
            if self.helping > 0:
                self.helping -= 1
                return False
            if self.disengaged >= self.quiet_steps and self.help_steps > 0:
                self.helping = self.help_steps - 1
                self.disengaged = 0
                return False
            return True
        return disagreement <= tau


class BC:
    """Behavioural cloning through the runner (see the module docstring)."""

    Config = BCConfig
    csv_extras = ("bc_val_loss", "autonomous")
    """Per episode: the cross-validation loss of the clones, and the share of steps they played."""

    @classmethod
    def check_task(cls, task) -> None:
        if len(task.learners) != 1 or task.learners[0] != "mouse_0":
            raise ValueError(f"behavioural cloning clones the toy; task {task.name} has learners "
                             f"{task.learners}")

    @classmethod
    def check_run(cls, task, config: BCConfig) -> None:
        """The demonstrations replay on `task` and leave enough sessions for the folds (`config`
        is validated)."""
        check_demonstrations(task, config.demos, config.holdout_fraction, config.folds)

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
        self.nets = [seeded_init(seed * 1000 + k, lambda: build_actor(
            self.shapes.obs_dim[self.group], self.shapes.continuous, config.hidden, config.activation))
            for k in range(config.folds)]
        self.report = {}
        self.budget = None
        """The runner's env steps, for the protocol's figure (set by :meth:`train`)."""

    def fit(self) -> dict:
        """Load the demonstrations and clone them, one clone per fold (no env steps); returns the
        report written to ``bc_history.json``."""
        from catmouse.data import holdout_split, kfold_by_session

        cfg = self.cfg
        torch.set_num_threads(cfg.threads)
        demos = load_demonstrations(self.task, cfg.demos)
        names = demos.names
        pool, held = holdout_split(list(range(len(names))), cfg.holdout_fraction, self.seed)
        _check_folds(cfg.demos, len(pool), cfg.folds)
        folds = []
        for k, (tr, va) in enumerate(kfold_by_session(pool, cfg.folds, self.seed)):
            hist = clone(self.nets[k], demos, tr, va, cfg, self.shapes.continuous, self.seed * 1000 + k)
            folds.append({"fold": k, "train": [names[i] for i in tr], "val": [names[i] for i in va],
                          "val_loss": min(h["val_loss"] for h in hist), "epochs": hist})
        mask = np.isin(demos.session, held)
        acts, dis = zip(*(self.policy().decide(o) for o in demos.obs[mask]))  # the ensemble's, step by step
        with torch.no_grad():
            X = torch.as_tensor(demos.obs[mask])
            y = torch.as_tensor(demos.actions[mask],
                                dtype=torch.float32 if self.shapes.continuous else torch.int64)
            held_loss = [cloning_loss(net, X, y, self.shapes.continuous).item() for net in self.nets]
        if self.shapes.continuous:
            ensemble = float(((np.stack(acts) - demos.actions[mask]) ** 2).mean())
        else:
            ensemble = float(np.mean(np.array(acts) != demos.actions[mask]))
        self.report = {"sessions": len(names), "steps": int(len(demos.obs)),
                       "holdout": [names[i] for i in held],
                       "cv_val_loss": float(np.mean([f["val_loss"] for f in folds])),
                       "holdout_loss": held_loss, "holdout_loss_ensemble": ensemble,
                       "ensemble_metric": "mse" if self.shapes.continuous else "error rate",
                       "disagreement_p90": float(np.quantile(dis, 0.9)), "folds": folds}
        return self.report

    def policy(self) -> BCPolicy:
        return BCPolicy(self.nets, self.agent, self.shapes.continuous)

    def train(self, session) -> None:
        if not self.report:
            self.fit()
        cfg = self.cfg
        policy = self.policy()
        env = session.env
        self.budget = session.total_steps
        protocol = expert = None
        if cfg.expert:
            from catmouse.behaviours import SCRIPTED_TOYS
            protocol = Responsibility(cfg, self.budget, self.report["disagreement_p90"],
                                      env.config.control_hz)
            expert = SCRIPTED_TOYS[cfg.expert](env.config, self.agent)
        while not session.done:
            seed = session.env_seed(session.episodes)
            obs, _ = session.stepper.reset(seed=seed)
            if protocol is not None:
                protocol.reset()
                expert.reset(np.random.default_rng(seed))
            mine = steps = 0
            while True:
                action, dis = policy.decide(obs[self.agent])
                clone_plays = True
                if protocol is not None:
                    expert_action = expert.act(env.world)  # the expert follows every step, played or not
                    clone_plays = protocol.choose(session.steps + steps, dis, any(env.world.engaged))
                    if not clone_plays:
                        action = expert_action
                mine += clone_plays
                steps += 1
                obs, _, term, trunc, _ = session.stepper.step({self.agent: action})
                if term[self.agent] or trunc[self.agent]:
                    break
            session.end_steps((self.report["cv_val_loss"], mine / steps))

    def state_dict(self) -> dict:
        return pack_state({f"net{k}": net.state_dict() for k, net in enumerate(self.nets)},
                          {"report": json.loads(json.dumps(self.report))})

    def load_state_dict(self, state: dict) -> None:
        nets = unpack_state(state)
        for k, net in enumerate(self.nets):
            net.load_state_dict(nets[f"net{k}"])
        self.report = dict(state["report"])

    def save(self, run_dir):
        """``policy.pt``/``policy.json`` (the fold clones: :class:`BCPolicy` loads them) and
        ``bc_history.json`` (the report of :meth:`fit`); ``responsibility.png`` with an expert."""
        from catmouse.data.atomic import write_json_atomic

        write_json_atomic(Path(run_dir) / "bc_history.json", self.report)
        if self.cfg.expert:
            plot_responsibility(Path(run_dir), self.cfg, self.budget)
        return write_policy(run_dir, {f"{self.group}.{k}": net for k, net in enumerate(self.nets)},
                            policy_config(self, ensemble=len(self.nets)))

    @classmethod
    def load_policy(cls, run_dir, task) -> BCPolicy:
        """The fold clones as one deterministic policy (:class:`BCPolicy`)."""
        return BCPolicy.load(run_dir)


def plot_responsibility(run_dir: Path, cfg: BCConfig, budget: int | None = None) -> None:
    """``responsibility.png``: the share of steps the clone played in each episode of the run,
    against env steps (at the episode's end), with the protocol's phases over the `budget`."""
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from catmouse.data.atomic import write_bytes_atomic

    rows = list(csv.DictReader((run_dir / "episodes.csv").open()))
    if not rows:
        return
    steps = np.array([float(r["steps"]) for r in rows])
    share = np.array([float(r["autonomous"]) for r in rows])
    total = budget or max(steps.max(), 1.0)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(steps, share, ".-", color="#d95f02")
    for f, label, y in ((0.0, "expert plays", 1.04),
                        (cfg.observe_fraction, "clone takes its confident steps", 0.96),
                        (cfg.autonomy_fraction, "clone plays, expert steps in", 1.04)):
        ax.axvline(f * total, color="grey", ls="--")
        ax.text(f * total, y, " " + label, fontsize=8)
    ax.set_ylim(-0.02, 1.1)
    ax.set_xlabel("env steps")
    ax.set_ylabel("share of steps the clone played")
    ax.set_title(f"progressive responsibility, expert {cfg.expert}")
    fig.tight_layout()
    import io
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_bytes_atomic(run_dir / "responsibility.png", buf.getvalue())
