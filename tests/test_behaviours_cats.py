"""Behaviour tests of the scripted cats: numbers, seeded equality, errors (never timing)."""

import math

import numpy as np
import pytest

from catmouse.behaviours import (SCRIPTED_CATS, ChaserCat, CircleToy, Habituation, PlayMeowCat, RunAwayToy,
                                 ScriptedDriver, StalkingCat, StalkingParams, StillToy)
from catmouse.behaviours.base import ScriptedPolicy
from catmouse.env import parallel_env
from catmouse.core.layouts import Box
from catmouse.core.state import WorldState

MODES = ["discrete", "continuous"]

PLAIN_CATS = sorted(set(SCRIPTED_CATS) - {"predicted", "external"})  # those two need a model or a callable
"""The cats that need no parameters (``predicted`` needs a trained model: tests/test_predictor.py)."""


def rng(seed=0):
    return np.random.default_rng(seed)


def world(cfg, cat=(1.0, 1.0), toy=(2.0, 1.0), toy_v=(0.0, 0.0), heading=0.0, shapes=()):
    return WorldState(x=[cat[0], toy[0]], y=[cat[1], toy[1]], vx=[0.0, toy_v[0]], vy=[0.0, toy_v[1]],
                      level_x=[0, 0], level_y=[0, 0], heading=[heading], tiredness=[0.0], interest=[1.0],
                      engaged=[False], since_engaged=[10.0], shapes=tuple(shapes))


def play(env, cat, toy, seed=0, options=None, max_steps=None):
    d = ScriptedDriver(env, {"cat_0": cat, "mouse_0": toy})
    d.reset(seed=seed, options=options)
    steps, info = 0, None
    while env.agents and (max_steps is None or steps < max_steps):
        info = d.step()[4]
        steps += 1
    return steps, info


# --------------------------------------------------------------------------- chaser
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("layout", ["empty", "living_room", "random"])
def test_chaser_catches_a_still_toy_quickly(mode, layout):
    caught = 0
    for seed in range(6):
        env = parallel_env(action_mode=mode, layout=layout)
        env.reset(seed=seed)
        w = env.world
        planner = ChaserCat(env.config).planner(w)
        nx, ny = planner.nearest_free(w.x[1], w.y[1])
        if math.hypot(nx - w.x[1], ny - w.y[1]) > env.config.catch_distance - 0.03:
            continue  # the toy spawned in a gap too narrow for the cat (under the armchair)
        steps, info = play(env, ChaserCat(env.config), StillToy(env.config), seed=seed)
        assert info["cat_0"]["end_reason"] == "caught", seed
        assert steps <= 40  # 4 s: at most ~4.5 m of path at up to 3 m/s
        caught += 1
    assert caught >= 4


@pytest.mark.parametrize("mode", MODES)
def test_chaser_goes_around_furniture(mode):
    # a wall of furniture between cat and toy: the straight line is blocked, the path goes round
    layout = [Box(2.0, 1.2, 0.6, 2.4)]
    env = parallel_env(action_mode=mode, layout=layout)
    opts = {"positions": {"cat_0": (0.8, 1.2), "mouse_0": (3.2, 1.2)}}
    steps, info = play(env, ChaserCat(env.config), StillToy(env.config), options=opts)
    assert info["cat_0"]["end_reason"] == "caught"
    assert steps <= 50
    planner = ChaserCat(env.config).planner(env.world)
    assert not planner.clear(0.8, 1.2, 3.2, 1.2)
    path = planner.path(0.8, 1.2, 3.2, 1.2)
    assert path and max(planner.centre(c)[1] for c in path) > 2.4  # over the top of the box


def test_chaser_without_interest_model_has_interest_one():
    env = parallel_env()
    play(env, ChaserCat(env.config), StillToy(env.config), max_steps=3)
    assert env.world.interest == [1.0]
    assert getattr(ChaserCat(env.config), "interest", None) is None


