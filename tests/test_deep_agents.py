"""The deep learners (agents.ppo, agents.dqn) on a stand-in for the batched TorchRL env.

:class:`PointChase` has the layout of ``catmouse.torchrl.make_env`` (group keys
``(g, "observation")`` ``[N, 1, d]``, ``(g, "action")``, ``(g, "reward")`` and dones ``[N, 1, 1]``,
root dones ``[N, 1]``, ``"state"`` ``[N, s]``) on plain tensors: each group's point moves in
[-1, 1]² towards (reward: minus its distance) its own target, an episode ends when the point is
within 0.1 of its target (terminated) or after `max_steps` (truncated). The sizes are those of a
real task, so a learner built for that task trains on it.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from agents.nets import linear_shapes, task_shapes
from catmouse.tasks import get_task

MOVES = torch.tensor([(x, y) for x in (-1.0, 0.0, 1.0) for y in (-1.0, 0.0, 1.0)])


class PointChase(EnvBase):
    """A batch of `num_envs` point-chases, one point per group of `task`'s learners."""

    def __init__(self, task, num_envs: int, seed: int = 0, max_steps: int = 40):
        shapes = task_shapes(task)
        super().__init__(batch_size=torch.Size([num_envs]), device="cpu")
        self.groups, self.continuous = shapes.groups, shapes.continuous
        self.obs_dim, self.state_dim, self.max_steps = shapes.obs_dim, shapes.state_dim, max_steps
        self.gen = torch.Generator().manual_seed(seed)
        n = num_envs
        obs, act, rew, done = {}, {}, {}, {}
        for g in self.groups:
            obs[g] = Composite(observation=Bounded(-1.0, 1.0, shape=(n, 1, self.obs_dim[g])), shape=(n, 1))
            act[g] = Composite(action=Bounded(-1.0, 1.0, shape=(n, 1, 2)) if self.continuous
                               else Categorical(n=9, shape=(n, 1)), shape=(n, 1))
            rew[g] = Composite(reward=Unbounded(shape=(n, 1, 1)), shape=(n, 1))
            done[g] = Composite({k: Categorical(2, shape=(n, 1, 1), dtype=torch.bool)
                                 for k in ("done", "terminated", "truncated")}, shape=(n, 1))
        self.observation_spec = Composite(**obs, state=Bounded(-1.0, 1.0, shape=(n, self.state_dim)),
                                          shape=(n,))
        self.action_spec = Composite(**act, shape=(n,))
        self.reward_spec = Composite(**rew, shape=(n,))
        self.done_spec = Composite(**done, **{k: Categorical(2, shape=(n, 1), dtype=torch.bool)
                                              for k in ("done", "terminated", "truncated")}, shape=(n,))
        k = len(self.groups)
        self.pos = torch.zeros(n, k, 2)
        self.target = torch.zeros(n, k, 2)
        self.t = torch.zeros(n, dtype=torch.long)
        self.frames = 0  # the ledger's env steps, all worlds together, as catmouse.torchrl's env counts
        self._place(torch.ones(n, dtype=torch.bool))

    def _place(self, mask):
        m = int(mask.sum())
        self.pos[mask] = torch.rand(m, len(self.groups), 2, generator=self.gen) * 2 - 1
        self.target[mask] = torch.rand(m, len(self.groups), 2, generator=self.gen) * 2 - 1
        self.t[mask] = 0

    def _observe(self):
        out = {}
        for i, g in enumerate(self.groups):
            x = torch.zeros(self.batch_size[0], 1, self.obs_dim[g])
            x[:, 0, :2] = self.pos[:, i]
            x[:, 0, 2:4] = (self.target[:, i] - self.pos[:, i]) / 2
            out[g] = {"observation": x}
        state = torch.zeros(self.batch_size[0], self.state_dim)
        flat = torch.cat([self.pos.flatten(1), self.target.flatten(1)], 1)
        state[:, :flat.shape[1]] = flat[:, :self.state_dim]
        out["state"] = state
        return out

    def _reset(self, td):
        mask = torch.ones(self.batch_size, dtype=torch.bool)
        if td is not None:
            masks = [td.get(k).reshape(self.batch_size[0], -1).any(-1) for k in self.reset_keys
                     if k in td.keys(True)]
            if masks:
                mask = torch.stack(masks).any(0)
        self._place(mask)
        out = self._observe()
        zeros = torch.zeros(self.batch_size[0], 1, 1, dtype=torch.bool)
        for g in self.groups:
            out[g].update(done=zeros, terminated=zeros, truncated=zeros)
        out.update(done=zeros[:, 0], terminated=zeros[:, 0], truncated=zeros[:, 0])
        return TensorDict(out, self.batch_size)

    def _step(self, td):
        for i, g in enumerate(self.groups):
            a = td[g, "action"]
            move = a[:, 0] if self.continuous else MOVES[a[:, 0]]
            self.pos[:, i] = (self.pos[:, i] + 0.1 * move).clamp(-1, 1)
        self.t += 1
        self.frames += self.batch_size[0]
        dist = (self.target - self.pos).norm(dim=-1)  # [N, k]
        term = (dist < 0.1).any(-1, keepdim=True)
        trunc = (self.t >= self.max_steps).unsqueeze(-1) & ~term
        out = self._observe()
        for i, g in enumerate(self.groups):
            out[g].update(reward=-dist[:, i, None, None], done=(term | trunc)[:, None],
                          terminated=term[:, None], truncated=trunc[:, None])
        out.update(done=term | trunc, terminated=term, truncated=trunc)
        return TensorDict(out, self.batch_size)

    def _set_seed(self, seed):
        self.gen.manual_seed(int(seed if seed is not None else 0))

    # the checkpoint side of catmouse.torchrl's env
    def snapshot(self):
        return pickle.dumps((self.pos.clone(), self.target.clone(), self.t.clone(), self.gen.get_state()))

    def restore(self, blob):
        self.pos, self.target, self.t, g = pickle.loads(blob)
        self.gen.set_state(g)
        self._restored = True

    def refresh(self):
        pass

    def reset(self, *args, **kwargs):
        if getattr(self, "_restored", False):  # the restored state, as catmouse.torchrl's env does
            self._restored = False
            out = self._observe()
            zeros = torch.zeros(self.batch_size[0], 1, 1, dtype=torch.bool)
            for g in self.groups:
                out[g].update(done=zeros, terminated=zeros, truncated=zeros)
            out.update(done=zeros[:, 0], terminated=zeros[:, 0], truncated=zeros[:, 0])
            return TensorDict(out, self.batch_size)
        return super().reset(*args, **kwargs)


