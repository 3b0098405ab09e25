"""The Gymnasium single-agent view and its registered ids."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import catmouse  # noqa: F401  registers the ids
from catmouse.behaviours import ChaserCat, StalkingCat
from catmouse.wrappers.registration import ENV_IDS
from catmouse.tasks import TASKS
from catmouse.wrappers import Discretize, SingleAgentEnv


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_registered_ids_pass_check_env(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # check_env's warnings count as failures
        check_env(env.unwrapped)
    assert env.spec.id == env_id and env_id == f"catmouse/{ENV_IDS[env_id]}"


def test_every_single_learner_task_has_its_gym_id():
    assert sorted(ENV_IDS.values()) == sorted(t.name for t in TASKS.values() if len(t.learners) == 1)
    assert "catmouse/toy_vs_stalker-v0" in ENV_IDS and "catmouse/playmeow_dot-v1" in ENV_IDS


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_the_gym_env_plays_the_runners_task(env_id):
    """Same seed and actions: the Gymnasium env and the runner's stepper of the task give the same
    episode (observations, rewards, ends)."""
    task = TASKS[ENV_IDS[env_id]]
    (agent,) = task.learners
    genv = gym.make(env_id)
    env = task.make_env()
    stepper = task.make_stepper(env)
    rng = np.random.default_rng(0)
    for seed in (5, 6):
        gobs, _ = genv.reset(seed=seed)
        obs, _ = stepper.reset(seed=seed)
        assert np.array_equal(gobs, obs[agent])
        for _ in range(150):
            act = _action(genv.action_space, rng)
            gobs, grew, gterm, gtrunc, ginfo = genv.step(act)
            obs, rew, term, trunc, infos = stepper.step({agent: act})
            assert np.array_equal(gobs, obs[agent]) and grew == rew[agent]
            assert (gterm, gtrunc, ginfo["end_reason"]) == (term[agent], trunc[agent],
                                                            infos[agent]["end_reason"])
            if gterm or gtrunc:
                break


def _action(space, rng):
    if hasattr(space, "n"):
        return int(rng.integers(space.n))
    return rng.uniform(-1, 1, space.shape).astype(np.float32)


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_same_seed_same_actions_same_episode(env_id):
    def run():
        env = gym.make(env_id)
        env.action_space.seed(7)
        obs, _ = env.reset(seed=3)
        out, done = [obs], False
        while not done and len(out) < 120:
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            out.append(np.concatenate([obs, [r]]))
            done = term or trunc
        return np.concatenate(out), info["end_reason"]
    (a, ea), (b, eb) = run(), run()
    assert np.array_equal(a, b) and ea == eb


def test_episode_end_and_info():
    env = SingleAgentEnv(layout="empty")
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert set(info["others"]) == {"cat_0"} and "reward_terms" in info
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(4)
        done = term or trunc
    # a toy that never moves: the stalker walks away
    assert term and info["end_reason"] == "abandoned"
    assert isinstance(env.policies["cat_0"], StalkingCat)
    with pytest.raises(ValueError):
        env.step(4)


def test_a_cat_against_a_scripted_toy_and_a_ready_policy():
    env = SingleAgentEnv(agent="cat_0", layout="living_room")
    assert env.action_space == gym.spaces.Discrete(9)
    assert env.observation_space.shape == (19,)
    obs, info = env.reset(seed=1)
    assert "mouse_0" in info["others"]
    chaser = ChaserCat(env.config)
    env2 = SingleAgentEnv(agent="mouse_0", opponents={"cat_0": chaser}, layout="living_room")
    assert env2.policies["cat_0"] is chaser


def test_rgb_render():
    env = gym.make("catmouse/toy_vs_stalker-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    env.close()


def test_bad_arguments():
    with pytest.raises(ValueError, match="agent="):
        SingleAgentEnv(agent="dog_0")
    with pytest.raises(ValueError, match="missing"):
        SingleAgentEnv(agent="mouse_0", opponents={})
    with pytest.raises(ValueError, match="not a scripted cat"):
        SingleAgentEnv(opponents={"cat_0": "tiger"})
    with pytest.raises(ValueError, match="not a scripted toy"):
        SingleAgentEnv(agent="cat_0", opponents={"mouse_0": "stalker"})
    with pytest.raises(ValueError, match="opponent_params"):
        SingleAgentEnv(opponent_params={"mouse_0": {}})
    with pytest.raises(ValueError, match="walk_speed"):
        SingleAgentEnv(opponent_params={"cat_0": {"walk_speed": -1.0}})
    with pytest.raises(ValueError, match="action"):
        env = SingleAgentEnv()
        env.reset(seed=0)
        env.step(12)


def test_discretize_is_re_exported():
    assert Discretize.__module__ == "catmouse.learning.discretize"
