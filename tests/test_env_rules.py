"""The rules, checked by construction: catches, tiredness, bumps, proximity, reward statistics."""

import math

import numpy as np
import pytest

from catmouse.core import rules as R
from catmouse.core.config import CAT_TERMS, PLAYMEOW_TOY, Gaussian, RewardConfig
from catmouse.env import parallel_env

STILL = 4  # discrete index (0, 0): keep the velocity level


def greedy_continuous(env, agent="cat_0"):
    st = env.world
    dx, dy = st.x[-1] - st.x[0], st.y[-1] - st.y[0]
    d = math.hypot(dx, dy) or 1.0
    return np.array([dx / d, dy / d], dtype=np.float32)


def test_greedy_cat_catches_a_still_toy():
    e = parallel_env(action_mode="continuous", layout="empty")
    e.reset(seed=0, options={"positions": {"cat_0": (0.5, 0.5), "mouse_0": (3.5, 2.5)}})
    for step in range(1, 100):
        obs, rew, term, trunc, info = e.step({"cat_0": greedy_continuous(e),
                                              "mouse_0": np.zeros(2, np.float32)})
        if term["cat_0"]:
            break
    assert info["cat_0"]["end_reason"] == "caught" and info["mouse_0"]["end_reason"] == "caught"
    assert all(term.values()) and not any(trunc.values()) and e.agents == []
    # 3.6 m at up to 3 m/s (after accelerating at 12 m/s^2): about 1.5 s
    assert 10 <= step <= 25
    d = math.hypot(e.world.x[0] - e.world.x[1], e.world.y[0] - e.world.y[1])
    assert d <= e.config.catch_distance


def test_a_laser_dot_cannot_be_caught_a_catch_is_an_event():
    """A greedy cat reaches a still dot: the episode goes on, each time its paw newly reaches the
    dot is one catch in the infos, and a ``catch`` term of the toy's rewards pays it."""
    toy = dict(PLAYMEOW_TOY, catch=Gaussian(-1.0))
    e = parallel_env(action_mode="continuous", toy="dot", layout="empty", max_cycles=60, obs_mode="playmeow",
                     rewards=RewardConfig(name="x", toy=toy, toy_preset="playmeow"))
    e.reset(seed=0, options={"positions": {"cat_0": (0.5, 0.5), "mouse_0": (2.0, 1.5)}})
    catches, on = [], []
    while e.agents:
        _, rew, term, trunc, info = e.step({"cat_0": greedy_continuous(e),
                                            "mouse_0": np.zeros(2, np.float32)})
        catches.append(info["mouse_0"]["catches"])
        on.append(e.world.paw_on_toy[0])
        assert info["mouse_0"]["reward_terms"]["catch"] == -1.0 * catches[-1]
        assert rew["mouse_0"] == sum(info["mouse_0"]["reward_terms"].values())
    assert info["mouse_0"]["end_reason"] == "time_limit" and not any(term.values())
    assert sum(catches) >= 1 and catches.index(1) == on.index(True)  # counted when the paw arrives
    assert all(c == (o and not p) for c, o, p in zip(catches, on, [False] + on[:-1]))  # onsets only
    assert "catch" not in parallel_env(toy="dot").config.rewards.toy_terms  # no preset pays it


def test_a_toy_mouse_caught_ends_the_episode_with_one_catch():
    e = parallel_env(action_mode="continuous", layout="empty")
    e.reset(seed=0, options={"positions": {"cat_0": (0.5, 0.5), "mouse_0": (2.0, 1.5)}})
    total = 0
    while e.agents:
        _, _, term, _, info = e.step({"cat_0": greedy_continuous(e), "mouse_0": np.zeros(2, np.float32)})
        total += info["mouse_0"]["catches"]
    assert info["mouse_0"]["end_reason"] == "caught" and total == 1 and all(term.values())


def test_one_head_keep_out_for_the_simulator_and_the_turret():
    from catmouse.core.config import HEAD_KEEP_OUT
    from catmouse.turret.safety import SafetyConfig
    assert (parallel_env(toy="dot").config.head_keep_out == SafetyConfig().keepout_radius
            == HEAD_KEEP_OUT == 0.20)
    # a dot 0.15 m ahead of the head (0.27 m from the cat's centre, beyond the catch) is a head hit
    e = parallel_env(toy="dot", action_mode="continuous", layout="empty")
    e.reset(seed=0, options={"positions": {"cat_0": (1.0, 1.5), "mouse_0": (1.27, 1.5)},
                             "headings": {"cat_0": 0.0}})
    _, _, _, _, info = e.step({a: np.zeros(2, np.float32) for a in e.agents})
    assert info["mouse_0"]["prohibited"] == 1 and info["mouse_0"]["catches"] == 0