class FakeSession:
    """The runner's side of a batched learner's train(): the env (restored from a checkpoint's
    snapshot), a checkpoint (steps, state_dict, env snapshot) every `every` frames, done after
    `total_steps`."""

    def __init__(self, task, total_steps, every=None, max_steps=40, make=None, env_state=None):
        self.task, self.total_steps, self.every, self.max_steps = task, total_steps, every, max_steps
        self.make = make or (lambda n: PointChase(self.task, n, seed=1000, max_steps=self.max_steps))
        self.env_state = env_state
        self.steps = 0
        self.learner = None
        self.env = None
        self.checkpoints = []
        self.rows = []

    @property
    def done(self):
        return self.steps >= self.total_steps

    def make_env(self, num_envs):
        self.env = self.make(num_envs)
        if self.env_state is not None:
            self.env.restore(self.env_state)
        self.frames0 = self.env.frames
        return self.env

    def collected(self, frames):
        pass

    def end_steps(self, extras):
        before = self.steps
        self.steps += self.env.frames - self.frames0  # the frames since the last call, as Session counts
        self.frames0 = self.env.frames
        self.rows.append(extras)
        if bool(self.every) and self.steps // self.every > before // self.every and not self.done:
            snap = self.env.snapshot()
            self.env.refresh()
            self.checkpoints.append((self.steps, self.learner.state_dict(), snap))