# --------------------------------------------------------------------------- stalker
def _stalker_duration(toy_cls, seeds, mode="discrete"):
    """Seconds until the stalker gives up (catches made impossible: catch distance 1 cm)."""
    out = []
    for s in seeds:
        env = parallel_env(action_mode=mode, catch_distance=0.01, layout="empty")
        steps, info = play(env, StalkingCat(env.config), toy_cls(env.config), seed=s)
        out.append((steps * env.config.dt, info["cat_0"]["end_reason"]))
    return out


def test_stalker_loses_interest_in_still_and_circle_sooner_than_in_run_away():
    seeds = range(4)
    still = _stalker_duration(StillToy, seeds)
    circle = _stalker_duration(CircleToy, seeds)
    run = _stalker_duration(RunAwayToy, seeds)
    assert all(r == "abandoned" for _, r in still)
    assert sum(r == "abandoned" for _, r in circle) >= 3
    mean = lambda v: sum(d for d, _ in v) / len(v)  # noqa: E731
    assert mean(still) < mean(run)
    assert mean(circle) < mean(run)
    assert sum(r == "abandoned" for _, r in run) < sum(r == "abandoned" for _, r in circle)


def test_stalker_never_hunts_a_toy_that_never_moves():
    env = parallel_env(layout="empty")
    cat = StalkingCat(env.config)
    steps, info = play(env, cat, StillToy(env.config), seed=1)
    p = cat.params
    # interest falls at loss_still from initial_interest to the env's abandon_below, nothing else
    expected = (p.initial_interest - env.config.abandon_below) / p.loss_still / env.config.dt
    assert info["cat_0"]["end_reason"] == "abandoned"
    assert abs(steps - expected) <= 2
    assert cat.pounces == 0
    assert cat.phase == "leave"


def _feed(cat, cfg, toy_path, cat_pos=(1.0, 1.5), shapes=()):
    """Feed the cat a toy moving through `toy_path` (list of (x, y, vx, vy)); return its interest."""
    cat.reset(rng())
    for x, y, vx, vy in toy_path:
        cat.act(world(cfg, cat=cat_pos, toy=(x, y), toy_v=(vx, vy), shapes=shapes))
    return cat.interest


def _line(x0, y0, vx, vy, n, dt=0.1):
    return [(x0 + vx * dt * k, y0 + vy * dt * k, vx, vy) for k in range(n)]


