"""What the deep learners (``agents.ppo``, ``agents.dqn``) share: the network, the task's shapes,
numerical health checks, and checkpoints as numpy arrays.

The default network is PlayMeow's: hidden layers 128, 256, 128 with ReLU (``mlp``). The learners
see the batched TorchRL env (``catmouse.torchrl.make_env``): for each learning group ``g`` (``cat``
holds ``cat_0``, ``mouse`` holds ``mouse_0``) an observation ``(g, "observation")`` of shape
``[num_envs, 1, d_g]``, an action ``(g, "action")`` (``[num_envs, 1]`` int64 on discrete tasks,
``[num_envs, 1, 2]`` float32 in [-1, 1] on continuous ones), and the root ``"state"``
``[num_envs, s]``. The shapes come from the task's single env (:func:`task_shapes`), so a learner
builds its networks before it sees an env.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
try:
    import torch
    from tensordict.nn import NormalParamExtractor
    from torch import nn
except ModuleNotFoundError as _e:  # without the 'rl' extra
    from catmouse.core.extras import missing_rl
    raise missing_rl(__name__, _e) from _e

from catmouse.core.validate import check_number  # agents/ configs import it from here
from catmouse.core.validate import check_choice, fail, is_int

ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}
N_DISCRETE = 9
"""Actions of a discrete task (``catmouse.core.rules.N_ACTIONS``)."""
CONTINUOUS_DIM = 2
"""Action size of a continuous task: the movement vector (a_x, a_y) in [-1, 1]²."""


def group_of(agent: str) -> str:
    """``cat_0`` -> ``cat``, ``mouse_0`` -> ``mouse`` (TorchRL's PettingZoo grouping)."""
    return agent.rsplit("_", 1)[0]


@dataclass(frozen=True)
class TaskShapes:
    """What a learner needs to know of a task before it sees an env."""

    groups: tuple
    """Learning groups, in the task's learner order (e.g. ``("cat", "mouse")``)."""
    agents: dict
    """Group -> its agent (``"mouse"`` -> ``"mouse_0"``); every group holds one agent."""
    obs_dim: dict
    """Group -> size of its observation."""
    state_dim: int
    """Size of the global state (the root ``"state"``, for centralised critics)."""
    continuous: bool
    """True: actions are 2 floats in [-1, 1]; False: one of 9 discrete actions."""


def task_shapes(task) -> TaskShapes:
    """The shapes of `task`'s learners, read off its single pymunk env's spaces."""
    env = task.make_env()
    try:
        agents = {group_of(a): a for a in task.learners}
        if len(agents) != len(task.learners):
            raise ValueError(f"task {task.name}: one learner per group is supported, got {task.learners}")
        return TaskShapes(groups=tuple(agents), agents=agents,
                          obs_dim={g: int(env.observation_space(a).shape[0]) for g, a in agents.items()},
                          state_dim=int(env.state_space.shape[0]),
                          continuous=task.config.action_mode == "continuous")
    finally:
        env.close()


def mlp(in_dim: int, out_dim: int, hidden=(128, 256, 128), activation: str = "relu") -> nn.Sequential:
    """Linear layers ``in_dim -> hidden... -> out_dim``, `activation` after each hidden one (none
    after the output: the learners put their own head on it)."""
    layers, last = [], in_dim
    for h in hidden:
        layers += [nn.Linear(last, int(h)), ACTIVATIONS[activation]()]
        last = int(h)
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


def linear_shapes(module: nn.Module) -> list:
    """``(in_features, out_features)`` of every ``nn.Linear`` in `module`, in order."""
    return [(m.in_features, m.out_features) for m in module.modules() if isinstance(m, nn.Linear)]


def seeded_init(seed: int, build):
    """``build()`` with the global torch RNG seeded by `seed` and restored afterwards: ``nn.Linear``
    draws its initial weights from the global RNG, and a learner leaves that RNG alone."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return build()


# ---------------------------------------------------------------------- numerical health
def check_losses(losses: dict, where: str) -> None:
    """Raise ``FloatingPointError`` naming the first non-finite loss term (name -> scalar tensor)."""
    values = torch.stack([v.detach().reshape(()) for v in losses.values()])
    if not bool(torch.isfinite(values).all()):
        for name, v in losses.items():
            if not bool(torch.isfinite(v).all()):
                raise FloatingPointError(f"loss term {name} is {float(v.detach())} {where}")


def clip_and_check_grads(named_params: list, max_norm: float, where: str) -> float:
    """Clip the gradients of `named_params` ((name, parameter) pairs) to `max_norm` (0: no clip)
    and raise ``FloatingPointError`` naming the first parameter with a non-finite gradient,
    before any optimiser step uses it. Returns the norm before clipping."""
    params = [p for _, p in named_params if p.grad is not None]
    if max_norm > 0:
        norm = nn.utils.clip_grad_norm_(params, max_norm)
    else:
        norm = nn.utils.get_total_norm([p.grad for p in params])
    if not bool(torch.isfinite(norm)):
        for name, p in named_params:
            if p.grad is not None and not bool(torch.isfinite(p.grad).all()):
                raise FloatingPointError(f"gradient of parameter {name} is not finite {where}")
        raise FloatingPointError(f"gradient norm is {float(norm)} {where}")
    return float(norm)


def check_params(named_params: list, where: str) -> None:
    """Raise ``FloatingPointError`` naming the first non-finite parameter."""
    norm = nn.utils.get_total_norm([p.detach() for _, p in named_params])
    if not bool(torch.isfinite(norm)):
        for name, p in named_params:
            if not bool(torch.isfinite(p).all()):
                raise FloatingPointError(f"parameter {name} is not finite {where}")


# ---------------------------------------------------------------------- checkpoints
def to_numpy_tree(obj, path: str, arrays: dict):
    """A JSON-able skeleton of `obj` (nested dicts, lists, tuples, tensors, numbers, strings), its
    tensors moved into `arrays` as numpy arrays under dotted keys starting with `path`."""
    if isinstance(obj, torch.Tensor):
        arrays[path] = obj.detach().cpu().numpy().copy()
        return {"tensor": path}
    if isinstance(obj, np.ndarray):
        arrays[path] = obj.copy()
        return {"array": path}
    if isinstance(obj, dict):
        return {"dict": [[k, to_numpy_tree(v, f"{path}.{k}", arrays)] for k, v in obj.items()]}
    if isinstance(obj, (list, tuple)):
        return {"list" if isinstance(obj, list) else "tuple":
                [to_numpy_tree(v, f"{path}.{i}", arrays) for i, v in enumerate(obj)]}
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return {"value": obj}
    raise TypeError(f"cannot checkpoint {path}: a {type(obj).__name__}")


def from_numpy_tree(skeleton, arrays: dict):
    """Undo :func:`to_numpy_tree` (dict keys keep their type: optimiser states use int keys)."""
    (kind, v), = skeleton.items()
    if kind == "tensor":
        return torch.from_numpy(np.array(arrays[v]))
    if kind == "array":
        return np.array(arrays[v])
    if kind == "dict":
        return {k: from_numpy_tree(s, arrays) for k, s in v}
    if kind == "list":
        return [from_numpy_tree(s, arrays) for s in v]
    if kind == "tuple":
        return tuple(from_numpy_tree(s, arrays) for s in v)
    return v


def pack_state(torch_state: dict, extra: dict) -> dict:
    """A learner's checkpoint: `torch_state` (module and optimiser state dicts, RNG states) as
    numpy arrays under ``torch.…`` keys plus its skeleton under ``"torch"``, and `extra`
    (JSON-able counters, the numpy RNG state)."""
    arrays = {}
    skeleton = to_numpy_tree(torch_state, "torch", arrays)
    return {**extra, "torch": skeleton, **arrays}


def unpack_state(state: dict) -> dict:
    """The torch part of a :func:`pack_state` checkpoint."""
    return from_numpy_tree(state["torch"], {k: v for k, v in state.items() if k.startswith("torch.")})


def numpy_rng_state(rng: np.random.Generator) -> dict:
    return json.loads(json.dumps(rng.bit_generator.state))


# ---------------------------------------------------------------------- policy files
POLICY_FILE = "policy.pt"
POLICY_CONFIG = "policy.json"


def write_policy(run_dir, modules: dict, config: dict) -> Path:
    """``policy.pt`` (``torch.save`` of name -> state dict) and ``policy.json`` (how to rebuild
    the networks)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.save({k: m.state_dict() for k, m in modules.items()}, run_dir / POLICY_FILE)
    (run_dir / POLICY_CONFIG).write_text(json.dumps(config, indent=1, sort_keys=True) + "\n")
    return run_dir / POLICY_FILE


def policy_config(learner, **extra) -> dict:
    """What ``policy.json`` says of a deep learner (its ``task``, ``seed``, ``shapes`` and ``cfg``):
    the algorithm, the task, the agents and observation sizes, the layers, the whole config; and
    `extra`."""
    s, cfg = learner.shapes, learner.cfg
    return {"algo": type(learner).__name__, "task": learner.task.name, "seed": learner.seed,
            "continuous": s.continuous, "agents": s.agents, "obs_dim": s.obs_dim, "hidden": list(cfg.hidden),
            "activation": cfg.activation,
            "config": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cfg).items()}, **extra}


