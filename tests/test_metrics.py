"""Metric definitions (catmouse.core.metrics, benchmarks.metrics): intervals, behaviour events, response
latency, and the one recorder of episode statistics."""

import math

import numpy as np
import pytest

from benchmarks.metrics import learning_curve, mean_ci, summarize_episodes
from catmouse.core.config import make_config
from catmouse.core.metrics import EpisodeLedger, RecordEpisodeStatistics, behaviour_events, response_latency


def test_mean_ci_student_t():
    m = mean_ci([1.0, 2.0, 3.0, float("nan"), None])
    # n=3, sd=1, t(0.975, 2)=4.3027: half-width 4.3027/sqrt(3)
    assert m["n"] == 3 and m["mean"] == 2.0
    assert m["ci95"][1] - 2.0 == pytest.approx(4.302653 / math.sqrt(3), rel=1e-5)
    assert math.isnan(mean_ci([5.0])["ci95"][0]) and mean_ci([])["n"] == 0


def test_behaviour_events_engagement_flips_and_speed_changes():
    dt = 0.1
    engaged = [False] * 3 + [True] * 7 + [False] * 10
    speed = [1.0] * 12 + [0.2] * 8   # halves at step 12 (against 5 steps earlier), held: one event
    ev = behaviour_events(engaged, speed, dt)
    assert ev == [3, 10, 12]


def test_response_latency_heading_turn_or_speed_change():
    dt = 0.1
    vx = [1.0] * 5 + [0.0] * 5   # at step 5 the toy turns 90 degrees ...
    vy = [0.0] * 5 + [1.0] * 5
    assert response_latency([2], vx, vy, dt) == pytest.approx(0.3)
    vx = [1.0] * 4 + [0.4] * 6   # ... or slows by more than half
    vy = [0.0] * 10
    assert response_latency([1], vx, vy, dt) == pytest.approx(0.3)
    assert math.isnan(response_latency([1], [1.0] * 10, [0.0] * 10, dt))  # no response: censored
    assert response_latency([0, 2], [1.0] * 4 + [0.0] * 6, [0.0] * 10, dt) == pytest.approx((0.4 + 0.2) / 2)


def test_recorder_on_a_real_episode():
    import catmouse.env
    env = catmouse.env.parallel_env(layout="empty", max_cycles=50)
    rec = RecordEpisodeStatistics(env, behaviour=True)
    obs, _ = rec.reset(seed=0)
    ret, bumps = 0.0, 0
    while env.agents:
        assert rec.episode is None
        obs, rew, term, trunc, infos = rec.step({"cat_0": 5, "mouse_0": 3})
        ret += rew["mouse_0"]
        bumps += infos["mouse_0"]["bumps"]
    row = rec.episode
    assert rec.episodes == 1 and row["end_reason"] == infos["mouse_0"]["end_reason"]
    assert row["length"] == row["duration_s"] * 10 and row["return_mouse_0"] == pytest.approx(ret)
    assert row["bumps"] == bumps and row["avg_reward_mouse_0"] == pytest.approx(ret / row["length"])
    assert 0 <= row["engaged_fraction"] <= 1 and row["path_m"] > 0
    assert row["path_efficiency"] == pytest.approx(row["engagements"] / row["path_m"])
    s = summarize_episodes([row, row], env.possible_agents)
    assert s["duration_s"]["mean"] == row["duration_s"] and s["end_reasons"] == {row["end_reason"]: 2}
    assert rec.config is env.config  # anything else is the stepper's


class _Scripted:
    """A stepper that replays given steps (rewards, infos), for the recorder's arithmetic."""

    def __init__(self, steps):
        self.config = make_config(n_cats=2)
        self.steps = steps
        self.agents = []

    def reset(self, seed=None, options=None):
        self.t = 0
        self.agents = ["cat_0", "cat_1", "mouse_0"]
        return {}, {}

    def step(self, actions):
        rew, infos = self.steps[self.t]
        self.t += 1
        if self.t == len(self.steps):
            self.agents = []
        return {}, rew, {}, {}, infos