def test_stalker_interest_rises_with_prey_motion_and_falls_otherwise():
    env = parallel_env(layout="empty", toy="dot")
    cfg = env.config
    start = StalkingParams().initial_interest
    # away from the cat at a prey-like 0.6 m/s, zig-zagging (not predictable)
    zig = []
    x, y = 1.6, 1.5
    for k in range(30):
        vy = 0.4 if (k // 4) % 2 == 0 else -0.4
        zig.append((x, y, 0.5, vy))
        x, y = x + 0.05, y + vy * 0.1
    assert _feed(StalkingCat(cfg), cfg, zig) > start
    # still
    assert _feed(StalkingCat(cfg), cfg, [(2.5, 1.5, 0.0, 0.0)] * 30) < start
    # too fast: 3 m/s across the room
    assert _feed(StalkingCat(cfg), cfg, _line(0.5, 2.5, 3.0, 0.0, 10)) < start
    # at the cat
    assert _feed(StalkingCat(cfg), cfg, _line(3.5, 1.5, -0.6, 0.0, 30)) < start
    # out of reach: a dot zig-zagging over a table
    table = (Box(2.6, 1.5, 1.0, 1.0),)
    assert _feed(StalkingCat(cfg), cfg, [(2.4 + 0.1 * (k % 3), 1.5, 0.5, 0.0) for k in range(30)],
                 shapes=table) < start


def test_stalker_interest_rises_while_a_moving_toy_hides_behind_furniture():
    from catmouse.behaviours.control import visible
    env = parallel_env(layout="empty")
    cfg = env.config
    sofa = (Box(2.0, 1.5, 0.6, 1.2),)
    cat_pos = (1.0, 0.4)
    run = _line(2.6, 0.4, 0.0, 0.6, 10)           # in view, moving across
    hide = [(2.6, 1.5, 0.0, 0.0)] * 20            # behind the sofa, stopped
    assert visible(sofa, *cat_pos, *run[-1][:2]) and not visible(sofa, *cat_pos, *hide[0][:2])
    seen = _feed(StalkingCat(cfg), cfg, run, cat_pos=cat_pos, shapes=sofa)
    hidden = _feed(StalkingCat(cfg), cfg, run + hide, cat_pos=cat_pos, shapes=sofa)
    assert hidden > seen
    # the same stop in full view is a still toy: interest falls
    in_view = _feed(StalkingCat(cfg), cfg, run + [(2.6, 1.0, 0.0, 0.0)] * 20, cat_pos=cat_pos, shapes=sofa)
    assert in_view < seen
    # hidden for longer than hide_memory: interest ebbs again
    long_hidden = _feed(StalkingCat(cfg), cfg, run + hide * 4, cat_pos=cat_pos, shapes=sofa)
    assert long_hidden < hidden


def test_stalker_finds_a_fixed_circle_predictable_and_a_random_walk_not():
    from catmouse.behaviours import RandomWalkToy
    for mode in MODES:
        env = parallel_env(action_mode=mode, layout="empty", catch_distance=0.01)
        cat = StalkingCat(env.config, walk_away_below=0.0, walk_speed=0.0, stalk_speed=0.0, sprint_speed=0.0,
                          loss_predictable=0.0, loss_still=0.0)  # it only watches: the flag is tested
        flags = {}
        for name, toy in (("circle", CircleToy(env.config)), ("random", RandomWalkToy(env.config))):
            d = ScriptedDriver(env, {"cat_0": cat, "mouse_0": toy})
            d.reset(seed=2, options={"positions": {"cat_0": (0.3, 0.3), "mouse_0": (2.6, 1.5)}})
            seen = []
            for _ in range(250):
                if not env.agents:
                    break
                d.step()
                seen.append(cat.predictable)
            flags[name] = np.mean(seen[100:])
        assert flags["circle"] > 0.5, (mode, flags)
        assert flags["random"] < 0.2, (mode, flags)


def test_stalker_runs_the_hunting_sequence():
    env = parallel_env(layout="empty", catch_distance=0.01)
    cat = StalkingCat(env.config)
    d = ScriptedDriver(env, {"cat_0": cat, "mouse_0": RunAwayToy(env.config)})
    d.reset(seed=0)
    phases = []
    while env.agents and len(phases) < 400:
        d.step()
        phases.append(cat.phase)
    for ph in ("stalk", "crouch", "pounce", "recover"):
        assert ph in phases
    # a crouch comes before every pounce
    firsts = [i for i, p in enumerate(phases) if p == "pounce" and (i == 0 or phases[i - 1] != "pounce")]
    assert firsts and all(phases[i - 1] in ("crouch", "sprint") for i in firsts)
    assert cat.pounces == len(firsts)


def test_stalking_params_are_checked():
    with pytest.raises(ValueError, match="walk_speed"):
        StalkingParams(walk_speed=-1)
    with pytest.raises(ValueError, match="prey_speed"):
        StalkingParams(prey_speed=(2.0, 1.0))
    with pytest.raises(ValueError, match="crouch_distance"):
        StalkingParams(crouch_distance=3.0, stalk_distance=1.0)
    with pytest.raises(ValueError, match="initial_interest"):
        StalkingParams(initial_interest=1.5)
    env = parallel_env()
    with pytest.raises(ValueError, match="either params or"):
        StalkingCat(env.config, params=StalkingParams(), walk_speed=0.5)
    assert StalkingCat(env.config, walk_speed=0.5).params.walk_speed == 0.5


# --------------------------------------------------------------------------- habituation
def test_habituation_numbers():
    h = Habituation()
    for _ in range(3):
        h.play(120.0)  # three back-to-back sessions of two minutes of play
    assert h.appetite < 0.15
    r5, r35, day = h.rebound(300), h.rebound(35 * 60), h.rebound(86400)
    assert r5 > r35  # a 5-minute break restores more than a 25-45 minute one
    assert day > 0.99
    h.change_toy("feather")
    assert h.appetite == 1.0  # a new toy restores play
    h.change_toy("toy")
    a = h.appetite
    h.rest(300)
    assert h.appetite > a
    with pytest.raises(ValueError, match="rate"):
        Habituation(rate=0.0)
    with pytest.raises(ValueError, match="seconds"):
        h.rest(-1)


def test_habituation_carries_over_sessions():
    env = parallel_env(layout="empty", catch_distance=0.01)
    h = Habituation(rate=0.05)

    def session(seed):
        cat = StalkingCat(env.config, habituation=h)
        d = ScriptedDriver(env, {"cat_0": cat, "mouse_0": RunAwayToy(env.config)})
        d.reset(seed=seed)
        start = cat.interest
        steps = 0
        while env.agents:
            d.step()
            steps += 1
        return start, steps

    runs = [session(0) for _ in range(3)]  # back to back, the same room and start
    starts = [s for s, _ in runs]
    assert starts[0] > starts[1] > starts[2]
    assert runs[2][1] < runs[0][1]  # the third session is shorter than the first
    assert h.level > 0.5
    h.rest(300)
    assert session(0)[0] > starts[2]  # a 5-minute break restores some play


# --------------------------------------------------------------------------- PlayMeow's cat
def test_playmeow_interest_model_is_the_simulators():
    env = parallel_env(layout="empty", toy="dot", action_mode="continuous")
    cat = PlayMeowCat(env.config)
    cat.reset(rng())
    assert cat.interest == 1.0
    cat.act(world(env.config, cat=(1.0, 1.0), toy=(2.5, 1.0)))  # far: not engaged
    assert cat.interest == pytest.approx(0.99)
    cat.interest = 0.5
    cat.act(world(env.config, cat=(1.0, 1.0), toy=(1.2, 1.0)))  # within 0.3 m and interested
    assert cat.engaged and cat.interest == pytest.approx(0.55)
    cat.interest = 0.29
    cat.act(world(env.config, cat=(1.0, 1.0), toy=(1.2, 1.0)))  # close but not interested
    assert not cat.engaged and cat.interest == pytest.approx(0.28)


@pytest.mark.parametrize("mode", MODES)
def test_playmeow_cat_heads_for_a_near_dot_and_the_session_is_abandoned_without_play(mode):
    env = parallel_env(layout="empty", toy="dot", action_mode=mode, catch_distance=0.01)
    cat = PlayMeowCat(env.config)
    opts = {"positions": {"cat_0": (1.0, 1.5), "mouse_0": (2.2, 1.5)}}
    steps, info = play(env, cat, StillToy(env.config), options=opts, max_steps=8)
    assert env.world.x[0] > 1.3  # moved toward the dot 1.2 m away
    # a dot that stays out of reach: interest 1 - 0.01/step ends the session 'abandoned' at < 0.2
    env = parallel_env(layout="empty", toy="dot", action_mode=mode, catch_distance=0.01)
    far = {"positions": {"cat_0": (0.3, 0.3), "mouse_0": (3.7, 2.7)}}
    steps, info = play(env, PlayMeowCat(env.config), StillToy(env.config), options=far)
    assert info["cat_0"]["end_reason"] == "abandoned"
    assert steps in (80, 81)  # interest 1 - 0.01 k < 0.2 at k = 80 or 81 (float rounding)


# --------------------------------------------------------------------------- all cats
@pytest.mark.parametrize("name", PLAIN_CATS)
@pytest.mark.parametrize("mode", MODES)
def test_seeded_episodes_are_identical(name, mode):
    def run():
        env = parallel_env(action_mode=mode)
        d = ScriptedDriver(env, {"cat_0": SCRIPTED_CATS[name](env.config), "mouse_0": RunAwayToy(env.config)})
        d.reset(seed=5)
        xs = []
        while env.agents and len(xs) < 150:
            d.step()
            xs.append((tuple(env.world.x), tuple(env.world.y), tuple(env.world.interest)))
        return xs
    assert run() == run()


@pytest.mark.parametrize("name", PLAIN_CATS)
def test_cats_act_on_their_kinematic_observation(name):
    env = parallel_env(action_mode="continuous", layout="living_room")
    obs, _ = env.reset(seed=0)
    a = SCRIPTED_CATS[name](env.config)
    b = SCRIPTED_CATS[name](env.config)
    a.reset(rng(3))
    b.reset(rng(3))
    for _ in range(5):
        act_w = a.act(env.world)
        act_o = b.act(obs["cat_0"])
        assert env.action_space("cat_0").contains(act_o)
        np.testing.assert_allclose(act_w, act_o, atol=2e-3)
        obs = env.step({"cat_0": act_w, "mouse_0": np.zeros(2, np.float32)})[0]
        if not env.agents:
            break


@pytest.mark.parametrize("name", PLAIN_CATS)
def test_bad_input_raises(name):
    env = parallel_env()
    cat = SCRIPTED_CATS[name](env.config)
    with pytest.raises(ValueError, match="cat policy"):
        SCRIPTED_CATS[name](env.config, "mouse_0")
    with pytest.raises(ValueError, match="not an agent"):
        SCRIPTED_CATS[name](env.config, "cat_3")
    with pytest.raises(ValueError, match="EnvConfig"):
        SCRIPTED_CATS[name]({"action_mode": "discrete"})
    with pytest.raises(ValueError, match="Generator"):
        cat.reset(0)
    cat.reset(rng())
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        cat.act(obs["cat_0"][:-1])
    with pytest.raises(ValueError, match="shape"):
        cat.act(obs["mouse_0"])
    bad = obs["cat_0"].copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        cat.act(bad)
    pm = parallel_env(obs_mode="playmeow")
    cat2 = SCRIPTED_CATS[name](pm.config)
    cat2.reset(rng())
    with pytest.raises(ValueError, match="obs_mode='kinematic'"):
        cat2.act(pm.reset(seed=0)[0]["cat_0"])


def test_policy_base_needs_reset_before_act():
    env = parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="reset"):
        ChaserCat(env.config).act(env.world)
    assert issubclass(ChaserCat, ScriptedPolicy)


