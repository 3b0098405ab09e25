"""Bad input: a ValueError that names the field or the agent, and nothing half-applied."""

import copy
import re
from pathlib import Path

import numpy as np
import pytest

from catmouse.core.config import BodyConfig, RewardConfig
from catmouse.env import parallel_env


@pytest.mark.parametrize("kw,name", [
    (dict(action_mode="joystick"), "action_mode"),
    (dict(toy="ball"), "toy"),
    (dict(obs_mode="pixels"), "mode"),
    (dict(window=0), "window"),
    (dict(window=2.5), "window"),
    (dict(rewards="fun"), "rewards"),
    (dict(rewards=3), "rewards"),
    (dict(layout="kitchen"), "layout"),
    (dict(layout=[("box", 1, 1, 0.1, 1)]), "layout"),
    (dict(layout=[("triangle", 1, 1)]), "layout"),
    (dict(layout=[("box", 3.9, 1, 1, 1)]), "layout"),
    (dict(n_cats=0), "n_cats"),
    (dict(n_cats=True), "n_cats"),
    (dict(max_cycles=-1), "max_cycles"),
    (dict(control_hz=0), "control_hz"),
    (dict(physics_hz=55), "physics_hz"),
    (dict(render_mode="ascii"), "render_mode"),
    (dict(end_on_bump="yes"), "end_on_bump"),
    (dict(turn_taking=1), "turn_taking"),
    (dict(catch_distance=float("nan")), "catch_distance"),
    (dict(cat_body=BodyConfig(radius=0.12, v_max=20.0, a_max=10.0)), "cat_body"),
    (dict(colour="red"), "colour"),
])
def test_bad_config_names_the_field(kw, name):
    with pytest.raises(ValueError, match=re.escape(name)):
        parallel_env(**kw)


def test_bad_reward_config():
    with pytest.raises(ValueError, match="cat"):
        RewardConfig(cat={"alive": 1})
    with pytest.raises(ValueError, match="BodyConfig.v_max"):
        BodyConfig(radius=0.1, v_max=-1.0, a_max=1.0)


def snapshot(env):
    st = env.world
    phys = env.physics.peek()
    return copy.deepcopy(st.__dict__), phys, env.np_random.bit_generator.state, list(env.agents)


@pytest.mark.parametrize("mode,bad", [
    ("discrete", {"cat_0": 9, "mouse_0": 0}),
    ("discrete", {"cat_0": -1, "mouse_0": 0}),
    ("discrete", {"cat_0": 2.0, "mouse_0": 0}),
    ("discrete", {"cat_0": 1, "mouse_0": True}),
    ("discrete", {"cat_0": 1, "mouse_0": "4"}),
    ("continuous", {"cat_0": np.array([0.0, np.nan], np.float32), "mouse_0": np.zeros(2, np.float32)}),
    ("continuous", {"cat_0": np.zeros(2, np.float32), "mouse_0": np.array([np.inf, 0.0])}),
    ("continuous", {"cat_0": np.array([1.5, 0.0]), "mouse_0": np.zeros(2)}),
    ("continuous", {"cat_0": np.zeros(3), "mouse_0": np.zeros(2)}),
    ("continuous", {"cat_0": np.zeros((2, 1)), "mouse_0": np.zeros(2)}),
    ("continuous", {"cat_0": 0.5, "mouse_0": np.zeros(2)}),
])
def test_bad_action_names_the_agent_and_changes_nothing(mode, bad):
    e = parallel_env(action_mode=mode)
    e.reset(seed=0)
    good = {a: e.action_space(a).sample() for a in e.agents}
    e.step(good)
    before = snapshot(e)
    culprit = next(a for a in bad if not e.action_space(a).contains(bad[a]) or isinstance(bad[a], bool)
                   or (mode == "discrete" and not isinstance(bad[a], (int, np.integer))))
    with pytest.raises(ValueError, match=culprit):
        e.step(bad)
    after = snapshot(e)
    assert repr(before) == repr(after)


def test_action_for_a_dead_or_unknown_agent():
    e = parallel_env(max_cycles=1)
    e.reset(seed=0)
    with pytest.raises(ValueError, match="cat_7"):
        e.step({"cat_0": 4, "mouse_0": 4, "cat_7": 4})
    with pytest.raises(ValueError, match="mouse_0"):
        e.step({"cat_0": 4})
    e.step({"cat_0": 4, "mouse_0": 4})
    assert e.agents == []
    with pytest.raises(ValueError, match="cat_0"):
        e.step({"cat_0": 4, "mouse_0": 4})


