"""DQN on the batched TorchRL env, discrete tasks only: ``python -m benchmarks.run --algo dqn``.

Game of Cat and Mouse's "neural net on top of Q-learning": every learning group (cat and toy on
``cat_and_mouse-v0``, the toy alone against the task's scripted cat) has its own Q-network
over its own observation and learns independently from its own reward, as the tabular
Q-learner does (``agents.qlearning``), with a replay buffer and a target network (Mnih et al.
2015; CleanRL's ``dqn.py``, read top to bottom).

The loop: collect ``rollout_len`` steps of ``num_envs`` envs with ε-greedy actions (ε falls
linearly from ``eps_start`` to ``eps_end`` over the first ``eps_decay`` fraction of the budget,
set before each batch), add the transitions to a TorchRL ``ReplayBuffer`` (``LazyTensorStorage``,
uniform ``RandomSampler``), and, once it holds ``learning_starts`` transitions, take
``updates_per_batch`` Adam steps on minibatches of ``batch_size``, for each group

    loss = Huber(Q(s, a), r + γ · (1 − terminated) · Q_target(s′, argmax_a′ Q(s′, a′)))

(double DQN; plain DQN takes max_a′ Q_target(s′, a′) with ``double_dqn=False``). An episode cut at
the time limit bootstraps from its last observation. The target networks copy the online ones
every ``target_update`` gradient steps. The learning rate falls linearly from ``lr`` to ``lr_end``
over the budget. Network: PlayMeow's hidden layers 128, 256, 128 with ReLU, 9 outputs (one Q value
per action).

Randomness (exploration, replay sampling) comes from the learner's own ``torch.Generator``,
seeded by the run's seed; a checkpoint holds the networks, the optimiser, the replay buffer and
the generator, and continues a run bit for bit. Every loss, gradient and parameter is checked
for NaN/inf as in ``agents.ppo``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
try:
    import torch
    from torch import nn
    from torchrl.data import LazyTensorStorage, ReplayBuffer
    from torchrl.data.replay_buffers.samplers import RandomSampler
except ModuleNotFoundError as _e:  # without the 'rl' extra
    from catmouse.core.extras import missing_rl
    raise missing_rl(__name__, _e) from _e

from agents.nets import (N_DISCRETE, ActorPolicy, check_hidden, check_losses, check_number, check_params,
                         clip_and_check_grads, lr_at, mlp, numpy_rng_state, pack_state, policy_config,
                         seeded_init, task_shapes, unpack_state, write_policy)


DEFAULT_STEPS = {"cat_and_mouse-v0": 1_000_000}
"""DQN's training budgets (env steps) where they differ from the task's (2M on ``cat_and_mouse-v0``,
sized for the tabular learners): 1M, about 3.5 minutes a seed here (4,600–5,700 frames/s with two
runs at once), the budget of the deep-RL reference runs of that task."""


@dataclass
class DQNConfig:
    """Arguments of DQN (``--set name=value``)."""

    num_envs: int = 64
    """Envs stepped at once."""
    rollout_len: int = 16
    """Steps of every env per batch (a batch is num_envs * rollout_len frames)."""
    buffer_size: int = 100_000
    """Transitions the replay buffer keeps (the oldest go first)."""
    batch_size: int = 256
    """Transitions per gradient step."""
    updates_per_batch: int = 16
    """Gradient steps after each batch of frames (4 sampled transitions per frame by default)."""
    learning_starts: int = 5_000
    """Transitions in the buffer before the first gradient step."""
    target_update: int = 500
    """Gradient steps between copies of the online networks into the target networks."""
    double_dqn: bool = True
    """Double DQN: the online network picks the next action, the target network values it."""
    hidden: tuple = (128, 256, 128)
    """Hidden layer sizes of every Q-network (PlayMeow's network)."""
    activation: str = "relu"
    """Activation after each hidden layer: relu, tanh or elu."""
    gamma: float = 0.99
    """Discount factor γ."""
    lr: float = 1e-3
    """Adam's learning rate at the start."""
    lr_end: float = 1e-4
    """Learning rate at the end of the budget (linear decay from lr; lr_end = lr: none)."""
    eps_start: float = 1.0
    """ε at the start of training (1: uniformly random actions)."""
    eps_end: float = 0.05
    """ε after the decay."""
    eps_decay: float = 0.3
    """Fraction of the training budget (env steps) over which ε falls linearly to eps_end."""
    max_grad_norm: float = 10.0
    """Gradient norm clip of each Q-network (0: no clip)."""
    threads: int = 2
    """``torch.set_num_threads`` for training."""

    @property
    def frames_per_batch(self) -> int:
        return self.num_envs * self.rollout_len

    def validate(self) -> None:
        """Checks of every field; a ``ValueError`` names the config, the field and the value."""
        o = type(self).__name__
        for name in ("num_envs", "rollout_len", "buffer_size", "batch_size", "target_update", "threads"):
            check_number(o, name, getattr(self, name), 1, 1 << 30, integer=True)
        check_number(o, "updates_per_batch", self.updates_per_batch, 0, 1 << 20, integer=True)
        check_number(o, "learning_starts", self.learning_starts, 0, 1 << 40, integer=True)
        if not isinstance(self.double_dqn, bool):
            raise ValueError(f"{o}.double_dqn={self.double_dqn!r}: must be true or false")
        check_hidden(o, self.hidden, self.activation)
        check_number(o, "gamma", self.gamma, 0.0, 1.0)
        check_number(o, "lr", self.lr, 0.0, 1.0, lo_open=True)
        check_number(o, "lr_end", self.lr_end, 0.0, 1.0)
        check_number(o, "eps_start", self.eps_start, 0.0, 1.0)
        check_number(o, "eps_end", self.eps_end, 0.0, 1.0)
        check_number(o, "eps_decay", self.eps_decay, 0.0, 1.0, lo_open=True)
        check_number(o, "max_grad_norm", self.max_grad_norm, 0.0, 1e6)


class DQN:
    """Independent DQN (see the module docstring); the learner protocol of ``benchmarks.registry``."""

    Config = DQNConfig
    batched = True
    csv_extras = ("loss", "epsilon", "lr")
    """Per batch: the mean TD loss over its gradient steps and groups (nan before learning
    starts), ε and the learning rate."""

    @classmethod
    def check_task(cls, task) -> None:
        if not task.learners:
            raise ValueError(f"DQN: task {task.name} has no learning agent")
        if task.config.action_mode != "discrete":
            raise ValueError(f"DQN needs discrete actions; task {task.name} has action_mode="
                             f"{task.config.action_mode!r}")

    @classmethod
    def default_steps(cls, task) -> int:
        """:data:`DEFAULT_STEPS` for the task, else the task's budget."""
        return DEFAULT_STEPS.get(task.name, task.steps)

    def scripted_agents(self) -> dict:
        return {}

    def __init__(self, task, config: DQNConfig, seed: int):
        config.validate()
        self.check_task(task)
        torch.set_num_threads(config.threads)
        self.task, self.cfg, self.seed = task, config, seed
        self.shapes = task_shapes(task)
        self.groups = self.shapes.groups
        self.gen = torch.Generator().manual_seed(seed)
        self.rng = np.random.default_rng(seed)  # the protocol's numpy RNG; DQN draws from self.gen only
        self.grad_steps = 0
        c = config
        self.qnets = seeded_init(seed, lambda: {g: mlp(self.shapes.obs_dim[g], N_DISCRETE,
                                                       c.hidden, c.activation)
                                               for g in self.groups})
        self.targets = {g: copy.deepcopy(q).requires_grad_(False) for g, q in self.qnets.items()}
        self.optim = torch.optim.Adam([p for g in self.groups for p in self.qnets[g].parameters()], lr=c.lr)
        self.buffer = ReplayBuffer(storage=LazyTensorStorage(c.buffer_size), sampler=RandomSampler(),
                                   batch_size=c.batch_size, generator=self.gen)
        self.keys = [k for g in self.groups for k in ((g, "observation"), (g, "action"),
                                                      ("next", g, "observation"), ("next", g, "reward"),
                                                      ("next", g, "terminated"))]

    # ------------------------------------------------------------------ acting
    def epsilon(self, steps: int, total: int) -> float:
        c = self.cfg
        frac = min(1.0, steps / max(1.0, c.eps_decay * total))
        return c.eps_start + (c.eps_end - c.eps_start) * frac

    def act(self, td, eps: float) -> None:
        """ε-greedy actions of every group into `td` (no grad)."""
        for g in self.groups:
            greedy = self.qnets[g](td[g, "observation"]).argmax(-1)
            random = torch.randint(N_DISCRETE, greedy.shape, generator=self.gen)
            explore = torch.rand(greedy.shape, generator=self.gen) < eps
            td[g, "action"] = torch.where(explore, random, greedy)

    def collect(self, env, td, eps: float, progress=None):
        """`rollout_len` steps of every env from `td` with ε-greedy actions: the batch
        ``[num_envs, rollout_len]`` and the td to go on from; `progress(num_envs)` after each step
        (the session's ``collected``: the progress bar)."""
        steps = []
        with torch.no_grad():
            for _ in range(self.cfg.rollout_len):
                self.act(td, eps)
                out, td = env.step_and_maybe_reset(td)
                steps.append(out)
                if progress is not None:
                    progress(self.cfg.num_envs)
        return torch.stack(steps, dim=1), td

    # ------------------------------------------------------------------ learning
    def td_loss(self, g, mb) -> torch.Tensor:
        """Group g's Huber TD loss on minibatch `mb` (the buffer's flat keys ``"mouse.observation"``,
        ``"next.mouse.reward"``…)."""
        c = self.cfg
        q = self.qnets[g](mb[f"{g}.observation"])                                 # [B, 1, 9]
        q_taken = q.gather(-1, mb[f"{g}.action"].unsqueeze(-1))                   # [B, 1, 1]
        with torch.no_grad():
            nxt = mb[f"next.{g}.observation"]
            q_next = self.targets[g](nxt)
            if c.double_dqn:
                best = self.qnets[g](nxt).argmax(-1, keepdim=True)
                v_next = q_next.gather(-1, best)
            else:
                v_next = q_next.max(-1, keepdim=True).values
            alive = (~mb[f"next.{g}.terminated"]).to(v_next.dtype)
            target = mb[f"next.{g}.reward"] + c.gamma * alive * v_next
        return nn.functional.smooth_l1_loss(q_taken, target)

    def update(self, batch, steps: int, total: int) -> float:
        """Add `batch` to the buffer and take the gradient steps; the mean loss (nan if none)."""
        c = self.cfg
        # flat keys: a checkpointed storage keeps no nested batch dims ([B, 1] for a group)
        self.buffer.extend(batch.select(*self.keys).reshape(-1).flatten_keys("."))
        if len(self.buffer) < c.learning_starts or c.updates_per_batch == 0:
            return float("nan")
        lr = lr_at(c.lr, c.lr_end, steps, total)
        for group in self.optim.param_groups:
            group["lr"] = lr
        total_loss = 0.0
        for _ in range(c.updates_per_batch):
            mb = self.buffer.sample()
            where = f"at gradient step {self.grad_steps} (env step {steps})"
            terms = {f"{g}.loss": self.td_loss(g, mb) for g in self.groups}
            check_losses(terms, where)
            self.optim.zero_grad(set_to_none=True)
            sum(terms.values()).backward()
            for g in self.groups:
                clip_and_check_grads([(f"{g}.q.{k}", p) for k, p in self.qnets[g].named_parameters()],
                                     c.max_grad_norm, where)
            self.optim.step()
            for g in self.groups:
                check_params([(f"{g}.q.{k}", p) for k, p in self.qnets[g].named_parameters()], where)
            self.grad_steps += 1
            if self.grad_steps % c.target_update == 0:
                for g in self.groups:
                    self.targets[g].load_state_dict(self.qnets[g].state_dict())
            total_loss += float(sum(t.detach() for t in terms.values()))
        return total_loss / (c.updates_per_batch * len(self.groups))

    def train(self, session) -> None:
        """Batches of `num_envs * rollout_len` frames until ``session.done`` (the session
        checkpoints the learner and the env between batches, and restores both on resume)."""
        c = self.cfg
        torch.set_num_threads(c.threads)
        env = session.make_env(c.num_envs)
        td = env.reset()
        try:
            while not session.done:
                eps = self.epsilon(session.steps, session.total_steps)
                batch, td = self.collect(env, td, eps, session.collected)
                loss = self.update(batch, session.steps, session.total_steps)
                lr = self.optim.param_groups[0]["lr"]
                session.end_steps((loss, eps, lr))
        finally:
            env.close()

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        torch_state = {f"{g}.{kind}": m[g].state_dict() for g in self.groups
                       for kind, m in (("q", self.qnets), ("target", self.targets))}
        torch_state["optim"] = self.optim.state_dict()
        torch_state["generator"] = self.gen.get_state()
        torch_state["buffer"] = self.buffer.state_dict()
        return pack_state(torch_state, {"grad_steps": self.grad_steps,
                                        "numpy_rng": numpy_rng_state(self.rng)})

    def load_state_dict(self, state: dict) -> None:
        torch_state = unpack_state(state)
        for g in self.groups:
            self.qnets[g].load_state_dict(torch_state[f"{g}.q"])
            self.targets[g].load_state_dict(torch_state[f"{g}.target"])
        self.optim.load_state_dict(torch_state["optim"])
        self.gen.set_state(torch_state["generator"])
        buffer = torch_state["buffer"]
        stored = buffer["_storage"]["_storage"]
        if stored:  # a fresh (lazy) storage would load as batch size []: name the capacity dim
            stored["__batch_size"] = torch.Size([next(iter(stored.values())).shape[0]])
        self.buffer.load_state_dict(buffer)
        self.buffer.set_rng(generator=self.gen)  # its load made a copy; the buffer draws from self.gen
        self.rng.bit_generator.state = state["numpy_rng"]
        self.grad_steps = int(state["grad_steps"])

    def save(self, run_dir):
        """``policy.pt``: the online Q-networks' state dicts; ``policy.json``: how to rebuild them
        (the evaluation plays them greedily)."""
        return write_policy(run_dir, {g: self.qnets[g] for g in self.groups}, policy_config(self))

    @classmethod
    def load_policy(cls, run_dir, task) -> ActorPolicy:
        return ActorPolicy.load(run_dir)
