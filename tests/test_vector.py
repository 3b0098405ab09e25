"""The Gymnasium vector view of the batched env (catmouse.wrappers.vector)."""

import gymnasium as gym
import numpy as np
import pytest

import catmouse  # noqa: F401  (registers the Gymnasium ids)
from catmouse.tasks import get_task
from catmouse.wrappers.vector import make_vector_env


@pytest.mark.parametrize("task", ["playmeow_dot-v1", "toy_vs_stalker-v0"])
def test_vector_env_spaces_steps_and_same_step_autoreset(task):
    single = gym.make(get_task(task).gym_id)
    venv = make_vector_env(task, 8, seed=0)
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    obs, _ = venv.reset()
    assert obs.shape == (8,) + single.observation_space.shape and obs in venv.observation_space
    venv.action_space.seed(0)
    ended = 0
    for _ in range(300):
        obs, rew, term, trunc, infos = venv.step(venv.action_space.sample())
        assert obs in venv.observation_space and rew.shape == (8,) and rew.dtype == np.float32
        if (term | trunc).any():
            done = term | trunc
            assert infos["_final_obs"].tolist() == done.tolist()
            assert len(infos["episode"]) == int(done.sum())
            # a new episode's first observation
            assert not np.array_equal(infos["final_obs"][done], obs[done])
            ended += int(done.sum())
    assert ended > 0


def test_vector_env_is_deterministic_for_a_seed_and_refuses_two_learners():
    def trace(seed):
        venv = make_vector_env("toy_vs_stalker-v0", 4, seed=seed)
        obs, _ = venv.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(50):
            obs, rew, term, trunc, _ = venv.step(rng.integers(9, size=4))
            out += [obs, rew, term, trunc]
        return out
    a, b, c = trace(3), trace(3), trace(4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))
    with pytest.raises(ValueError, match="2 agents learn"):
        make_vector_env("cat_and_mouse-v0", 2)