def read_policy(run_dir) -> tuple:
    """(state dicts, config) as written by :func:`write_policy`."""
    run_dir = Path(run_dir)
    config = json.loads((run_dir / POLICY_CONFIG).read_text())
    states = torch.load(run_dir / POLICY_FILE, map_location="cpu", weights_only=True)
    return states, config


def lr_at(lr: float, lr_end: float, steps: int, total: int) -> float:
    """The learning rate after `steps` of a `total` budget: linear from `lr` to `lr_end`."""
    frac = min(1.0, steps / max(1, total))
    return lr + (lr_end - lr) * frac


def check_hidden(owner, hidden, activation) -> None:
    if not isinstance(hidden, (tuple, list)) or not hidden or not all(is_int(h, lo=1) for h in hidden):
        fail(owner, "hidden", hidden, "must be a non-empty sequence of integers >= 1")
    check_choice(owner, "activation", activation, sorted(ACTIVATIONS))


def build_actor(obs_dim: int, continuous: bool, hidden, activation) -> nn.Module:
    """The actor network of one group: observation -> logits (9) or (loc, scale) (2 + 2)."""
    if continuous:
        return nn.Sequential(mlp(obs_dim, 2 * CONTINUOUS_DIM, hidden, activation), NormalParamExtractor())
    return mlp(obs_dim, N_DISCRETE, hidden, activation)


