"""Behaviour tests of the scripted toys and of the driver: numbers, seeded equality, errors."""

import math

import numpy as np
import pytest

from catmouse.behaviours import (SCRIPTED_TOYS, ChaserCat, CircleToy, Figure8Toy, RandomWalkToy, RunAwayToy,
                                 ScriptedDriver, StillToy, rollout)
from catmouse.behaviours.base import ScriptedPolicy, velocity_to_action
from catmouse.core.config import EnvConfig
from catmouse.env import parallel_env

MODES = ["discrete", "continuous"]


class SittingCat(ScriptedPolicy):
    """A cat that stays where it is (for watching the toys)."""
    role = "cat"

    def desired_velocity(self, world):
        return 0.0, 0.0


def trajectory(toy, mode, steps, cat_pos=(0.3, 0.3), toy_pos=(2.6, 1.5), layout="empty",
               seed=0, toy_kind="mouse"):
    env = parallel_env(action_mode=mode, layout=layout, toy=toy_kind, catch_distance=0.01, max_cycles=steps)
    pol = toy(env.config) if isinstance(toy, type) else toy
    d = ScriptedDriver(env, {"cat_0": SittingCat(env.config, "cat_0"), "mouse_0": pol})
    d.reset(seed=seed, options={"positions": {"cat_0": cat_pos, "mouse_0": toy_pos}})
    xs, bumps = [], 0
    while env.agents:
        info = d.step()[4]
        w = env.world
        xs.append((w.x[1], w.y[1], w.vx[1], w.vy[1]))
        bumps += info["mouse_0"]["bumps"]
    return np.array(xs), bumps


@pytest.mark.parametrize("mode", MODES)
def test_still_toy_stays_put(mode):
    xs, _ = trajectory(StillToy, mode, 30)
    assert np.all(xs[:, 0] == 2.6) and np.all(xs[:, 1] == 1.5)


@pytest.mark.parametrize("mode", MODES)
def test_circle_toy_runs_a_circle(mode):
    xs, bumps = trajectory(CircleToy, mode, 200)
    r = np.hypot(xs[50:, 0] - 2.0, xs[50:, 1] - 1.5)
    tol = 0.05 if mode == "continuous" else 0.12
    assert np.all(np.abs(r - 0.6) < tol)
    speed = np.hypot(xs[50:, 2], xs[50:, 3])
    assert abs(speed.mean() - 0.8) < (0.03 if mode == "continuous" else 0.15)
    # counter-clockwise: the angle keeps growing
    ang = np.unwrap(np.arctan2(xs[50:, 1] - 1.5, xs[50:, 0] - 2.0))
    assert ang[-1] - ang[0] > 2 * math.pi
    assert bumps == 0


@pytest.mark.parametrize("mode", MODES)
def test_figure8_toy_tracks_its_lissajous_curve(mode):
    xs, _ = trajectory(Figure8Toy, mode, 300, toy_pos=(2.0, 1.5))
    x, y = xs[100:, 0] - 2.0, xs[100:, 1] - 1.5
    tol = 0.06 if mode == "continuous" else 0.15
    assert abs(x.max() - 1.2) < tol and abs(x.min() + 1.2) < tol
    assert abs(y.max() - 0.6) < tol and abs(y.min() + 0.6) < tol
    # a figure-8: y = b sin(2 asin(x / a)) up to the branch, i.e. |y| <= 2 b |x| / a (1 - ...) near the centre
    near_centre = np.abs(x) < 0.1
    assert near_centre.any() and np.all(np.abs(y[near_centre]) < 0.2)


@pytest.mark.parametrize("mode", MODES)
def test_random_walk_roams_and_turns_away_from_walls(mode):
    xs, _ = trajectory(RandomWalkToy, mode, 400, layout="living_room", seed=3, cat_pos=(1.2, 0.3))
    cells = {(int(x / 0.25), int(y / 0.25)) for x, y, _, _ in xs}
    assert len(cells) > 25  # it covers the room, it does not stick to a wall
    speed = np.hypot(xs[:, 2], xs[:, 3])
    assert (speed < 0.05).mean() < 0.4
    heading = np.arctan2(xs[:, 3], xs[:, 2])[speed > 0.5]
    assert np.ptp(np.unwrap(heading)) > math.pi  # it changes direction


