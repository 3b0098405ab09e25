"""PPO with a memory (agents.ppo_memory): the history its networks read, the same in training
(batched, rings refilled where an episode ends) and in evaluation (the saved policy's own ring)."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from agents.ppo_memory import HistoryPolicy, PPOMemoryConfig, history, ring_length  # noqa: E402


def test_history_picks_every_stride_th_observation_oldest_first():
    ring = torch.arange(7, dtype=torch.float32).reshape(7, 1)  # observations 0..6, one number each
    assert ring_length(3, 3) == 7
    assert history(ring, 3).tolist() == [0.0, 3.0, 6.0]
    assert history(ring, 1).tolist() == list(map(float, range(7)))
    batched = torch.stack([ring, ring + 10])  # [2, 7, 1]
    assert history(batched, 3).tolist() == [[0.0, 3.0, 6.0], [10.0, 13.0, 16.0]]


class _Echo:
    """An ActorPolicy stand-in that returns what it was given."""

    agents = {"mouse": "mouse_0"}
    kind = "deterministic"
    stochastic = False
    both_actions = True

    def reset(self, seed):
        pass

    def act(self, obs):
        return dict(obs)


def test_the_saved_policy_reads_the_history_training_read():
    """Observations 1, 2, 3, ... through HistoryPolicy: the first fills the ring; then the
    history is every 2nd of the last 5, as in training; a reset starts a fresh ring."""
    policy = HistoryPolicy(_Echo(), frames=3, stride=2)
    assert policy.both_actions and not policy.stochastic  # the evaluation plays it both ways
    policy.stochastic = True
    assert policy.inner.stochastic is True
    policy.reset(0)
    seen = [policy.act({"mouse_0": np.array([float(t), -float(t)])})["mouse_0"] for t in range(1, 7)]
    assert seen[0].tolist() == [1, -1, 1, -1, 1, -1]
    assert seen[2].tolist() == [1, -1, 1, -1, 3, -3]
    assert seen[5].tolist() == [2, -2, 4, -4, 6, -6]
    policy.reset(1)
    assert policy.act({"mouse_0": np.array([9.0, 9.0])})["mouse_0"].tolist() == [9.0] * 6


def test_training_rings_refill_where_an_episode_ended():
    """One collect on a tiny batched task: each step's history ends with that step's observation,
    and a world whose episode just ended starts its next history from its first observation."""
    from agents.ppo_memory import PPOMemory
    from catmouse.tasks import TASKS
    from catmouse.torchrl import make_env
    task = TASKS["toy_vs_stalker-v0"]
    cfg = PPOMemoryConfig(num_envs=4, rollout_len=40, minibatch_size=64, epochs=1,
                          hidden=(8,), frames=3, stride=2)
    learner = PPOMemory(task, cfg, seed=0)
    env = make_env(task, 4, seed=0)
    try:
        batch, _ = learner.collect(env, env.reset())
    finally:
        env.close()
    obs, hist = batch["mouse", "observation"], batch["mouse", "history"]  # [4, 40, 1, d], [4, 40, 1, 3d]
    d = obs.shape[-1]
    assert hist.shape[-1] == 3 * d
    assert torch.equal(hist[..., 2 * d:], obs)
    assert torch.equal(batch["next", "mouse", "history"][..., 2 * d:], batch["next", "mouse", "observation"])
    assert torch.equal(hist[:, 0, :, :d], obs[:, 0])  # the first step: the ring is the first observation
    done = batch["next", "done"].reshape(4, 40)
    ended = [(w, t) for w in range(4) for t in range(39) if done[w, t]]
    assert ended, "expected an episode to end in 40 steps of 4 worlds (toy_vs_stalker-v0 bumps)"
    for w, t in ended:
        first = obs[w, t + 1]
        assert torch.equal(hist[w, t + 1], first.repeat(1, 3))


def test_bad_memory_config_is_refused():
    with pytest.raises(ValueError, match="frames"):
        PPOMemoryConfig(frames=0).validate()
    with pytest.raises(ValueError, match="stride"):
        PPOMemoryConfig(stride=1.5).validate()