def test_recorder_adds_up_an_episode():
    steps = [({"cat_0": 1.0, "cat_1": 2.0, "mouse_0": -1.0}, (True, True), 1, 0, 0, None),
             ({"cat_0": 0.5, "cat_1": 0.0, "mouse_0": 3.0}, (False, False), 0, 2, 1, None),
             ({"cat_0": 0.0, "cat_1": 1.0, "mouse_0": 1.0}, (False, True), 2, 1, 1, "cat_tired")]
    rows = [(rew, {"cat_0": {"engaged": e[0]}, "cat_1": {"engaged": e[1]},
                   "mouse_0": {"bumps": b, "prohibited": p, "catches": c, "end_reason": end}})
            for rew, e, b, p, c, end in steps]
    rec = RecordEpisodeStatistics(_Scripted(rows))
    for _ in range(2):  # a second episode starts from zero
        rec.reset()
        for _ in rows:
            rec.step({})
    row = rec.episode
    assert rec.episodes == 2
    assert (row["length"], row["end_reason"], row["bumps"],
            row["prohibited"], row["catches"]) == (3, "cat_tired", 3, 3, 2)
    assert (row["return_cat_0"], row["return_cat_1"], row["return_mouse_0"]) == (1.5, 3.0, 3.0)
    assert row["engaged_fraction"] == 2 / 3 and row["engagements"] == 2 and row["caught"] == 0
    assert row["duration_s"] == pytest.approx(0.3) and "path_m" not in row


def test_both_envs_keep_one_ledger_of_finished_episodes_and_frames():
    """The recorder of one world and the batched env answer the session alike: ``pop_episodes()``
    gives each finished episode once, oldest first, and ``frames`` counts every env step (all
    worlds together): the finished episodes' lengths plus the steps of the running ones."""
    from catmouse.envs.batched import BatchEnv
    from catmouse.tasks import get_task
    task = get_task("cat_and_mouse-v0")
    rng = np.random.default_rng(0)
    env = task.make_env()
    rec = RecordEpisodeStatistics(env)
    assert (rec.frames, rec.pop_episodes()) == (0, [])
    played = []
    for k in range(2):
        rec.reset(seed=k)
        while env.agents:
            rec.step({a: int(rng.integers(9)) for a in env.agents})
        played.append(rec.episode)
    rec.reset(seed=2)
    for _ in range(3):  # a running episode: its steps count, it is not popped
        rec.step({a: int(rng.integers(9)) for a in env.agents})
    assert rec.pop_episodes() == played and rec.pop_episodes() == []
    assert rec.frames == played[0]["length"] + played[1]["length"] + 3 and rec.episodes == 2

    batch = BatchEnv(4, seed=0, **task.env)
    batch.reset()
    rows = []
    for t in range(1, 301):
        _, _, term, trunc, _ = batch.step({a: rng.integers(9, size=4) for a in batch.free_agents})
        batch.reset_worlds(term | trunc)
        assert batch.frames == 4 * t
        if t % 100 == 0:
            rows += batch.pop_episodes()
            assert batch.frames == sum(r["length"] for r in rows) + int(batch.st.step.sum())
    assert rows and batch.pop_episodes() == []


def test_a_ledger_of_n_worlds_keeps_n_episodes_apart():
    """EpisodeLedger (N worlds at once, as the batch feeds it) gives each world the row a ledger
    of that world alone gives (as RecordEpisodeStatistics feeds it), bit for bit, with episodes
    starting again in some worlds mid-way."""
    agents, n, rng = ["cat_0", "mouse_0"], 3, np.random.default_rng(0)
    many = EpisodeLedger(n, agents, 0.1)
    ones = [EpisodeLedger(1, agents, 0.1) for _ in range(n)]
    steps = np.zeros(n, dtype=int)
    rows_many, rows_ones = [], []
    for t in range(40):
        rew = {a: rng.normal(size=n) for a in agents}
        bumps, prohibited, catches = (rng.integers(0, 2, n) for _ in range(3))
        engaged = rng.random(n) < 0.5
        many.add(rew, bumps, prohibited, catches, engaged)
        for k, one in enumerate(ones):
            one.add({a: float(rew[a][k]) for a in agents}, int(bumps[k]), int(prohibited[k]), int(catches[k]),
                    bool(engaged[k]))
        steps += 1
        ended = np.flatnonzero(rng.random(n) < 0.15)
        if len(ended):
            reasons = ["caught" if k % 2 else "bump" for k in ended]
            rows_many += many.rows(ended, steps[ended].tolist(), reasons, world=True)
            for k, r in zip(ended, reasons):
                rows_ones.append({"world": int(k), **ones[k].rows([0], [int(steps[k])], [r])[0]})
                ones[k].start([0])
            many.start(ended)
            steps[ended] = 0
    assert len(rows_many) > 5 and rows_many == rows_ones
    assert [type(v) for v in rows_many[0].values()] == [type(v) for v in rows_ones[0].values()]
    assert list(rows_many[0])[:2] == ["world", "length"] and list(rows_many[0])[-1] == "avg_reward_mouse_0"


def test_learning_curve_bins_by_steps():
    c = learning_curve([10, 40, 60, 100], {"d": [1.0, 3.0, 5.0, 7.0]}, total_steps=100, bins=2)
    assert c["step_bin_edges"] == [0.0, 50.0, 100.0] and c["d"] == [2.0, 6.0]
