"""The oracle toy (catmouse.behaviours.oracle): the ceiling of the suite."""

import math

import pytest

from catmouse.behaviours import (ChaserCat, CircleToy, Habituation, PopulationCat, RandomWalkToy, RunAwayToy,
                                 ScriptedDriver, StalkingCat, rollout)
from catmouse.behaviours.oracle import OracleToy, clone_policy, kinematic_step
from catmouse.env import parallel_env
from catmouse.tasks import get_task


def _driver(env, toy_cls, cat=None, **toy_kw):
    cat = cat or StalkingCat(env.config, "cat_0")
    toy = OracleToy(env.config, cat=cat, **toy_kw) if toy_cls is OracleToy else toy_cls(env.config)
    return ScriptedDriver(env, {"cat_0": cat, "mouse_0": toy}), cat, toy


def _session(env, driver, seed, steps):
    """Positions of both bodies and the engaged steps over `steps` steps of a seeded session."""
    driver.reset(seed=seed)
    out, engaged = [], 0
    for _ in range(steps):
        acts = driver.actions()
        assert env.action_space("mouse_0").contains(acts["mouse_0"])
        env.step(acts)
        engaged += env.world.engaged[0]
        out.append((env.world.x[0], env.world.y[0], env.world.x[1], env.world.y[1]))
        if not env.agents:
            break
    return out, engaged


def test_oracle_is_deterministic_for_a_seed():
    runs = []
    for _ in range(2):
        env = get_task("playmeow_dot-v1").make_env()
        driver, _, toy = _driver(env, OracleToy)
        runs.append(_session(env, driver, seed=5, steps=40))
        assert toy.plans == len(runs[-1][0]) and toy.resyncs == 0  # the replayed cat was the true one
    assert runs[0] == runs[1]


@pytest.mark.parametrize("mode", ["continuous", "discrete"])
@pytest.mark.parametrize("kind", ["dot", "mouse"])
def test_oracle_actions_are_valid(mode, kind):
    env = parallel_env(action_mode=mode, toy=kind, layout="living_room", max_cycles=40)
    driver, _, _ = _driver(env, OracleToy)
    positions, _ = _session(env, driver, seed=3, steps=40)  # asserts every action is in the space
    assert len(positions) == 40 or env.world.paw_on_toy[0]  # a toy mouse may be caught


def test_oracle_does_not_touch_the_cat():
    """Planning leaves the true cat's state and generator as they were: the cat plays the same
    session against the oracle's moves replayed as plain actions."""
    env = get_task("playmeow_dot-v1").make_env()
    driver, cat, _ = _driver(env, OracleToy, cat=StalkingCat(env.config, "cat_0", pounce_error=0.3))
    driver.reset(seed=8)
    actions, interest = [], []
    for _ in range(50):
        acts = driver.actions()
        actions.append(acts["mouse_0"])
        interest.append(cat.interest)
        env.set_interest("cat_0", cat.interest)  # what the driver's step does before env.step
        env.step(acts)
    replay = ScriptedDriver(env, {"cat_0": StalkingCat(env.config, "cat_0", pounce_error=0.3)})
    replay.reset(seed=8)
    for a, i in zip(actions, interest):
        replay.step({"mouse_0": a})
        assert replay.policies["cat_0"].interest == i


def test_oracle_beats_random_walk_and_circle():
    """On short seeded sessions the oracle keeps the stalking cat engaged far longer."""
    env = get_task("playmeow_dot-v1").make_env(max_cycles=100)
    engaged = {}
    for cls in (OracleToy, RandomWalkToy, CircleToy):
        driver, _, _ = _driver(env, cls)
        engaged[cls.__name__] = sum(rollout(driver, seed=s)["engagement_s"] for s in (0, 1, 2)) / 3
    best_scripted = max(engaged["RandomWalkToy"], engaged["CircleToy"])
    assert engaged["OracleToy"] > best_scripted + 3.0, engaged
    assert engaged["OracleToy"] > 0.8 * 10.0, engaged  # engaged most of the 10 s


def test_oracle_plans_for_habituation():
    """With a habituation shared across sessions the oracle still plays (the clone's habituation
    is a copy: planning does not habituate the true cat)."""
    env = get_task("playmeow_dot-v1").make_env(max_cycles=60)
    h = Habituation()
    driver, cat, _ = _driver(env, OracleToy, cat=StalkingCat(env.config, "cat_0", habituation=h))
    m = rollout(driver, seed=2)
    # the true cat habituates only by its own engaged steps, dH/dt = rate (1 - H), each counted at
    # the cat's next decision (so not the session's last step)
    played = m["engagement_s"] - env.config.dt * env.world.engaged[0]
    assert h.level == pytest.approx(1 - math.exp(-h.rate * played), rel=1e-9)
    assert m["engagement_s"] > 3.0


def _mouse_days(max_cycles):
    env = get_task("mouse_days-v0").make_env(max_cycles=max_cycles)
    name, params = get_task("mouse_days-v0").scripted["cat_0"]
    return env, PopulationCat(env.config, "cat_0", **dict(params, draw="cycle"))