@pytest.mark.parametrize("mode", MODES)
def test_run_away_toy_keeps_to_its_keep_away_circle(mode):
    xs, _ = trajectory(RunAwayToy, mode, 200, cat_pos=(2.0, 1.5), toy_pos=(2.0, 2.6))
    d = np.hypot(xs[40:, 0] - 2.0, xs[40:, 1] - 1.5)
    assert np.all(np.abs(d - 0.8) < 0.15)
    ang = np.unwrap(np.arctan2(xs[40:, 1] - 1.5, xs[40:, 0] - 2.0))
    assert abs(ang[-1] - ang[0]) > math.pi  # it circles the cat


def test_run_away_toy_flees_a_chaser_longer_than_a_still_toy_lasts():
    def mean_steps(toy_cls):
        env = parallel_env(layout="empty")
        d = ScriptedDriver(env, {"cat_0": ChaserCat(env.config, speed=1.2), "mouse_0": toy_cls(env.config)})
        return np.mean([rollout(d, seed=s)["length"] for s in range(4)])
    assert mean_steps(RunAwayToy) > 2 * mean_steps(StillToy)


@pytest.mark.parametrize("name", sorted(SCRIPTED_TOYS))
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("kind", ["mouse", "dot"])
def test_toys_are_deterministic_and_valid(name, mode, kind):
    def run():
        env = parallel_env(action_mode=mode, toy=kind)
        toy = SCRIPTED_TOYS[name](env.config)
        d = ScriptedDriver(env, {"cat_0": SittingCat(env.config, "cat_0"), "mouse_0": toy})
        d.reset(seed=11)
        out = []
        for _ in range(60):
            acts = d.actions()
            assert env.action_space("mouse_0").contains(acts["mouse_0"])
            env.step(acts)
            out.append((env.world.x[1], env.world.y[1]))
            if not env.agents:
                break
        return out
    assert run() == run()


@pytest.mark.parametrize("name", sorted(SCRIPTED_TOYS))
def test_toys_act_on_their_kinematic_observation(name):
    env = parallel_env(action_mode="continuous", layout="empty")
    obs, _ = env.reset(seed=0)
    a, b = SCRIPTED_TOYS[name](env.config), SCRIPTED_TOYS[name](env.config)
    a.reset(np.random.default_rng(1))
    b.reset(np.random.default_rng(1))
    for _ in range(5):
        wa, ob = a.act(env.world), b.act(obs["mouse_0"])
        np.testing.assert_allclose(wa, ob, atol=2e-3)
        obs = env.step({"cat_0": np.zeros(2, np.float32), "mouse_0": wa})[0]


@pytest.mark.parametrize("name", sorted(SCRIPTED_TOYS))
def test_toy_bad_input(name):
    env = parallel_env()
    with pytest.raises(ValueError, match="toy policy"):
        SCRIPTED_TOYS[name](env.config, "cat_0")
    toy = SCRIPTED_TOYS[name](env.config)
    toy.reset(np.random.default_rng(0))
    with pytest.raises(ValueError, match="shape"):
        toy.act(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match="WorldState or an observation"):
        toy.act(object())


def test_toy_parameters_are_checked():
    cfg = parallel_env().config
    with pytest.raises(ValueError, match="radius"):
        CircleToy(cfg, radius=-1)
    with pytest.raises(ValueError, match="centre"):
        CircleToy(cfg, centre=(9.0, 1.0))
    with pytest.raises(ValueError, match="must fit"):
        Figure8Toy(cfg, a=3.0)
    with pytest.raises(ValueError, match="alert_distance"):
        RunAwayToy(cfg, keep_away=1.0, alert_distance=0.5)
    with pytest.raises(ValueError, match="pause_probability"):
        RandomWalkToy(cfg, pause_probability=2.0)