def train(cls, task_name, total_steps, seed=0, every=None, state=None, **cfg):
    task = get_task(task_name)
    learner = cls(task, cls.Config(**cfg), seed)
    if state is not None:
        learner.load_state_dict(state[1])
    session = FakeSession(task, total_steps, every, env_state=None if state is None else state[2])
    session.steps = 0 if state is None else state[0]
    session.learner = learner
    learner.train(session)
    return learner, session


def params(learner):
    return {k: v for k, v in learner.state_dict().items() if isinstance(v, np.ndarray)}


def same(a, b):
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


# ---------------------------------------------------------------------- the stand-in itself
@pytest.mark.parametrize("name", ["playmeow_dot-v1", "cat_and_mouse-v0"])
def test_standin_has_the_batched_env_layout(name):
    # (check_env_specs cannot check this layout in torchrl 0.14: it lazy-stacks its fake rollout on
    # the last dim, which puts time after the group dim of [N, 1] sub-tensordicts)
    env = PointChase(get_task(name), 4)
    td = env.rollout(45, break_when_any_done=False)
    assert td.batch_size == (4, 45)
    for g in env.groups:
        assert td[g, "observation"].shape == (4, 45, 1, env.obs_dim[g])
        assert td[g, "action"].shape == ((4, 45, 1, 2) if env.continuous else (4, 45, 1))
        assert td["next", g, "reward"].shape == td["next", g, "done"].shape == (4, 45, 1, 1)
        assert env.full_action_spec[g, "action"].is_in(td[g, "action"][:, 0])
    assert td["next", "done"].shape == (4, 45, 1) and td["next", "done"].any()
    assert td["state"].shape == (4, 45, env.state_dim)


# ---------------------------------------------------------------------- PPO
SMALL_PPO = dict(num_envs=16, rollout_len=8, minibatch_size=64, epochs=2, hidden=(32, 32))


def test_ppo_default_network_is_playmeows():
    from agents.ppo import PPO
    learner = PPO(get_task("playmeow_dot-v1"), PPO.Config(), 0)
    assert linear_shapes(learner.actor_nets["mouse"]) == [(80, 128), (128, 256), (256, 128), (128, 4)]
    assert linear_shapes(learner.critic_nets["mouse"]) == [(80, 128), (128, 256), (256, 128), (128, 1)]
    assert learner.groups == ("mouse",)


@pytest.mark.parametrize("field,value", [("num_envs", 0), ("lr", -1.0), ("gamma", 1.5), ("hidden", ()),
                                         ("activation", "sigmoid"), ("epochs", 1.5),
                                         ("normalize_advantage", 1)])
def test_ppo_config_errors_name_the_field(field, value):
    from agents.ppo import PPOConfig
    with pytest.raises(ValueError, match=f"PPOConfig.{field}="):
        PPOConfig(**{field: value}).validate()


def test_ippo_mappo_refuse_single_learner_tasks():
    from agents.ppo import IPPO, MAPPO, PPO
    for cls in (IPPO, MAPPO):
        with pytest.raises(ValueError, match="both learn"):
            cls.check_task(get_task("playmeow_dot-v1"))
        cls.check_task(get_task("cat_and_mouse-v0"))
    PPO.check_task(get_task("playmeow_dot-v1"))


@pytest.mark.parametrize("algo,task", [("PPO", "playmeow_dot-v1"), ("PPO", "toy_vs_stalker-v0"),
                                       ("IPPO", "cat_and_mouse-v0"), ("MAPPO", "cat_and_mouse-v0")])
def test_ppo_training_is_deterministic_and_ignores_the_global_rng(algo, task):
    import agents.ppo as ppo
    cls = getattr(ppo, algo)
    torch.manual_seed(1)
    a, sa = train(cls, task, 3 * 128, seed=3, **SMALL_PPO)
    torch.manual_seed(2)
    b, _ = train(cls, task, 3 * 128, seed=3, **SMALL_PPO)
    assert same(params(a), params(b))
    assert len(sa.rows) == 3 and all(len(r) == len(cls.csv_extras) for r in sa.rows)
    c, _ = train(cls, task, 3 * 128, seed=4, **SMALL_PPO)
    assert not same(params(a), params(c))