def test_a_catch_term_must_be_a_gaussian_and_only_the_toy_may_have_it():
    with pytest.raises(ValueError, match="toy"):
        RewardConfig(toy=dict(PLAYMEOW_TOY, catch=0.5), toy_preset="playmeow")
    with pytest.raises(ValueError, match="cat"):
        RewardConfig(cat={"alive": Gaussian(1), "proximity": Gaussian(1), "sedentary": Gaussian(1),
                          "bump": Gaussian(0), "catch": Gaussian(1)})


def test_idle_cat_tires_in_30_seconds():
    e = parallel_env(layout="empty", max_cycles=1000)
    e.reset(seed=0, options={"positions": {"cat_0": (0.5, 0.5), "mouse_0": (3.5, 2.5)}})
    for step in range(1, 400):
        obs, rew, term, trunc, info = e.step({"cat_0": STILL, "mouse_0": STILL})
        if term["cat_0"]:
            break
    assert info["cat_0"]["end_reason"] == "cat_tired"
    # threshold 50 at 5/3 per second at 10 Hz: 300 steps (one float rounding either way)
    assert 299 <= step <= 301
    assert info["cat_0"]["tiredness"] == pytest.approx(50.0)


def test_moving_cat_tires_slower_and_near_toy_slowest():
    def tiredness_after(steps, positions, cat_action):
        e = parallel_env(layout="empty", action_mode="continuous", rewards=RewardConfig())
        e.reset(seed=1, options={"positions": positions})
        for _ in range(steps):
            _, _, _, _, info = e.step({"cat_0": np.array(cat_action(e), np.float32),
                                       "mouse_0": np.zeros(2, np.float32)})
        return info["cat_0"]["tiredness"]

    far = {"cat_0": (0.5, 0.5), "mouse_0": (3.5, 1.5)}
    idle = tiredness_after(50, far, lambda e: (0, 0))
    # the cat walks slowly along x = 0.5 at 0.3 m/s, far from the toy
    moving = tiredness_after(50, far, lambda e: (0, 0.1))
    assert idle == pytest.approx(50 * 0.1 * 5 / 3)
    assert moving == pytest.approx(50 * 0.1 / 3, abs=0.2)  # moving from the first step on
    near = {"cat_0": (1.5, 1.5), "mouse_0": (1.8, 1.6)}
    playing = tiredness_after(50, near, lambda e: (0, 0))
    assert playing == pytest.approx(50 * 0.1 / 6)


def test_toy_driven_into_a_wall_gets_the_bump_term():
    e = parallel_env(layout="empty", action_mode="continuous")
    e.reset(seed=0, options={"positions": {"cat_0": (3.5, 1.5), "mouse_0": (0.3, 1.5)}})
    bumped = []
    for _ in range(20):
        _, _, term, _, info = e.step({"cat_0": np.zeros(2, np.float32),
                                      "mouse_0": np.array([-1, 0], np.float32)})
        bumped.append(info["mouse_0"]["reward_terms"]["bump"])
    assert bumped[0] == 0.0  # 0.26 m from the wall: not there yet
    assert any(b < 0 for b in bumped)
    assert info["mouse_0"]["contact"] and not any(term.values())
    assert e.world.x[1] >= e.config.toy_body.radius - 0.01


def test_end_on_bump_ends_the_session():
    e = parallel_env(layout=[("box", 2.0, 1.5, 0.6, 0.6)], action_mode="continuous", end_on_bump=True)
    e.reset(seed=0, options={"positions": {"cat_0": (3.5, 0.4), "mouse_0": (1.3, 1.5)}})
    for _ in range(30):
        _, _, term, _, info = e.step({"cat_0": np.zeros(2, np.float32),
                                      "mouse_0": np.array([1, 0], np.float32)})
        if term["mouse_0"]:
            break
    assert info["mouse_0"]["end_reason"] == "bump" and info["mouse_0"]["bumps"] >= 1
    assert e.world.x[1] < 1.7 - e.config.toy_body.radius + 0.01  # stopped at the box's face


@pytest.mark.parametrize("dx,dy,inside", [(0.39, 0.39, True), (0.4, -0.1, True), (-0.41, 0.0, False),
                                          (0.3, 0.45, False), (0.25, 0.25, True)])
