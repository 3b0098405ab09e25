"""PPO, IPPO and MAPPO on the batched TorchRL env: ``python -m benchmarks.run --algo ppo|ippo|mappo``.

One algorithm, three names (TorchRL's ``sota-implementations/multiagent/mappo_ippo.py`` and
BenchMARL's ``ippo``/``mappo``, read top to bottom like CleanRL's ``ppo_continuous_action.py``):

* ``PPO``: every learning group (``mouse`` on the single-learner tasks, where the task's scripted
  cat lives inside the env) has its own actor and its own critic on its own observation. On a task
  where cat and toy both learn this is exactly ``IPPO``.
* ``IPPO``: the same, refused on tasks with a single learner (independent learners need two).
* ``MAPPO``: as IPPO, but each group's critic reads the env's global ``"state"`` (centralised
  critics, decentralised actors); each group still has its own critic, since the groups' rewards
  differ.

The loop: collect ``rollout_len`` steps of ``num_envs`` envs (``env.step_and_maybe_reset`` in a
plain loop, the policy under ``torch.no_grad()``), compute GAE(γ, λ) advantages with TorchRL's
``GAE`` (bootstrapped from the last observation when an episode was truncated, 0 past a
terminal one), then ``epochs`` passes of shuffled minibatches through TorchRL's ``ClipPPOLoss``
(clipped surrogate, value loss, entropy bonus, advantages normalised per minibatch), one Adam
over all groups' networks, each network's gradient clipped to ``max_grad_norm`` on its own. The
learning rate falls linearly from ``lr`` to ``lr_end`` over the training budget (set before each
update from the env steps done).

Networks: PlayMeow's, hidden layers 128, 256, 128 with ReLU. Discrete tasks: the actor's 9
outputs are the logits of a categorical distribution. Continuous tasks: the actor outputs 2
means and 2 scales (``NormalParamExtractor``: a biased softplus) of a Gaussian whose sample goes
through tanh (``TanhNormal``: a = tanh(loc + scale·ε), in [-1, 1]), so the output is tanh'd
as in PlayMeow; the evaluation action is tanh(loc). The entropy bonus on a continuous task is
the Gaussian's before the tanh (closed form; a tanh'd Gaussian has none).

Randomness: the action noise comes from the learner's own ``torch.Generator`` and the minibatch
order from its numpy ``Generator``, both seeded by the run's seed; the initial weights are drawn
with the global RNG seeded and then restored. Nothing reads the global torch RNG while training,
so a run is a function of its seed, and a checkpoint (both generators, every network and the
optimiser) continues it bit for bit.

Numerical health: every loss term is checked before the backward pass, every gradient before
the optimiser step and every parameter after it; a non-finite value raises ``FloatingPointError``
naming it and the update, so the last checkpoint written stays good.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
try:
    import torch
    from tensordict.nn import TensorDictModule
    from torch import nn
    from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
    from torchrl.objectives import ClipPPOLoss
    from torchrl.objectives.value import GAE
except ModuleNotFoundError as _e:  # without the 'rl' extra
    from catmouse.core.extras import missing_rl
    raise missing_rl(__name__, _e) from _e

from agents.nets import (ActorPolicy, build_actor, read_policy, check_hidden, check_losses, check_number,
                         check_params, clip_and_check_grads, lr_at, mlp, numpy_rng_state, pack_state,
                         policy_config, seeded_init, task_shapes, unpack_state, write_policy)


DEFAULT_STEPS = {"playmeow_dot-v1": 2_000_000, "toy_vs_stalker-v0": 3_000_000, "cat_and_mouse-v0": 1_000_000,
                 "playmeow_days-v0": 2_000_000, "mouse_days-v0": 3_000_000}
"""PPO's training budgets (env steps) where the task's own (sized for the tabular learners) does not
fit: longer on the toy tasks (about 8 and 11 minutes a seed here; the days tasks as their single-cat
twins ``playmeow_dot-v1`` and ``toy_vs_stalker-v0``), shorter on ``cat_and_mouse-v0``,
where two networks learn at about 2,600 frames/s (1M steps: about 6 minutes, two runs at once).
How these were chosen: CHANGELOG.md, ``agents/ppo.py``."""


@dataclass
class PPOConfig:
    """Arguments of PPO, IPPO and MAPPO (``--set name=value``)."""

    num_envs: int = 256
    """Envs stepped at once (the batch of ``catmouse.torchrl.make_env``)."""
    rollout_len: int = 32
    """Steps of every env per batch: a batch is ``num_envs * rollout_len`` frames (8192)."""
    epochs: int = 10
    """Passes over each batch (10 x 8 minibatches: 80 gradient steps a batch; with 4 x 4 some
    seeds of playmeow_dot-v1 stayed at 30-40 s sessions through 3M steps)."""
    minibatch_size: int = 1024
    """Frames per gradient step (a divisor of the batch is best; the last minibatch may be short)."""
    hidden: tuple = (128, 256, 128)
    """Hidden layer sizes of every actor and critic (PlayMeow's network)."""
    activation: str = "relu"
    """Activation after each hidden layer: relu, tanh or elu."""
    gamma: float = 0.99
    """Discount factor γ."""
    gae_lambda: float = 0.95
    """λ of generalised advantage estimation."""
    clip_epsilon: float = 0.2
    """PPO's ratio clip ε."""
    lr: float = 3e-4
    """Adam's learning rate at the start (PlayMeow's 1e-3 with these epochs is less stable)."""
    lr_end: float = 1e-4
    """Learning rate at the end of the budget (linear decay from lr; lr_end = lr: none)."""
    entropy_coef: float = 0.01
    """Weight of the entropy bonus."""
    critic_coef: float = 0.5
    """Weight of the critic's (squared error) loss."""
    max_grad_norm: float = 0.5
    """Gradient norm clip of each network (0: no clip)."""
    normalize_advantage: bool = True
    """Normalise advantages to zero mean, unit variance in each minibatch."""
    reward_scale: float = 1.0
    """Rewards are multiplied by this before GAE (the critic sees scaled returns)."""
    threads: int = 2
    """``torch.set_num_threads`` for training."""
    eval_deterministic: bool = False
    """Evaluate the mean action (tanh of the Gaussian's mean; the most likely discrete action)
    instead of sampling the policy (seeded per evaluation episode). Sampling is the default: it is
    the policy PPO optimises, and a stalking cat loses interest in a predictable toy."""

    @property
    def frames_per_batch(self) -> int:
        return self.num_envs * self.rollout_len

    def validate(self) -> None:
        """Checks of every field; a ``ValueError`` names the config, the field and the value."""
        o = type(self).__name__
        check_number(o, "num_envs", self.num_envs, 1, 1 << 20, integer=True)
        check_number(o, "rollout_len", self.rollout_len, 1, 1 << 20, integer=True)
        check_number(o, "epochs", self.epochs, 1, 1000, integer=True)
        check_number(o, "minibatch_size", self.minibatch_size, 1, 1 << 24, integer=True)
        check_hidden(o, self.hidden, self.activation)
        check_number(o, "gamma", self.gamma, 0.0, 1.0)
        check_number(o, "gae_lambda", self.gae_lambda, 0.0, 1.0)
        check_number(o, "clip_epsilon", self.clip_epsilon, 0.0, 10.0, lo_open=True)
        check_number(o, "lr", self.lr, 0.0, 1.0, lo_open=True)
        check_number(o, "lr_end", self.lr_end, 0.0, 1.0)
        check_number(o, "entropy_coef", self.entropy_coef, 0.0, 100.0)
        check_number(o, "critic_coef", self.critic_coef, 0.0, 100.0)
        check_number(o, "max_grad_norm", self.max_grad_norm, 0.0, 1e6)
        if not isinstance(self.normalize_advantage, bool):
            raise ValueError(f"{o}.normalize_advantage={self.normalize_advantage!r}: must be true or false")
        check_number(o, "reward_scale", self.reward_scale, 0.0, 1e6, lo_open=True)
        check_number(o, "threads", self.threads, 1, 1024, integer=True)
        if not isinstance(self.eval_deterministic, bool):
            raise ValueError(f"{o}.eval_deterministic={self.eval_deterministic!r}: must be true or false")


class TanhNormalGaussianEntropy(TanhNormal):
    """``TanhNormal`` whose ``entropy()`` is that of the Gaussian before the tanh, in closed form
    (``ClipPPOLoss`` would otherwise estimate it by sampling, from the global torch RNG)."""

    def entropy(self):
        return self.root_dist.entropy()


def build_critic(in_dim: int, hidden, activation, on_state: bool) -> nn.Module:
    """The critic network of one group: its observation ``[..., 1, d]`` -> ``[..., 1, 1]``, or the
    global state ``[..., s]`` -> ``[..., 1, 1]`` (MAPPO)."""
    net = mlp(in_dim, 1, hidden, activation)
    return nn.Sequential(net, nn.Unflatten(-1, (1, 1))) if on_state else net


class PPO:
    """PPO (see the module docstring); the learner protocol of ``benchmarks.registry``."""

    Config = PPOConfig
    batched = True
    csv_extras = ("loss_objective", "loss_critic", "loss_entropy", "lr")
    """Per batch: mean losses over its minibatches and groups, and the learning rate used."""
    centralised_critic = False
    """MAPPO: critics on the global state."""
    min_learners = 1
    obs_key = "observation"
    """The key (under each group) of what the actors and critics read: the env's observation
    (``agents.ppo_memory`` reads a history of them instead)."""

    # ------------------------------------------------------------------ protocol
    @classmethod
    def check_task(cls, task) -> None:
        if len(task.learners) < cls.min_learners:
            raise ValueError(f"{cls.__name__} needs a task where cat and toy both learn (e.g. "
                             f"cat_and_mouse-v0); task {task.name} has learners {list(task.learners)}")
        if not task.learners:
            raise ValueError(f"{cls.__name__}: task {task.name} has no learning agent")

    @classmethod
    def default_steps(cls, task) -> int:
        """:data:`DEFAULT_STEPS` for the task, else the task's budget."""
        return DEFAULT_STEPS.get(task.name, task.steps)

    def scripted_agents(self) -> dict:
        return {}

    def observed_shapes(self, task):
        """The learners' shapes (``agents.nets.task_shapes``), with the size of what the networks read."""
        return task_shapes(task)

    def __init__(self, task, config: PPOConfig, seed: int):
        config.validate()
        self.check_task(task)
        torch.set_num_threads(config.threads)
        self.task, self.cfg, self.seed = task, config, seed
        self.shapes = self.observed_shapes(task)
        self.groups = self.shapes.groups
        self.gen = torch.Generator().manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.updates = 0
        c = config
        nets = seeded_init(seed, lambda: {g: (build_actor(self.shapes.obs_dim[g], self.shapes.continuous,
                                                          c.hidden, c.activation),
                                              build_critic(self.shapes.state_dim if self.centralised_critic
                                                           else self.shapes.obs_dim[g], c.hidden,
                                                           c.activation, self.centralised_critic))
                                          for g in self.groups})
        self.actor_nets = {g: a for g, (a, _) in nets.items()}
        self.critic_nets = {g: v for g, (_, v) in nets.items()}
        self.actors, self.losses, self.gaes = {}, {}, {}
        for g in self.groups:
            self.actors[g] = self._actor(g, self.actor_nets[g])
            critic = ValueOperator(self.critic_nets[g], in_keys=["state"] if self.centralised_critic
                                   else [(g, self.obs_key)], out_keys=[(g, "state_value")])
            keys = dict(advantage=(g, "advantage"), value_target=(g, "value_target"),
                        value=(g, "state_value"), reward=(g, "reward"), done=(g, "done"),
                        terminated=(g, "terminated"))
            loss = ClipPPOLoss(self.actors[g], critic, clip_epsilon=c.clip_epsilon,
                               entropy_coeff=c.entropy_coef, critic_coeff=c.critic_coef,
                               loss_critic_type="l2", normalize_advantage=c.normalize_advantage)
            loss.set_keys(action=(g, "action"), sample_log_prob=(g, "action_log_prob"), **keys)
            gae = GAE(gamma=c.gamma, lmbda=c.gae_lambda, value_network=critic, average_gae=False)
            gae.set_keys(**keys)
            self.losses[g], self.gaes[g] = loss, gae
        self.optim = torch.optim.Adam([p for g in self.groups
                                       for net in (self.actor_nets[g], self.critic_nets[g])
                                       for p in net.parameters()], lr=c.lr)
        self._named = {f"{g}.{kind}": list(net.named_parameters())
                       for g in self.groups for kind, net in (("actor", self.actor_nets[g]),
                                                              ("critic", self.critic_nets[g]))}

    def _actor(self, g, net) -> ProbabilisticActor:
        if self.shapes.continuous:
            module = TensorDictModule(net, in_keys=[(g, self.obs_key)], out_keys=[(g, "loc"), (g, "scale")])
            return ProbabilisticActor(module, in_keys=[(g, "loc"), (g, "scale")], out_keys=[(g, "action")],
                                      distribution_class=TanhNormalGaussianEntropy,
                                      distribution_kwargs={"low": -1.0, "high": 1.0},
                                      return_log_prob=True, log_prob_key=(g, "action_log_prob"))
        module = TensorDictModule(net, in_keys=[(g, self.obs_key)], out_keys=[(g, "logits")])
        return ProbabilisticActor(module, in_keys=[(g, "logits")], out_keys=[(g, "action")],
                                  distribution_class=torch.distributions.Categorical,
                                  return_log_prob=True, log_prob_key=(g, "action_log_prob"))

    # ------------------------------------------------------------------ acting
    def act(self, td) -> None:
        """Write every group's sampled action and its log-probability into `td` (no grad): the
        noise from the learner's own generator."""
        for g in self.groups:
            dist = self.actors[g].get_dist(td)
            if self.shapes.continuous:
                loc, scale = td[g, "loc"], td[g, "scale"]
                eps = torch.randn(loc.shape, generator=self.gen)
                action = torch.tanh(loc + scale * eps)
            else:
                probs = dist.probs
                action = torch.multinomial(probs.reshape(-1, probs.shape[-1]), 1, generator=self.gen)
                action = action.reshape(probs.shape[:-1])
            td[g, "action"] = action
            td[g, "action_log_prob"] = dist.log_prob(action)

    def collect(self, env, td, progress=None):
        """`rollout_len` steps of every env from `td`: the batch ``[num_envs, rollout_len]`` and
        the td to go on from; `progress(num_envs)` after each step (the session's ``collected``:
        the progress bar)."""
        steps = []
        with torch.no_grad():
            for _ in range(self.cfg.rollout_len):
                self.act(td)
                out, td = env.step_and_maybe_reset(td)
                steps.append(out)
                if progress is not None:
                    progress(self.cfg.num_envs)
        return torch.stack(steps, dim=1), td

    # ------------------------------------------------------------------ learning
    def loss_keys(self) -> list:
        keys = ["state"] if self.centralised_critic else []
        for g in self.groups:
            keys += [(g, self.obs_key), (g, "action"), (g, "action_log_prob"), (g, "advantage"),
                     (g, "value_target")]
        return keys

    def update(self, batch, steps: int, total: int, critic_only: bool = False) -> tuple:
        """GAE on `batch`, then `epochs` passes of minibatch PPO steps; returns the batch's
        csv_extras. With `critic_only` the step follows the critics' loss alone: the actors
        stay as they are (``bc_ppo``'s warm-up of the value heads)."""
        c = self.cfg
        # ALGO LOGIC: learning-rate annealing (linear from lr to lr_end over the run)
        lr = lr_at(c.lr, c.lr_end, steps, total)
        for group in self.optim.param_groups:
            group["lr"] = lr
        # ALGO LOGIC: advantages and value targets (GAE, per group, no gradient), after reward scaling
        with torch.no_grad():
            for g in self.groups:
                if c.reward_scale != 1.0:
                    batch["next", g, "reward"] = batch["next", g, "reward"] * c.reward_scale
                self.gaes[g](batch)
        # ALGO LOGIC: flatten the batch (envs x time) into n frames for minibatching
        flat = batch.select(*self.loss_keys()).reshape(-1)
        n = flat.shape[0]
        sums = np.zeros(3)
        count = 0
        # ALGO LOGIC: `epochs` passes over the batch, each in a fresh random order of minibatches
        for epoch in range(c.epochs):
            order = torch.from_numpy(self.rng.permutation(n))
            for start in range(0, n, c.minibatch_size):
                mb = flat[order[start:start + c.minibatch_size]]
                where = (f"at update {self.updates} (env step {steps}), epoch {epoch}, "
                         f"minibatch {start // c.minibatch_size}")
                # ALGO LOGIC: the PPO losses per group (torchrl's ClipPPOLoss): probability ratio
                # exp(new log-prob - old log-prob); surrogate objective clipped at 1 +- clip_epsilon
                # (loss_objective); l2 value loss against the GAE targets x critic_coef (loss_critic);
                # entropy bonus x entropy_coef (loss_entropy)
                terms = {}
                for g in self.groups:
                    out = self.losses[g](mb)
                    for k in ("loss_objective", "loss_critic", "loss_entropy"):
                        terms[f"{g}.{k}"] = out[k]
                check_losses(terms, where)
                # ALGO LOGIC: total loss (the critics' terms alone with `critic_only`)
                total_loss = sum(v for k, v in terms.items() if not critic_only or k.endswith(".loss_critic"))
                # ALGO LOGIC: gradient step: backprop, clip each network's gradient norm, optimiser step
                self.optim.zero_grad(set_to_none=True)
                total_loss.backward()
                for name, params in self._named.items():
                    clip_and_check_grads([(f"{name}.{k}", p) for k, p in params], c.max_grad_norm, where)
                self.optim.step()
                for name, params in self._named.items():
                    check_params([(f"{name}.{k}", p) for k, p in params], where)
                # ALGO LOGIC: running means of the three losses, for the csv extras
                with torch.no_grad():
                    sums += [sum(float(terms[f"{g}.{k}"]) for g in self.groups)
                             for k in ("loss_objective", "loss_critic", "loss_entropy")]
                count += 1
        self.updates += 1
        means = sums / max(1, count * len(self.groups))
        return (float(means[0]), float(means[1]), float(means[2]), lr)

    def train(self, session) -> None:
        """Batches of `num_envs * rollout_len` frames until ``session.done`` (the session
        checkpoints the learner and the env between batches, and restores both on resume)."""
        c = self.cfg
        torch.set_num_threads(c.threads)
        env = session.make_env(c.num_envs)
        td = env.reset()
        try:
            while not session.done:
                batch, td = self.collect(env, td, session.collected)
                extras = self.update(batch, session.steps, session.total_steps)
                session.end_steps(extras)
        finally:
            env.close()

    # ------------------------------------------------------------------ state
    def _modules(self) -> dict:
        out = {}
        for g in self.groups:
            out[f"{g}.actor"] = self.actor_nets[g]
            out[f"{g}.critic"] = self.critic_nets[g]
        return out

    def state_dict(self) -> dict:
        torch_state = {name: m.state_dict() for name, m in self._modules().items()}
        torch_state["optim"] = self.optim.state_dict()
        torch_state["generator"] = self.gen.get_state()
        return pack_state(torch_state, {"updates": self.updates,
                                        "numpy_rng": numpy_rng_state(self.rng)})

    def load_state_dict(self, state: dict) -> None:
        torch_state = unpack_state(state)
        for name, m in self._modules().items():
            m.load_state_dict(torch_state[name])
        self.optim.load_state_dict(torch_state["optim"])
        self.gen.set_state(torch_state["generator"])
        self.rng.bit_generator.state = state["numpy_rng"]
        self.updates = int(state["updates"])

    def save(self, run_dir):
        """``policy.pt``: the actors' state dicts; ``policy.json``: how to rebuild them."""
        return write_policy(run_dir, {g: self.actor_nets[g] for g in self.groups}, policy_config(self))

    @classmethod
    def load_policy(cls, run_dir, task) -> "ActorPolicy":
        """The saved actors; they sample their actions unless the run's ``eval_deterministic``, and
        can act the other way too (``both_actions``: the evaluation reports both)."""
        policy = ActorPolicy.load(run_dir)
        policy.stochastic = not read_policy(run_dir)[1]["config"].get("eval_deterministic", False)
        policy.both_actions = True
        return policy


class IPPO(PPO):
    """Independent PPO: cat and toy each with their own actor and critic on their own observation."""

    min_learners = 2


class MAPPO(PPO):
    """Multi-agent PPO: decentralised actors, each group's critic on the env's global state."""

    min_learners = 2
    centralised_critic = True