@pytest.mark.parametrize("task", ["playmeow_dot-v1",
                                  pytest.param("cat_and_mouse-v0", marks=pytest.mark.slow)])
def test_ppo_learns_the_point_chase(task):
    from agents.ppo import IPPO, PPO
    cls = PPO if task == "playmeow_dot-v1" else IPPO
    learner = cls(get_task(task), cls.Config(num_envs=32, rollout_len=16, minibatch_size=256, epochs=4,
                                             hidden=(64, 64), lr=3e-3, lr_end=3e-3), 0)
    env = PointChase(get_task(task), 32, seed=7)
    td = env.reset()
    first = []
    last = []
    for i in range(25):
        batch, td = learner.collect(env, td)
        r = float(sum(batch["next", g, "reward"].mean() for g in learner.groups))
        (first if i < 3 else last).append(r)
        learner.update(batch, i, 25)
    assert np.mean(last[-3:]) > np.mean(first) + 0.1, (first, last[-3:])


def test_ppo_checkpoint_round_trip_continues_exactly():
    from agents.ppo import MAPPO
    full, s = train(MAPPO, "cat_and_mouse-v0", 6 * 128, seed=5, every=256, **SMALL_PPO)
    assert [c[0] for c in s.checkpoints] == [256, 512]
    resumed, s2 = train(MAPPO, "cat_and_mouse-v0", 6 * 128, seed=99, every=256, state=s.checkpoints[0],
                        **SMALL_PPO)
    assert s2.rows == s.rows[2:]
    assert same(params(full), params(resumed))


def test_ppo_nan_in_a_loss_term_raises(monkeypatch):
    from torchrl.objectives import ClipPPOLoss

    from agents.ppo import PPO
    forward = ClipPPOLoss.forward

    def poisoned(self, td):
        out = forward(self, td)
        out["loss_critic"] = out["loss_critic"] * float("nan")
        return out

    monkeypatch.setattr(ClipPPOLoss, "forward", poisoned)
    learner = PPO(get_task("playmeow_dot-v1"), PPO.Config(**SMALL_PPO), 0)
    before = params(learner)
    with pytest.raises(FloatingPointError, match=r"mouse\.loss_critic is nan at update 0"):
        train_one(learner)
    after = params(learner)
    assert all(np.array_equal(before[k], after[k]) for k in before if ".actor." in k or ".critic." in k)


def test_ppo_nan_in_a_gradient_names_the_parameter():
    from agents.ppo import PPO
    learner = PPO(get_task("playmeow_dot-v1"), PPO.Config(**SMALL_PPO), 0)
    learner.critic_nets["mouse"][0].weight.register_hook(lambda g: g * float("nan"))
    with pytest.raises(FloatingPointError, match=r"gradient of parameter mouse\.critic\.0\.weight"):
        train_one(learner)


def train_one(learner):
    env = PointChase(learner.task, learner.cfg.num_envs)
    batch, _ = learner.collect(env, env.reset())
    learner.update(batch, 0, 1000)


@pytest.mark.parametrize("task", ["playmeow_dot-v1", "cat_and_mouse-v0"])
def test_ppo_saved_policy_acts_on_the_single_env(task, tmp_path):
    from agents.ppo import PPO
    t = get_task(task)
    learner = PPO(t, PPO.Config(**SMALL_PPO, eval_deterministic=True), 0)
    learner.save(tmp_path)
    assert sum(f.stat().st_size for f in tmp_path.iterdir()) < 500_000
    policy = PPO.load_policy(tmp_path, t)
    assert policy.scripted_agents() == {}
    env = t.make_env()
    obs, _ = env.reset(seed=0)
    policy.reset(0)
    for _ in range(5):
        acts = policy.act({a: obs[a] for a in t.learners})
        assert set(acts) == set(t.learners)
        for a, x in acts.items():
            if t.config.action_mode == "continuous":
                assert isinstance(x, np.ndarray) and x.dtype == np.float32 and x.shape == (2,)
                assert np.all(np.abs(x) <= 1)
            else:
                assert isinstance(x, int) and 0 <= x < 9
        again = policy.act({a: obs[a] for a in t.learners})
        assert all(np.array_equal(acts[a], again[a]) for a in acts)  # deterministic
        full = dict(acts)
        for a in env.agents:
            if a not in full:
                full[a] = env.action_space(a).sample()
        obs, *_ = env.step(full)