def test_proximity_is_one_chebyshev_cell(dx, dy, inside):
    p = parallel_env().params
    assert p.proximity_cell == 0.4
    assert R.cat_rules(p, 0.0, 0.0, 0.0, 1.0, 2.0, 1.5, 0.0, 0.0, False, 2.0 + dx, 1.5 + dy).near == inside
    e = parallel_env(layout="empty")
    e.reset(seed=0, options={"positions": {"cat_0": (2.0, 1.5), "mouse_0": (2.0 + dx, 1.5 + dy)}})
    _, _, _, _, info = e.step({"cat_0": STILL, "mouse_0": STILL})
    assert (info["cat_0"]["reward_terms"]["proximity"] != 0.0) == inside
    assert (info["mouse_0"]["reward_terms"]["proximity"] != 0.0) == inside


def test_step_dicts_for_three_cats():
    """Every agent gets its reward (the sum of its terms, in their order), the shared end flags and
    its own info; the info reads the state after the step."""
    e = parallel_env(n_cats=3, max_cycles=5, layout="empty")
    e.reset(seed=2)
    e.set_interest("cat_1", 0.5)
    e.set_interest("cat_2", 0.25)  # so that a cat reading another's entry shows
    for t in range(5):
        _, rew, term, trunc, info = e.step({a: 4 for a in e.agents})
        assert list(rew) == list(term) == list(trunc) == list(info) == ["cat_0", "cat_1", "cat_2", "mouse_0"]
        for a in rew:
            terms = list(info[a]["reward_terms"].values())
            assert rew[a] == sum(terms) and info[a]["end_reason"] == ("time_limit" if t == 4 else None)
            assert term[a] is False and trunc[a] is (t == 4)
        for c in range(3):
            assert set(info[f"cat_{c}"]) == {"reward_terms", "end_reason", "tiredness", "engaged", "interest"}
            assert (info[f"cat_{c}"]["tiredness"], info[f"cat_{c}"]["engaged"],
                    info[f"cat_{c}"]["interest"]) == (
                e.world.tiredness[c], e.world.engaged[c], e.world.interest[c])
        assert (info["mouse_0"]["bumps"], info["mouse_0"]["contact"], info["mouse_0"]["prohibited"]) == (
            e.world.bumps, e.world.toy_contact, e.world.prohibited)
        assert len({id(info[a]["reward_terms"]) for a in info}) == 4  # each agent its own terms
    assert e.agents == []


def test_reward_term_statistics_match_the_table():
    """Cat and toy sit still in proximity: alive, proximity and sedentary fire every step."""
    e = parallel_env(layout="empty", max_cycles=100_000)
    e.reset(seed=0, options={"positions": {"cat_0": (2.0, 1.5), "mouse_0": (2.3, 1.5)}})
    # tiredness stays under 50 for 2500 steps with the toy near (1/6 per second)
    samples = {a: {k: [] for k in CAT_TERMS} for a in ("cat_0", "mouse_0")}
    for _ in range(2500):
        _, rew, _, _, info = e.step({"cat_0": STILL, "mouse_0": STILL})
        for a in samples:
            for k, v in info[a]["reward_terms"].items():
                samples[a][k].append(v)
            assert rew[a] == pytest.approx(sum(info[a]["reward_terms"].values()))
    table = {"cat_0": {"alive": (5, 1), "proximity": (8, 3), "sedentary": (-5, 1)},
             "mouse_0": {"alive": (1, 0.5), "proximity": (5, 2), "sedentary": (-10, 5)}}
    for a, terms in table.items():
        for k, (mu, sd) in terms.items():
            x = np.array(samples[a][k])
            assert abs(x.mean() - mu) < 4 * sd / math.sqrt(len(x)), (a, k, x.mean())
            assert abs(x.std() - sd) < 0.1 * sd, (a, k, x.std())
        assert set(samples[a]["bump"]) == {0.0}


def test_playmeow_terms_for_the_toy():
    e = parallel_env(rewards="playmeow", toy="dot", action_mode="continuous", layout="empty")
    e.reset(seed=0, options={"positions": {"cat_0": (1.0, 1.5), "mouse_0": (1.5, 1.5)},
                             "headings": {"cat_0": 0.0}})
    zero = np.zeros(2, np.float32)
    _, rew, _, _, info = e.step({"cat_0": zero, "mouse_0": zero})
    t = info["mouse_0"]["reward_terms"]
    assert set(t) == {"engaged", "disengaged", "session_complete", "early_end", "distance", "prohibited"}
    # 0.5 m away, not closing, beyond 0.3 m: not engaged; at an appropriate distance
    assert t["engaged"] == 0.0 and t["disengaged"] == pytest.approx(-0.2)
    assert t["distance"] == pytest.approx(0.01 * 0.1)
    assert set(info["cat_0"]["reward_terms"]) == set(CAT_TERMS)