def test_stepping_after_the_end_or_before_reset_raises_and_changes_nothing():
    e = parallel_env(max_cycles=2, layout="empty")
    with pytest.raises(ValueError, match=r"before reset\(\): call reset\(\) first"):
        e.step({"cat_0": 4, "mouse_0": 4})
    with pytest.raises(ValueError, match=r"call reset\(\) first"):
        e.state()
    e.reset(seed=0)
    e.step({"cat_0": 4, "mouse_0": 4})
    _, _, _, trunc, _ = e.step({"cat_0": 4, "mouse_0": 4})
    assert all(trunc.values()) and e.agents == []
    before = snapshot(e)
    for empty in ({}, {"cat_0": 4, "mouse_0": 4}, 5):  # {} used to go on simulating with fresh rewards
        with pytest.raises(ValueError, match="the episode has ended, call reset"):
            e.step(empty)
    assert repr(snapshot(e)) == repr(before) and e.world.step == 2


def test_bad_reset_options():
    e = parallel_env(layout=[("box", 2, 1.5, 1, 1)])
    with pytest.raises(ValueError, match="cat_0"):
        e.reset(seed=0, options={"positions": {"cat_0": (2.0, 1.5)}})
    with pytest.raises(ValueError, match="mouse_0"):
        e.reset(seed=0, options={"positions": {"mouse_0": (9.0, 1.5)}})
    with pytest.raises(ValueError, match="headings"):
        e.reset(seed=0, options={"headings": {"cat_0": float("nan")}})


def test_no_global_rng_in_the_library():
    pattern = re.compile(r"np\.random\.(seed|rand|randn|randint|random|normal|uniform|choice|shuffle|"
                         r"permutation)\b"
                         r"|(?<![\w.])random\.(random|randint|randrange|choice|choices|shuffle|uniform|gauss|"
                         r"sample|seed|getrandbits)\(|^\s*from random import|torch\.manual_seed",
                         re.M)
    samples = ("random.seed(1)\nx = random.random()\nself.rng.random()\nrng = random.Random(3)\n"
               "np.random.rand(2)\n")
    assert ([m.group(0) for m in pattern.finditer(samples)]
            == ["random.seed(", "random.random(", "np.random.rand"])
    root = Path(__file__).resolve().parents[1] / "catmouse"
    hits = [f"{p}:{m.group(0)}" for p in root.rglob("*.py") for m in pattern.finditer(p.read_text())]
    assert hits == []


def test_a_config_comes_back_from_its_json_and_a_damaged_one_is_refused():
    import json
    from catmouse.core.config import RoomConfig, config_from_jsonable, jsonable, make_config
    from catmouse.tasks import TASKS
    configs = [t.config for t in TASKS.values()] + [
        make_config(layout=[("box", 1, 1, 0.5, 0.5), ("circle", 2, 2, 0.3)], n_cats=2,
                    room=RoomConfig(keep_out=(((1, 1), (2, 1), (1.5, 2)),)))]
    for cfg in configs:
        assert config_from_jsonable(json.loads(json.dumps(jsonable(cfg)))) == cfg
    d = jsonable(make_config())
    with pytest.raises(ValueError, match="no field 'head_keep_out' of EnvConfig"):
        config_from_jsonable({k: v for k, v in d.items() if k != "head_keep_out"})
    with pytest.raises(ValueError, match=r"env_config.rewards: unknown field 'colour'"):
        config_from_jsonable({**d, "rewards": {**d["rewards"], "colour": 1}})
    with pytest.raises(ValueError, match="max_cycles"):  # the config's own checks still apply
        config_from_jsonable({**d, "max_cycles": 0})


@pytest.mark.parametrize("bad, value", [
    (("0.5", 0.1), "'0.5' is a str"),
    ((0.1, True), "True is a bool"),
    ([True, 0], "True is a bool"),
    (np.array([True, False]), "np.True_ is a bool"),
    (np.array(["0.5", "0.1"]), "np.str_('0.5') is a str_"),
    ((b"1", 0.0), "b'1' is a bytes"),
])
def test_continuous_action_of_strings_or_bools_is_refused(bad, value):
    """float() would take "0.5" and True; the env refuses them, naming the agent and the value."""
    e = parallel_env(action_mode="continuous")
    e.reset(seed=0)
    before = snapshot(e)
    with pytest.raises(ValueError) as info:
        e.step({"cat_0": np.zeros(2, np.float32), "mouse_0": bad})
    msg = str(info.value)
    assert msg.startswith("action for agent 'mouse_0'=") and value in msg and "not a number" in msg
    assert repr(snapshot(e)) == repr(before)