def test_mouse_oracle_is_deterministic_and_plans_every_other_step_when_safe():
    runs = []
    for _ in range(2):
        env, cat = _mouse_days(40)
        toy = OracleToy(env.config, cat=cat)
        assert toy.mouse and toy.mouse_steps == 15 and toy.horizon_steps == 4
        assert [len(m) for m in toy.moves] == [1 + 4, 1 + 4]  # stop and 4 headings at the top speed
        driver = ScriptedDriver(env, {"cat_0": cat, "mouse_0": toy})
        positions, _ = _session(env, driver, seed=3, steps=40)
        runs.append(positions)
        assert toy.resyncs == 0 and sorted(toy._shadows) == ["circle", "run_away"]
        assert len(positions) / 2 <= toy.plans < len(positions)  # every step only in the DANGER phases
    assert runs[0] == runs[1]
    every = OracleToy(env.config, cat=cat, mouse_replan=1, mouse_policies=())
    driver = ScriptedDriver(env, {"cat_0": cat, "mouse_0": every})
    positions, _ = _session(env, driver, seed=3, steps=10)
    assert every.plans == len(positions) and every._shadows.keys() == {"run_away"}  # the tail only
    assert toy.mouse_physics and toy.catch_margin == 0.05  # the env's physics in the rollouts
    kinematic = OracleToy(env.config, cat=cat, mouse_physics=False)
    assert kinematic.catch_margin == 0.15
    driver = ScriptedDriver(env, {"cat_0": cat, "mouse_0": kinematic})
    other, _ = _session(env, driver, seed=3, steps=40)
    assert kinematic._world is None and kinematic.plans > 0 and other != runs[0]


def test_mouse_oracle_outlasts_run_away():
    """On four seeded 10 s sessions with the days task's train cats the oracle keeps the cat
    engaged far longer than run-away, and is caught no sooner."""
    got = {}
    for cls in (RunAwayToy, OracleToy):
        env, cat = _mouse_days(100)
        toy = OracleToy(env.config, cat=cat) if cls is OracleToy else cls(env.config)
        driver = ScriptedDriver(env, {"cat_0": cat, "mouse_0": toy})
        rows = [rollout(driver, seed=s) for s in range(4)]
        got[cls.__name__] = (sum(r["engagement_s"] for r in rows), sum(r["duration_s"] for r in rows))
    (o_eng, o_dur), (r_eng, r_dur) = got["OracleToy"], got["RunAwayToy"]
    assert o_eng > 1.3 * r_eng and o_eng > r_eng + 2.0, got
    assert o_dur >= r_dur, got


def test_clone_policy_steps_like_the_original_and_apart_from_it():
    env = get_task("playmeow_dot-v1").make_env()
    cat = StalkingCat(env.config, "cat_0", habituation=Habituation())
    driver, _, _ = _driver(env, RandomWalkToy, cat=cat)
    driver.reset(seed=4)
    for _ in range(30):
        driver.step()
    twin = clone_policy(cat)
    def state(c):
        return c.interest, c.phase, list(c._path), c.rng.bit_generator.state, dict(c.habituation.levels)
    before = state(cat)
    world = env.world
    outs = [twin.desired_velocity(world) for _ in range(5)]
    assert state(cat) == before
    assert [cat.desired_velocity(world) for _ in range(5)] == outs  # the same decisions, bit for bit
    assert twin.interest == cat.interest and twin.habituation is not cat.habituation


def test_kinematic_step():
    # within a_max·dt the command is reached; the position moves by the mean velocity
    assert kinematic_step(1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.1, 40.0, 0.01, 4.0, 3.0) == pytest.approx(
        (1.05, 1.0, 1.0, 0.0))
    # beyond it the change is capped at a_max·dt
    x, y, vx, vy = kinematic_step(1.0, 1.0, 0.0, 0.0, 3.0, 4.0, 0.1, 10.0, 0.1, 4.0, 3.0)
    assert math.hypot(vx, vy) == pytest.approx(1.0) and vy / vx == pytest.approx(4 / 3)
    # the walls stop it
    x, y, vx, vy = kinematic_step(3.85, 1.0, 2.0, 0.0, 2.0, 0.0, 0.1, 10.0, 0.12, 4.0, 3.0)
    assert (x, vx) == (pytest.approx(3.88), 0.0)


def test_oracle_bad_input():
    env = get_task("playmeow_dot-v1").make_env()
    cat = StalkingCat(env.config, "cat_0")
    with pytest.raises(ValueError, match="interest model"):
        OracleToy(env.config, cat=ChaserCat(env.config, "cat_0"))
    with pytest.raises(TypeError):
        OracleToy(env.config)  # the cat is required
    for field, value in (("horizon", 0.0), ("directions", 0), ("speeds", (-1.0,)), ("end_penalty", -1.0),
                         ("speeds", 3)):
        with pytest.raises(ValueError, match=field):
            OracleToy(env.config, cat=cat, **{field: value})
    with pytest.raises(ValueError, match="toy policy"):
        OracleToy(env.config, "cat_0", cat=cat)
    two = parallel_env(n_cats=2)
    with pytest.raises(ValueError, match="n_cats"):
        OracleToy(two.config, cat=StalkingCat(two.config, "cat_0"))
    other = parallel_env(toy="mouse")
    with pytest.raises(ValueError, match="another env config"):
        OracleToy(other.config, cat=cat)
    assert [len(m) for m in OracleToy(env.config, cat=cat).moves] == [1 + 12, 1 + 12]
    mouse = get_task("toy_vs_stalker-v0").make_env()
    mcat = StalkingCat(mouse.config, "cat_0")
    for field, value in (("mouse_horizon", 0.2), ("mouse_policies", "run_away"),
                         ("mouse_policies", ("laser",)),
                         ("mouse_tail", "still"), ("catch_margin", -0.1), ("mouse_speeds", (0.0,)),
                         ("mouse_replan", 0), ("mouse_physics", "yes")):
        with pytest.raises(ValueError, match=field):
            OracleToy(mouse.config, cat=mcat, **{field: value})