def test_ppo_on_the_pettingzoo_wrapper():
    """The learner's keys match TorchRL's PettingZooWrapper over the single env too."""
    import warnings

    from agents.ppo import PPO
    from catmouse.wrappers.torchrl_env import torchrl_env
    t = get_task("cat_and_mouse-v0")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = torchrl_env(seed=0, **dict(t.env, max_cycles=20))
        learner = PPO(t, PPO.Config(num_envs=1, rollout_len=30, minibatch_size=16, epochs=1, hidden=(16,)), 0)
        td = env.reset()
        batch = []
        with torch.no_grad():
            for _ in range(30):
                learner.act(td)
                out, td = env.step_and_maybe_reset(td)
                batch.append(out)
    learner.update(torch.stack(batch, 0), 0, 100)


# ---------------------------------------------------------------------- DQN
SMALL_DQN = dict(num_envs=16, rollout_len=8, batch_size=32, updates_per_batch=4, learning_starts=200,
                 target_update=5, buffer_size=300, hidden=(32, 32))


def test_dqn_default_network_is_playmeows_and_refuses_continuous_tasks():
    from agents.dqn import DQN
    learner = DQN(get_task("cat_and_mouse-v0"), DQN.Config(), 0)
    d = task_shapes(get_task("cat_and_mouse-v0")).obs_dim
    for g in ("cat", "mouse"):
        assert linear_shapes(learner.qnets[g]) == [(d[g], 128), (128, 256), (256, 128), (128, 9)]
    with pytest.raises(ValueError, match="discrete"):
        DQN.check_task(get_task("playmeow_dot-v1"))


@pytest.mark.parametrize("field,value", [("buffer_size", 0), ("eps_decay", 0.0), ("double_dqn", "yes"),
                                         ("hidden", (0,)), ("lr", float("nan"))])
def test_dqn_config_errors_name_the_field(field, value):
    from agents.dqn import DQNConfig
    with pytest.raises(ValueError, match=f"DQNConfig.{field}="):
        DQNConfig(**{field: value}).validate()


@pytest.mark.parametrize("task", ["toy_vs_stalker-v0", "cat_and_mouse-v0"])
def test_dqn_training_is_deterministic_and_resumes_exactly(task):
    from agents.dqn import DQN
    torch.manual_seed(1)
    full, s = train(DQN, task, 6 * 128, seed=3, every=256, **SMALL_DQN)
    assert (len(s.checkpoints) == 2 and len(s.rows) == 6 and np.isnan(s.rows[0][0])
            and np.isfinite(s.rows[-1][0]))
    torch.manual_seed(2)
    again, _ = train(DQN, task, 6 * 128, seed=3, every=256, **SMALL_DQN)
    assert same(params(full), params(again))
    resumed, s2 = train(DQN, task, 6 * 128, seed=8, every=256, state=s.checkpoints[0], **SMALL_DQN)
    assert s2.rows == s.rows[2:]
    assert same(params(full), params(resumed))
    other, _ = train(DQN, task, 6 * 128, seed=4, every=256, **SMALL_DQN)
    assert not same(params(full), params(other))


def test_dqn_loss_goes_down_on_the_point_chase():
    from agents.dqn import DQN
    t = get_task("toy_vs_stalker-v0")
    learner = DQN(t, DQN.Config(**dict(SMALL_DQN, buffer_size=2000, target_update=1000, updates_per_batch=20,
                                              learning_starts=0)), 0)
    env = PointChase(t, 16, seed=7)
    batch, _ = learner.collect(env, env.reset(), 1.0)
    losses = [learner.update(batch, 0, 1000) for _ in range(15)]  # one batch, fixed targets: a regression
    assert losses[-1] < 0.5 * losses[0], losses


