"""Tabular learners: the §3.3 update against a hand-computed case, MC control's every-visit
averages, epsilon schedule, tables saved and reloaded for evaluation."""

import math
import random

import numpy as np
import pytest

from agents.mc_control import MCControl, MCControlConfig
from agents.qlearning import QLearning, QLearningConfig
from agents.tabular import QTablePolicy, greedy
from catmouse.core.metrics import RecordEpisodeStatistics
from catmouse.learning.qtable import read_q_tables
from benchmarks.tasks import get_task

TASK = get_task("cat_and_mouse-v0")


def test_q_update_matches_hand_computed_case():
    ql = QLearning(TASK, QLearningConfig(alpha=0.5, gamma=0.9), seed=0)
    q = ql.q[0]
    q[3][2] = 1.0
    q[7] = [0.0, 4.0, 2.0, 0, 0, 0, 0, 0, -1.0]
    ql.update(0, 3, 2, 2.0, 7, terminal=False)
    # Q <- 1 + 0.5 * (2 + 0.9 * 4 - 1) = 1 + 0.5 * 4.6 = 3.3
    assert q[3][2] == pytest.approx(3.3)
    ql.update(0, 3, 2, -1.0, 7, terminal=True)  # terminal: max Q(s', .) counts as 0
    assert q[3][2] == pytest.approx(3.3 + 0.5 * (-1.0 - 3.3))
    assert q[7] == [0.0, 4.0, 2.0, 0, 0, 0, 0, 0, -1.0]  # only Q(s, a) changes
    assert ql.q[1][3][2] == 0.0  # the other agent's table is its own


def test_inline_training_loop_does_the_same_update():
    """The hot loop inlines the update: replay a short training run and redo it by hand."""

    class Rec:
        def __init__(self, env):
            self.env, self.log = env, []

        def reset(self, seed=None, options=None):
            out = self.env.reset(seed=seed, options=options)
            self.obs = out[0]
            return out

        def step(self, acts):
            out = self.env.step(acts)
            self.log.append((self.obs, dict(acts), out[0], out[1], out[2]["mouse_0"]))
            self.obs = out[0]
            return out

    class Sess:
        total_steps, steps, episodes = 300, 0, 0

        def __init__(self, env):
            self.env, self.rec = env, Rec(env)
            self.stepper = RecordEpisodeStatistics(self.rec)

        @property
        def done(self):
            return self.steps >= self.total_steps

        def env_seed(self, k):
            return 100 + k

        def end_steps(self, extras=()):
            self.steps += sum(e["length"] for e in self.stepper.pop_episodes())
            self.episodes += 1

    env = TASK.make_env()
    sess = Sess(env)
    cfg = QLearningConfig(alpha=0.3, gamma=0.95)
    ql = QLearning(TASK, cfg, seed=1)
    ql.train(sess)
    ref = QLearning(TASK, cfg, seed=1)
    for obs, acts, obs2, rew, terminal in sess.rec.log:
        for i, a in enumerate(ref.agents):
            s, s2 = ref.disc[i].index(obs[a]), ref.disc[i].index(obs2[a])
            ref.update(i, s, acts[a], rew[a], s2, terminal)
    for i in range(2):
        np.testing.assert_array_equal(np.array(ql.q[i]), np.array(ref.q[i]))


def test_epsilon_decays_linearly_then_stays():
    ql = QLearning(TASK, QLearningConfig(eps_start=1.0, eps_end=0.1, eps_decay=0.5), seed=0)
    assert ql.epsilon(0, 1000) == 1.0
    assert ql.epsilon(250, 1000) == pytest.approx(0.55)
    assert ql.epsilon(500, 1000) == pytest.approx(0.1)
    assert ql.epsilon(900, 1000) == pytest.approx(0.1)


def test_mc_control_every_visit_average():
    mc = MCControl(TASK, MCControlConfig(gamma=0.5), seed=0)
    # one episode of learner 0 visiting (s=1, a=0) twice: rewards 1, 2, then (s=2, a=3) reward 4
    for s, a, r in ((1, 0, 1.0), (1, 0, 2.0), (2, 3, 4.0)):
        mc.episode[0].append((s, a, r))
    mc.end_of_episode()
    g3 = 4.0
    g2 = 2.0 + 0.5 * g3
    g1 = 1.0 + 0.5 * g2
    assert mc.q[0][2][3] == pytest.approx(g3)
    assert mc.q[0][1][0] == pytest.approx((g1 + g2) / 2)  # every visit counts
    assert mc.visits[0][1][0] == 2
    assert mc.episode[0] == []


def test_greedy_breaks_ties_at_random():
    rnd = random.Random(0).random
    picks = {greedy([1.0, 3.0, 3.0, 0.0], rnd) for _ in range(50)}
    assert picks == {1, 2}
    assert greedy([0.0, 5.0, 1.0], rnd) == 1


def test_tables_saved_and_loaded_for_evaluation(tmp_path):
    ql = QLearning(TASK, QLearningConfig(), seed=0)
    ql.q[0][5] = [float(i) for i in range(9)]
    ql.q[1][5] = [float(-i) for i in range(9)]
    ql.save(tmp_path)
    pol = QTablePolicy.load(tmp_path / "tables.npz")
    q = read_q_tables(tmp_path / "tables.npz")  # self-describing: the env config travels with the tables
    assert q.env_config == TASK.config and q.meta["task"] == TASK.name and q.meta["algo"] == "QLearning"
    assert q.discretize == {"sectors": 8, "distance_edges": (0.4, 1.0, 2.0), "obstacle_near": 0.3}
    assert pol.tables["cat_0"][5] == ql.q[0][5]
    assert pol.tables["mouse_0"][5] == ql.q[1][5]
    env = TASK.make_env()
    obs, _ = env.reset(seed=0)
    pol.reset(0)
    acts = pol.act(obs)
    assert set(acts) == {"cat_0", "mouse_0"} and all(0 <= a <= 8 for a in acts.values())


def test_state_dict_round_trip_continues_the_rng():
    ql = QLearning(TASK, QLearningConfig(), seed=3)
    ql.q[1][7][2] = 1.5
    ql.rng.random()
    state = ql.state_dict()
    other = QLearning(TASK, QLearningConfig(), seed=99)
    other.load_state_dict(state)
    assert other.q[1][7][2] == 1.5
    assert other.rng.random() == ql.rng.random()


@pytest.mark.parametrize("field,value", [("alpha", 0.0), ("alpha", 1.5), ("gamma", -0.1),
                                         ("eps_end", math.nan), ("sectors", 0)])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        QLearningConfig(**{field: value}).validate()
