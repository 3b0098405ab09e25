import warnings

import pytest

torchrl = pytest.importorskip("torchrl")

from torchrl.envs.utils import check_env_specs  # noqa: E402

from catmouse.wrappers.torchrl_env import END_REASONS, numeric_info, torchrl_env  # noqa: E402


@pytest.mark.parametrize("kw", [dict(), dict(action_mode="continuous", toy="dot", obs_mode="playmeow",
                                            rewards="playmeow", n_cats=2, window=3)])
def test_torchrl_wrapper_passes_check_env_specs(kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = torchrl_env(seed=0, max_cycles=40, **kw)
        assert set(env.group_map) == {"cat", "mouse"}
        check_env_specs(env)
        td = env.rollout(50)
    n = kw.get("n_cats", 1)
    assert td["cat", "observation"].shape[-2] == n
    term = "r_engaged" if kw.get("rewards") == "playmeow" else "r_alive"
    steps = td.shape[0]
    assert td["next", "mouse", "info", term].shape == (steps, 1)
    assert td["next", "mouse", "reward"].shape == (steps, 1, 1)
    # the reward is the sum of its terms, per step
    terms = [k for k in td["next", "mouse", "info"].keys() if k.startswith("r_")]
    total = sum(td["next", "mouse", "info", k] for k in terms)
    assert (total - td["next", "mouse", "reward"][..., 0]).abs().max() < 1e-4


def test_numeric_info_codes():
    info = {"reward_terms": {"alive": 5.0, "bump": 0.0}, "end_reason": "caught",
            "engaged": True, "tiredness": 3.0}
    assert numeric_info(info) == {"r_alive": 5.0, "r_bump": 0.0, "end_reason": END_REASONS.index("caught"),
                                  "engaged": 1.0, "tiredness": 3.0}


@pytest.mark.parametrize("task", ["playmeow_dot-v1", "cat_and_mouse-v0", "toy_vs_stalker-v0"])
def test_both_routes_pass_check_env_specs_with_the_same_groups_and_shapes(task):
    """The native batched env (catmouse.torchrl) and the PettingZooWrapper route over the single
    env (with the task's scripted agents inside, and the global state) have the same groups, and
    each group's observation, action and reward have the same shape per env."""
    from catmouse.torchrl import make_env
    from catmouse.wrappers.torchrl_env import task_torchrl_env
    native = make_env(task, 4, seed=0)
    check_env_specs(native)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        wrapped = task_torchrl_env(task, seed=0, return_state=True)
        check_env_specs(wrapped)
    assert set(native.groups) == set(wrapped.group_map)
    for g in native.groups:
        for spec, key in ((native.observation_spec, (g, "observation")), (native.action_spec, (g, "action")),
                          (native.reward_spec, (g, "reward"))):
            other = {"observation": wrapped.observation_spec, "action": wrapped.action_spec,
                     "reward": wrapped.reward_spec}[key[1]]
            assert spec[key].shape[1:] == other[key].shape, key
            assert spec[key].dtype == other[key].dtype, key
    assert native.with_state == (task == "cat_and_mouse-v0")  # the default: where several agents learn
    if native.with_state:
        assert native.observation_spec["state"].shape[1:] == wrapped.observation_spec["state"].shape


def test_native_env_restores_a_snapshot_mid_episode():
    from catmouse.torchrl import make_env
    a = make_env("playmeow_dot-v1", 4, seed=1)
    td = a.reset()
    for _ in range(30):  # no session ends this early on the task
        td = a.step_mdp(a.rand_step(td))
    blob = a.snapshot()
    a.refresh()
    b = make_env("playmeow_dot-v1", 4, seed=2)
    b.restore(blob)
    assert (b.reset()["mouse", "observation"] == td["mouse", "observation"]).all()
    act = td.select(("mouse", "action"))
    ra, rb = a.step(act.clone()), b.step(act.clone())
    assert (ra["next", "mouse", "observation"] == rb["next", "mouse", "observation"]).all()