def test_dqn_nan_in_the_loss_raises(monkeypatch):
    from agents.dqn import DQN
    learner = DQN(get_task("toy_vs_stalker-v0"), DQN.Config(**dict(SMALL_DQN, learning_starts=0)), 0)
    before = params(learner)
    monkeypatch.setattr(DQN, "td_loss", lambda self, g, mb: torch.tensor(float("inf"), requires_grad=True))
    env = PointChase(learner.task, 16)
    batch, _ = learner.collect(env, env.reset(), 0.5)
    with pytest.raises(FloatingPointError, match=r"mouse\.loss is inf at gradient step 0"):
        learner.update(batch, 0, 1000)
    after = params(learner)
    assert all(np.array_equal(before[k], after[k]) for k in before if ".q." in k)


def test_dqn_saved_policy_acts_greedily(tmp_path):
    from agents.dqn import DQN
    t = get_task("cat_and_mouse-v0")
    learner = DQN(t, DQN.Config(**SMALL_DQN), 0)
    learner.save(tmp_path)
    policy = DQN.load_policy(tmp_path, t)
    env = t.make_env()
    obs, _ = env.reset(seed=1)
    acts = policy.act(obs)
    assert set(acts) == {"cat_0", "mouse_0"} and all(isinstance(a, int) and 0 <= a < 9 for a in acts.values())
    for a, g in (("cat_0", "cat"), ("mouse_0", "mouse")):
        q = learner.qnets[g](torch.as_tensor(obs[a]).reshape(1, -1))
        assert acts[a] == int(q.argmax())


# ---------------------------------------------------------------------- the real batched env
@pytest.mark.parametrize("algo,task", [("ppo.PPO", "playmeow_dot-v1"), ("ppo.MAPPO", "cat_and_mouse-v0"),
                                       ("dqn.DQN", "toy_vs_stalker-v0")])
def test_learners_run_on_the_batched_env(algo, task):
    import importlib
    make_env = pytest.importorskip("catmouse.torchrl").make_env
    module, name = algo.split(".")
    cls = getattr(importlib.import_module(f"agents.{module}"), name)
    small = SMALL_DQN if name == "DQN" else SMALL_PPO
    learner = cls(get_task(task), cls.Config(**dict(small, learning_starts=0) if name == "DQN" else small), 0)
    session = FakeSession(get_task(task), 2 * 128, every=128, make=lambda n: make_env(task, n, seed=0))
    session.learner = learner
    learner.train(session)
    assert len(session.rows) == 2 and all(np.isfinite(r[0]) for r in session.rows)
    assert session.steps == 2 * learner.cfg.frames_per_batch == 2 * 128  # the env's frames, whole batches
    assert len(session.checkpoints) == 1


def test_the_evaluation_policy_samples_reproducibly_unless_told_not_to(tmp_path):
    """PPO's saved policy samples its actions (seeded per episode by reset) by default; with
    eval_deterministic it plays the mean action, as DQN plays its greedy one."""
    from agents.ppo import PPO
    task = get_task("playmeow_dot-v1")
    learner = PPO(task, PPO.Config(hidden=(16,)), 0)
    learner.save(tmp_path)
    policy = PPO.load_policy(tmp_path, task)
    assert policy.kind == "stochastic"
    obs = {"mouse_0": np.zeros(80, dtype=np.float32)}

    def actions(seed):
        policy.reset(seed)
        return [policy.act(obs)["mouse_0"] for _ in range(5)]
    a, b, c = actions(3), actions(3), actions(4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b)) and not np.array_equal(a[0], c[0])
    assert all(x.dtype == np.float32 and x.shape == (2,) and np.all(np.abs(x) <= 1) for x in a)
    det = PPO(task, PPO.Config(hidden=(16,), eval_deterministic=True), 0)
    det.save(tmp_path / "det")
    policy = PPO.load_policy(tmp_path / "det", task)
    assert policy.kind == "deterministic"
    policy.reset(1)
    first = policy.act(obs)["mouse_0"]
    policy.reset(2)
    assert np.array_equal(policy.act(obs)["mouse_0"], first)
    with pytest.raises(ValueError, match="eval_deterministic"):
        PPO.Config(eval_deterministic="yes").validate()