def test_planner_linspace_equals_numpy():
    from catmouse.behaviours.control import linspace

    rng = np.random.default_rng(5)
    for _ in range(2000):
        a = float(rng.uniform(0, 3))
        b = a + float(rng.choice([rng.uniform(1e-9, 1e-3), rng.uniform(0, 6)]))
        n = int(rng.integers(2, 300))
        assert np.array_equal(linspace(a, b, n), np.linspace(a, b, n)), (a, b, n)
    assert np.array_equal(linspace(0.0, 5e-324, 3), np.linspace(0.0, 5e-324, 3))  # the denormal case


def test_velocity_to_action_matches_the_levels_one_by_one():
    """The cached level targets give the same choice as computing every level's target."""
    from catmouse.core import rules as R
    from catmouse.behaviours.base import _LEVELS, velocity_to_action

    rng = np.random.default_rng(2)
    for _ in range(500):
        v_max = float(rng.choice([1.5, 3.0, 4.0]))
        level = tuple(int(v) for v in rng.integers(-2, 3, 2))
        vx, vy = (float(v) for v in rng.uniform(-1.2 * v_max, 1.2 * v_max, 2))
        act, new, res = velocity_to_action(True, v_max, level, vx, vy)
        best = min(_LEVELS, key=lambda lv: ((R.target_velocity_discrete(*lv, v_max)[0] - vx) ** 2
                                           + (R.target_velocity_discrete(*lv, v_max)[1] - vy) ** 2))
        step = tuple((b > a) - (b < a) for a, b in zip(level, best))
        assert act == (step[0] + 1) + 3 * (step[1] + 1) and new == (level[0] + step[0], level[1] + step[1])
        tx, ty = R.target_velocity_discrete(*new, v_max)
        h = v_max / R.MAX_LEVEL
        assert res == (min(max(vx - tx, -h), h), min(max(vy - ty, -h), h))