def test_dot_over_furniture_is_prohibited():
    e = parallel_env(toy="dot", layout=[("box", 2.0, 1.5, 0.6, 0.6)], rewards="playmeow")
    e.reset(seed=0, options={"positions": {"cat_0": (0.5, 0.5), "mouse_0": (2.0, 1.5)}})
    _, _, _, _, info = e.step({"cat_0": STILL, "mouse_0": STILL})
    assert info["mouse_0"]["prohibited"] == 1
    assert info["mouse_0"]["reward_terms"]["prohibited"] == pytest.approx(-0.1)


def test_dot_passes_over_furniture_and_the_mouse_does_not():
    for toy, passes in (("dot", True), ("mouse", False)):
        e = parallel_env(toy=toy, layout=[("box", 2.0, 1.5, 0.6, 2.0)], action_mode="continuous")
        e.reset(seed=0, options={"positions": {"cat_0": (0.5, 2.8), "mouse_0": (1.2, 1.5)}})
        for _ in range(30):
            e.step({"cat_0": np.zeros(2, np.float32), "mouse_0": np.array([1, 0], np.float32)})
        assert (e.world.x[1] > 2.4) == passes, toy


def test_cat_cannot_cross_furniture():
    e = parallel_env(layout=[("box", 2.0, 1.5, 0.6, 3.0)], action_mode="continuous")
    e.reset(seed=0, options={"positions": {"cat_0": (1.0, 1.5), "mouse_0": (3.5, 1.5)}})
    for _ in range(50):
        e.step({"cat_0": np.array([1, 0], np.float32), "mouse_0": np.zeros(2, np.float32)})
        assert e.world.x[0] <= 1.7 - 0.12 + 0.005


def test_turn_taking_moves_cat_then_toy():
    e = parallel_env(layout="empty", action_mode="continuous", turn_taking=True)
    e.reset(seed=0, options={"positions": {"cat_0": (1.0, 1.5), "mouse_0": (3.0, 1.5)}})
    e.step({"cat_0": np.array([1, 0], np.float32), "mouse_0": np.array([1, 0], np.float32)})
    simultaneous = parallel_env(layout="empty", action_mode="continuous")
    simultaneous.reset(seed=0, options={"positions": {"cat_0": (1.0, 1.5), "mouse_0": (3.0, 1.5)}})
    simultaneous.step({"cat_0": np.array([1, 0], np.float32), "mouse_0": np.array([1, 0], np.float32)})
    # each agent moves a whole control period in its turn, the same distance as moving together
    assert e.world.x[0] == pytest.approx(simultaneous.world.x[0], abs=1e-9)
    assert e.world.x[1] == pytest.approx(simultaneous.world.x[1], abs=1e-9)


def test_time_limit_truncates():
    e = parallel_env(layout="empty", max_cycles=5)
    e.reset(seed=0, options={"positions": {"cat_0": (0.5, 0.5), "mouse_0": (3.5, 2.5)}})
    for _ in range(5):
        _, _, term, trunc, info = e.step({"cat_0": 8, "mouse_0": 0})
    assert all(trunc.values()) and not any(term.values())
    assert info["cat_0"]["end_reason"] == "time_limit" and e.agents == []


def test_heading_turns_at_a_limited_rate():
    e = parallel_env(layout="empty", action_mode="continuous")
    e.reset(seed=0, options={"positions": {"cat_0": (2.0, 1.5), "mouse_0": (3.5, 2.5)},
                              "headings": {"cat_0": math.pi}})
    e.step({"cat_0": np.array([1, 0], np.float32), "mouse_0": np.zeros(2, np.float32)})
    # wanted 0 rad from pi: at most 2 pi rad/s * 0.1 s = 36 degrees of turn
    turned = (e.world.heading[0] - math.pi + math.pi) % (2 * math.pi) - math.pi
    assert abs(turned) == pytest.approx(2 * math.pi * 0.1)


def test_discrete_levels_are_clamped():
    e = parallel_env(layout="empty")
    e.reset(seed=0, options={"positions": {"cat_0": (0.5, 0.5), "mouse_0": (3.5, 2.5)}})
    for _ in range(4):
        e.step({"cat_0": 5, "mouse_0": STILL})  # +1 on x each step
    assert e.world.level_x[0] == 2 and e.world.level_y[0] == 0
    assert e.world.vx[0] == pytest.approx(3.0, abs=0.05)
