"""Behavioural cloning, then PPO from the cloned weights: ``python -m benchmarks.run --algo bc_ppo``.

PlayMeow's progression, phase 1 then phase 3: the toy's actor is first cloned from the
demonstrations (``--set demos=DIR``; :mod:`agents.bc`, the same network PPO trains, with BC's
settings under ``bc_*``), then PPO (:mod:`agents.ppo`, every PPO argument as for ``--algo ppo``)
fine-tunes it on the batched env. Two things keep the fine-tuning from wrecking the clone:

* **The policy's noise.** Cloning fits the mean action only. Before PPO starts, the actor's
  scale head is set to a state-independent ``initial_scale`` (the Gaussian's standard deviation
  before the tanh); PPO then learns the scale as usual. The default, 1.0, is about where PPO from
  scratch starts: the clone moves the mean, and PPO explores as much as it would alone. A
  narrower start (0.3) keeps the sampled actions near the clone's but explores less, and on
  ``playmeow_dot-v1`` it learned more slowly than PPO from scratch, 1.0 faster
  (``results/playmeow_dot-v1/NOTES.md``).
* **The value head's warm-up.** The critic starts untrained, and its first advantages would be
  noise that pushes the actor away from the clone. The first ``warmup_batches`` batches therefore
  update the critic alone (the actor's loss is computed and logged but not followed); they are
  env steps like any other, counted in the budget and the curves.

Cloning uses no env steps, so the learning curve against env steps starts at the clone. The
budget defaults to PPO's on the task. ``bc_history.json`` holds the cloning epochs.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

try:
    import torch
    from tensordict.nn import NormalParamExtractor
except ModuleNotFoundError as _e:  # without the 'rl' extra
    from catmouse.core.extras import missing_rl
    raise missing_rl(__name__, _e) from _e

from agents.bc import BCConfig, check_demonstrations, clone, load_demonstrations
from agents.nets import check_number
from agents.ppo import DEFAULT_STEPS, PPO, PPOConfig


@dataclass
class BCPPOConfig(PPOConfig):
    """PPO's arguments, and those of the cloning before it."""

    demos: str = ""
    """Folder of demonstration session logs (required): ``python -m catmouse.demo --record DIR``."""
    bc_val_fraction: float = 0.2
    """Fraction of the demonstration sessions kept to early-stop the cloning (one clone: PPO
    fine-tunes one actor)."""
    bc_batch_size: int = 32
    """Cloning: demonstration steps per gradient step (BC's batch_size)."""
    bc_lr: float = 1e-3
    """Cloning: Adam's learning rate at the start (BC's lr)."""
    bc_patience: int = 10
    """Cloning: epochs without a better validation loss before it stops (BC's patience)."""
    bc_max_epochs: int = 200
    """Cloning: at most this many epochs (BC's max_epochs)."""
    initial_scale: float = 1.0
    """Standard deviation (before the tanh) of the cloned policy's actions when PPO starts."""
    warmup_batches: int = 10
    """Batches at the start of PPO that train the critic alone."""

    def validate(self) -> None:
        super().validate()
        self.bc_config().validate()
        o = type(self).__name__
        check_number(o, "initial_scale", self.initial_scale, 0.0, 10.0, lo_open=True)
        check_number(o, "warmup_batches", self.warmup_batches, 0, 1 << 20, integer=True)

    def bc_config(self) -> BCConfig:
        return BCConfig(demos=self.demos, batch_size=self.bc_batch_size,
                        lr=self.bc_lr, patience=self.bc_patience, max_epochs=self.bc_max_epochs,
                        hidden=self.hidden, activation=self.activation, threads=self.threads)


def set_scale(actor_net, scale: float) -> None:
    """Make the scale half of a continuous actor's output the constant `scale`: zero weights and
    the bias that :class:`NormalParamExtractor` maps to `scale` (found by bisection)."""
    last = [m for m in actor_net.modules() if isinstance(m, torch.nn.Linear)][-1]
    half = last.out_features // 2
    ext = NormalParamExtractor()
    lo, hi = -30.0, 30.0
    for _ in range(80):
        mid = (lo + hi) / 2
        if float(ext(torch.tensor([0.0, mid]))[1]) < scale:
            lo = mid
        else:
            hi = mid
    with torch.no_grad():
        last.weight[half:] = 0.0
        last.bias[half:] = (lo + hi) / 2


class BCPPO(PPO):
    """BC, then PPO (see the module docstring)."""

    Config = BCPPOConfig

    @classmethod
    def check_task(cls, task) -> None:
        super().check_task(task)
        if list(task.learners) != ["mouse_0"]:
            raise ValueError(f"bc_ppo clones the toy; task {task.name} has learners {list(task.learners)}")

    @classmethod
    def check_run(cls, task, config: BCPPOConfig) -> None:
        """The demonstrations replay on `task` (`config` is validated)."""
        check_demonstrations(task, config.demos, config.bc_val_fraction)

    @classmethod
    def default_steps(cls, task) -> int:
        return DEFAULT_STEPS.get(task.name, task.steps)

    def __init__(self, task, config: BCPPOConfig, seed: int):
        super().__init__(task, config, seed)
        self.bc_history = []
        self.bc_sessions = {}

    def clone_demonstrations(self) -> None:
        """Phase 1: the toy's actor cloned from the demonstrations, its scale set."""
        from catmouse.data import holdout_split

        (g,) = self.groups
        bc = self.cfg.bc_config()
        demos = load_demonstrations(self.task, bc.demos)
        train, val = holdout_split(list(range(len(demos.names))), self.cfg.bc_val_fraction, self.seed)
        self.bc_history = clone(self.actor_nets[g], demos, train, val, bc, self.shapes.continuous, self.seed)
        self.bc_sessions = {"train": [demos.names[i] for i in train], "val": [demos.names[i] for i in val],
                            "steps": int(len(demos.obs))}
        if self.shapes.continuous:
            set_scale(self.actor_nets[g], self.cfg.initial_scale)
        torch.set_num_threads(self.cfg.threads)

    def train(self, session) -> None:
        if not self.bc_history:
            self.clone_demonstrations()
        c = self.cfg
        env = session.make_env(c.num_envs)
        td = env.reset()
        try:
            while not session.done:
                batch, td = self.collect(env, td, session.collected)
                extras = self.update(batch, session.steps, session.total_steps,
                                     critic_only=self.updates < c.warmup_batches)
                session.end_steps(extras)
        finally:
            env.close()

    def state_dict(self) -> dict:
        state = super().state_dict()
        state["bc"] = json.loads(json.dumps({"history": self.bc_history, "sessions": self.bc_sessions}))
        return state

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.bc_history = list(state["bc"]["history"])
        self.bc_sessions = dict(state["bc"]["sessions"])

    def save(self, run_dir):
        from catmouse.data.atomic import write_json_atomic
        write_json_atomic(Path(run_dir) / "bc_history.json", {"epochs": self.bc_history,
                                                              "sessions": self.bc_sessions})
        return super().save(run_dir)