def test_discrete_actions_average_to_the_desired_velocity():
    # error diffusion: 0.7 m/s on levels 1.5 m/s apart
    level, res, total = (0, 0), (0.0, 0.0), 0.0
    from catmouse.core import rules as R
    for _ in range(200):
        a, level, res = velocity_to_action(True, 3.0, level, 0.7, 0.0, res)
        total += R.target_velocity_discrete(level[0], level[1], 3.0)[0]
    assert abs(total / 200 - 0.7) < 0.02
    a, _, _ = velocity_to_action(False, 3.0, (0, 0), 6.0, 0.0)
    assert a.dtype == np.float32 and a.tolist() == [1.0, 0.0]
    with pytest.raises(ValueError, match="not finite"):
        velocity_to_action(False, 3.0, (0, 0), math.nan, 0.0)


# --------------------------------------------------------------------------- driver
def test_driver_seeding_is_deterministic_and_leaves_the_env_rng_alone():
    env1, env2 = parallel_env(), parallel_env()
    d = ScriptedDriver(env1, {"cat_0": ChaserCat(env1.config), "mouse_0": RandomWalkToy(env1.config)})
    d.reset(seed=4)
    env2.reset(seed=4)
    assert env1.np_random.bit_generator.state == env2.np_random.bit_generator.state
    a = rollout(d, seed=4)
    b = rollout(d, seed=4)
    assert a == b
    # seedless resets after a seeded one continue deterministically
    d2 = ScriptedDriver(parallel_env(), {"cat_0": ChaserCat(env1.config),
                                         "mouse_0": RandomWalkToy(env1.config)})
    d.reset(seed=9)
    d2.reset(seed=9)
    assert rollout(d) == rollout(d2)


def test_driver_feeds_interest_and_checks_its_input():
    from catmouse.behaviours import StalkingCat
    env = parallel_env()
    cat = StalkingCat(env.config)
    d = ScriptedDriver(env, {"cat_0": cat, "mouse_0": StillToy(env.config)})
    d.reset(seed=0)
    for _ in range(5):
        d.step()
    assert env.world.interest[0] == cat.interest < 0.8
    with pytest.raises(ValueError, match="scripted policy"):
        d.step({"mouse_0": 4})
    with pytest.raises(ValueError, match="not an agent"):
        ScriptedDriver(env, {"cat_7": cat})
    with pytest.raises(ValueError, match="built for agent"):
        ScriptedDriver(env, {"mouse_0": cat})
    with pytest.raises(ValueError, match="reset"):
        ScriptedDriver(env, {"cat_0": object()})
    # a free agent: the caller acts for it
    d = ScriptedDriver(env, {"cat_0": ChaserCat(env.config)})
    assert d.free_agents == ["mouse_0"]
    d.reset(seed=0)
    with pytest.raises(ValueError, match="mouse_0"):
        d.step({})
    d.step({"mouse_0": 4})


@pytest.mark.parametrize("mode", ["continuous", "discrete"])
def test_noisy_policy_plays_noise_keeps_the_intended_action_and_the_policys_own_draws(mode):
    from catmouse.behaviours.base import NoisyPolicy
    from catmouse.core.rules import N_ACTIONS
    cfg = EnvConfig(action_mode=mode)
    env = parallel_env(cfg)
    env.reset(seed=1)
    plain = RandomWalkToy(cfg)
    noisy = NoisyPolicy(RandomWalkToy(cfg), 0.5)
    plain.reset(np.random.default_rng(7).spawn(2)[0])  # the generator NoisyPolicy.reset gives its policy
    noisy.reset(np.random.default_rng(7))
    played, meant = [], []
    for _ in range(200):
        meant_by_plain = plain.act(env.world)
        a = noisy.act(env.world)
        # same draws as without noise
        assert np.array_equal(np.asarray(noisy.intended), np.asarray(meant_by_plain))
        played.append(a)
        meant.append(noisy.intended)
    played, meant = np.asarray(played), np.asarray(meant)
    if mode == "continuous":
        assert played.dtype == np.float32 and played.shape == (200, 2) and np.abs(played).max() <= 1.0
        d = played - meant
        assert 0.3 < d.std() < 0.55 and abs(d.mean()) < 0.1
    else:
        changed = np.mean(played != meant)
        assert 0.3 < changed < 0.6 and set(played.tolist()) <= set(range(N_ACTIONS))
    assert noisy.agent == "mouse_0" and noisy.role == "toy"  # the wrapped policy's attributes
    with pytest.raises(ValueError, match="noise=-0.1"):
        NoisyPolicy(plain, -0.1)
