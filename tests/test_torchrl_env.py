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
    info = {"reward_terms": {"alive": 5.0, "bump": 0.0}, "end_reason": "caught", "engaged": True, "tiredness": 3.0}
    assert numeric_info(info) == {"r_alive": 5.0, "r_bump": 0.0, "end_reason": END_REASONS.index("caught"),
                                  "engaged": 1.0, "tiredness": 3.0}
