"""PPO with a memory: ``python -m benchmarks.run --algo ppo_memory``.

:class:`agents.ppo.PPO` whose actor and critic read the last ``frames`` observations of their
agent, ``stride`` steps apart, oldest first, instead of the current one alone: with the
defaults (5 frames, stride 10, on a task whose observation is PlayMeow's 1 s window) the
networks see the last 5 s of play. It is the benchmark's memory-based baseline (a longer
window rather than a recurrent state: the same PPO, the same losses, only a wider input).

The history is the learner's, not the env's: a ring of the last ``(frames - 1) * stride + 1``
observations of every world, filled with the first observation of each episode (as if the
world had been still before it), advanced after every step and refilled where an episode ended.
It is part of the learner's checkpoint, so a resumed run continues bit for bit. The saved
policy (``policy.json`` records ``frames`` and ``stride``) keeps the same ring on the single
env: :class:`HistoryPolicy`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from agents.ppo import PPO, PPOConfig  # first: without the 'rl' extra it names the missing packages
import torch  # noqa: E402  (torch is there once agents.ppo imported)

from agents.nets import ActorPolicy, check_number, read_policy


@dataclass
class PPOMemoryConfig(PPOConfig):
    """Arguments of ``ppo_memory``: PPO's, and the history its networks read."""

    frames: int = 5
    """Observations the networks read (the current one and ``frames - 1`` earlier ones)."""
    stride: int = 10
    """Steps between two of them (10 steps of 10 Hz decisions: one second)."""

    def validate(self) -> None:
        super().validate()
        o = type(self).__name__
        check_number(o, "frames", self.frames, 1, 64, integer=True)
        check_number(o, "stride", self.stride, 1, 1000, integer=True)


def ring_length(frames: int, stride: int) -> int:
    """Observations kept: the oldest one read is ``(frames - 1) * stride`` steps back."""
    return (frames - 1) * stride + 1


def history(ring: torch.Tensor, stride: int) -> torch.Tensor:
    """``[..., L, d]`` ring (oldest first) -> ``[..., frames * d]``: every `stride`-th observation
    ending with the newest."""
    picked = ring.flip(-2)[..., ::stride, :].flip(-2)
    return picked.reshape(*picked.shape[:-2], -1)


class PPOMemory(PPO):
    """PPO on a history of observations (see the module docstring)."""

    Config = PPOMemoryConfig
    obs_key = "history"

    def observed_shapes(self, task):
        shapes = super().observed_shapes(task)
        return replace(shapes, obs_dim={g: d * self.cfg.frames for g, d in shapes.obs_dim.items()})

    def __init__(self, task, config: PPOMemoryConfig, seed: int):
        self.cfg = config
        super().__init__(task, config, seed)
        self.rings = None
        """Group -> ``[num_envs, 1, L, d]`` float32: the recent observations of every world."""

    def _fresh(self, obs: torch.Tensor) -> torch.Tensor:
        """A ring for observations ``[N, 1, d]``: each repeated L times."""
        length = ring_length(self.cfg.frames, self.cfg.stride)
        return obs.unsqueeze(-2).expand(*obs.shape[:-1], length, obs.shape[-1]).clone()

    def _write_history(self, td) -> None:
        for g in self.groups:
            td[g, self.obs_key] = history(self.rings[g], self.cfg.stride)

    def collect(self, env, td, progress=None):
        """PPO's collection, with the history of every step written beside its observation (at
        the step and at its ``next``), the rings advanced and refilled where an episode ended."""
        if self.rings is None:  # a new run: every world's first observation
            self.rings = {g: self._fresh(td[g, "observation"]) for g in self.groups}
        self._write_history(td)
        steps = []
        with torch.no_grad():
            for _ in range(self.cfg.rollout_len):
                self.act(td)
                out, td = env.step_and_maybe_reset(td)
                done = out["next", "done"].reshape(-1, 1, 1, 1)
                for g in self.groups:
                    new = out["next", g, "observation"].unsqueeze(-2)
                    ring = torch.cat([self.rings[g][..., 1:, :], new], dim=-2)
                    out["next", g, self.obs_key] = history(ring, self.cfg.stride)
                    self.rings[g] = torch.where(done, self._fresh(td[g, "observation"]), ring)
                self._write_history(td)
                steps.append(out)
                if progress is not None:
                    progress(self.cfg.num_envs)
        return torch.stack(steps, dim=1), td

    def state_dict(self) -> dict:
        state = super().state_dict()
        if self.rings is not None:
            state.update({f"ring__{g}": self.rings[g].numpy().copy() for g in self.groups})
        return state

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        if all(f"ring__{g}" in state for g in self.groups):
            self.rings = {g: torch.from_numpy(np.array(state[f"ring__{g}"], dtype=np.float32))
                          for g in self.groups}
        else:  # the run's first checkpoint, before any step
            self.rings = None

    @classmethod
    def load_policy(cls, run_dir, task) -> "HistoryPolicy":
        cfg = read_policy(run_dir)[1]["config"]
        inner = ActorPolicy.load(run_dir)
        inner.stochastic = not cfg.get("eval_deterministic", False)
        inner.both_actions = True  # as PPO's: the evaluation reports sampled and mean actions
        return HistoryPolicy(inner, cfg["frames"], cfg["stride"])


class HistoryPolicy:
    """A saved ``ppo_memory`` actor on the single env: it keeps each agent's ring of recent
    observations (refilled at ``reset``) and hands the actor their history."""

    def __init__(self, inner: ActorPolicy, frames: int, stride: int):
        self.inner, self.frames, self.stride = inner, int(frames), int(stride)
        self.rings = {}

    @property
    def kind(self) -> str:
        return self.inner.kind

    @property
    def stochastic(self) -> bool:
        return self.inner.stochastic

    @stochastic.setter
    def stochastic(self, value: bool) -> None:
        self.inner.stochastic = bool(value)

    @property
    def both_actions(self) -> bool:
        return self.inner.both_actions

    def scripted_agents(self) -> dict:
        return {}

    def reset(self, seed: int) -> None:
        self.inner.reset(seed)
        self.rings = {}

    def act(self, obs: dict) -> dict:
        hist = {}
        for agent in self.inner.agents.values():
            x = torch.as_tensor(np.asarray(obs[agent], dtype=np.float32))
            ring = self.rings.get(agent)
            if ring is None:
                ring = x.expand(ring_length(self.frames, self.stride), x.shape[-1]).clone()
            else:
                ring = torch.cat([ring[1:], x[None]], dim=0)
            self.rings[agent] = ring
            hist[agent] = history(ring, self.stride).numpy()
        return self.inner.act(hist)