class ActorPolicy:
    """The evaluation policy of saved actors (PPO's, or DQN's Q-nets) on the single pymunk env:
    ``act(obs)`` maps {agent: observation} to {agent: action}, a Python int or a float32 array
    of shape (2,) in [-1, 1]. Deterministic by default: the most likely discrete action (DQN's
    greedy one) or the tanh'd mean of the continuous one. With ``stochastic`` it samples the
    policy's distribution (tanh of the Gaussian; the categorical) from a generator seeded by
    ``reset(seed)``, so an evaluation episode is a function of its seed. Runs on CPU."""

    both_actions = False
    """Whether both ways of acting are the trained policy, so that ``benchmarks.evaluate`` reports
    both: PPO's actor (sampled, or its mean action) yes; DQN's Q-net (greedy only) no."""

    def __init__(self, nets: dict, agents: dict, continuous: bool, stochastic: bool = False):
        self.nets = nets
        self.agents = agents
        self.continuous = continuous
        self.stochastic = stochastic
        self.gen = torch.Generator().manual_seed(0)

    @property
    def kind(self) -> str:
        """How it acts, for the evaluation's record: ``stochastic`` or ``deterministic``."""
        return "stochastic" if self.stochastic else "deterministic"

    @classmethod
    def load(cls, run_dir) -> "ActorPolicy":
        states, cfg = read_policy(run_dir)
        nets = {}
        for g, agent in cfg["agents"].items():
            net = build_actor(cfg["obs_dim"][g], cfg["continuous"], tuple(cfg["hidden"]), cfg["activation"])
            net.load_state_dict(states[g])
            nets[g] = net.eval()
        return cls(nets, cfg["agents"], cfg["continuous"])

    def scripted_agents(self) -> dict:
        return {}

    def reset(self, seed: int) -> None:
        """Seed the sampling of the episode (the deterministic policy draws nothing)."""
        self.gen.manual_seed(int(seed))

    @torch.no_grad()
    def act(self, obs: dict) -> dict:
        out = {}
        for g, agent in self.agents.items():
            x = torch.as_tensor(np.asarray(obs[agent], dtype=np.float32)).reshape(1, -1)
            if self.continuous:
                loc, scale = self.nets[g](x)
                z = loc[0] + scale[0] * torch.randn(2, generator=self.gen) if self.stochastic else loc[0]
                out[agent] = torch.tanh(z).numpy().astype(np.float32)
            elif self.stochastic:
                probs = torch.softmax(self.nets[g](x)[0], dim=-1)
                out[agent] = int(torch.multinomial(probs, 1, generator=self.gen))
            else:
                out[agent] = int(self.nets[g](x)[0].argmax())
        return out
