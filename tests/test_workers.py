"""The worlds stepped in several processes (issue 25): ``catmouse.torchrl.make_env(..., workers=2)``
(TorchRL's ``ParallelEnv`` of two ``CatMouseTorchEnv`` halves) and the Gymnasium vector view on it."""

import multiprocessing

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from torchrl.envs.utils import check_env_specs  # noqa: E402

from catmouse.torchrl import CatMouseParallelEnv, CatMouseTorchEnv, make_env, worker_seeds  # noqa: E402
from catmouse.wrappers.vector import make_vector_env  # noqa: E402

SHORT = dict(max_cycles=6)
"""Episodes of 6 steps, so that a short rollout restarts worlds in both workers."""


def _actions(env, steps: int, seed: int = 0) -> list:
    """`steps` random actions for the mouse of a one-learner task, from a seeded generator."""
    spec = env.action_spec["mouse", "action"]
    gen = torch.Generator().manual_seed(seed)
    if spec.dtype == torch.int64:
        return [torch.randint(0, 9, spec.shape, generator=gen) for _ in range(steps)]
    return [2 * torch.rand(spec.shape, generator=gen) - 1 for _ in range(steps)]


def _rollout(env, actions) -> list:
    """Each step's next observation, reward and done flags (step_and_maybe_reset, as PPO runs)."""
    td = env.reset()
    return [td["mouse", "observation"].clone()] + _rollout_from(env, td, actions)


def _equal(a, b) -> bool:
    return len(a) == len(b) and all(torch.equal(x, y) for x, y in zip(a, b))


def test_two_workers_repeat_a_seed_and_each_worker_plays_its_documented_seed():
    """Two runs of one seed with workers=2 are identical, with worlds restarted in both workers;
    worker k's half is exactly CatMouseTorchEnv(num_envs / 2, seed=worker_seeds(seed, 2)[k]) fed
    the same actions, its episodes and frames included (worlds renumbered k * 2 + j)."""
    seed, steps = 11, 14
    runs, ledgers = [], []
    for _ in range(2):
        env = make_env("playmeow_dot-v1", 4, seed=seed, workers=2, **SHORT)
        try:
            assert isinstance(env, CatMouseParallelEnv) and env.batch_size == torch.Size([4])
            actions = _actions(env, steps)
            runs.append(_rollout(env, actions))
            ledgers.append((env.pop_episodes(), env.frames))
        finally:
            env.close()
    assert _equal(*runs)
    assert ledgers[0] == ledgers[1] and ledgers[0][1] == 4 * steps
    halves = [CatMouseTorchEnv("playmeow_dot-v1", 2, seed=s, **SHORT) for s in worker_seeds(seed, 2)]
    parts = [_rollout(h, [a[2 * k:2 * k + 2] for a in actions]) for k, h in enumerate(halves)]
    assert _equal(runs[0], [torch.cat(pair) for pair in zip(*parts)])
    rows = [{**r, "world": 2 * k + r["world"]} for k, h in enumerate(halves) for r in h.pop_episodes()]
    assert len(rows) >= 4 and ledgers[0][0] == rows
    assert {r["world"] for r in rows} == {0, 1, 2, 3}
    other = make_env("playmeow_dot-v1", 4, seed=seed + 1, workers=2, **SHORT)
    try:
        assert not _equal(runs[0], _rollout(other, actions))
    finally:
        other.close()


def test_worker_seeds_are_spawned_from_the_seed():
    seeds = worker_seeds(3, 2)
    assert seeds == [int(s.generate_state(1, np.uint64)[0]) for s in np.random.SeedSequence(3).spawn(2)]
    assert seeds == worker_seeds(3, 2) and seeds != worker_seeds(4, 2) and len(set(seeds)) == 2


@pytest.mark.parametrize("task", ["playmeow_dot-v1", "cat_and_mouse-v0"])
def test_two_workers_have_the_specs_of_one(task):
    """The same keys, shapes, dtypes and bounds as workers=1 (the global state too, where two
    agents learn), and TorchRL's check_env_specs passes."""
    one = make_env(task, 4, seed=0)
    two = make_env(task, 4, seed=0, workers=2)
    try:
        for name in ("full_observation_spec", "full_action_spec", "full_reward_spec", "full_done_spec"):
            assert getattr(two, name) == getattr(one, name).to(getattr(two, name).device), name
        assert two.batch_size == one.batch_size
        check_env_specs(two)
    finally:
        two.close()


@pytest.mark.parametrize("workers, num_envs", [(0, 4), (-1, 4), (3, 4), (8, 4), (True, 4), (2.0, 4),
                                              ("2", 4)])
def test_bad_workers_are_named(workers, num_envs):
    with pytest.raises(ValueError, match=r"workers=") as e:
        make_env("playmeow_dot-v1", num_envs, workers=workers)
    assert repr(workers) in str(e.value)
    with pytest.raises(ValueError, match=r"workers="):
        make_vector_env("playmeow_dot-v1", num_envs, workers=workers)


def test_close_ends_the_worker_processes_and_keeps_torch_threads():
    before = set(multiprocessing.active_children())
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        env = make_env("playmeow_dot-v1", 4, seed=0, workers=2)
        env.reset()
        started = set(multiprocessing.active_children()) - before
        assert len(started) == 2 and all(p.is_alive() for p in started)
        assert torch.get_num_threads() == 1
        env.close()
        assert not any(p.is_alive() for p in started)
        assert set(multiprocessing.active_children()) - before == set()
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(threads)


def test_snapshot_restores_across_workers_and_refuses_another_worker_count():
    """A snapshot mid-episode restored into a fresh env with workers=2 goes on exactly as the env
    that refreshed where it snapshot; a snapshot of workers=1 is refused by workers=2, and back,
    and one of another num_envs too."""
    env = make_env("playmeow_dot-v1", 4, seed=2, workers=2, max_cycles=9)
    fresh = make_env("playmeow_dot-v1", 4, seed=7, workers=2, max_cycles=9)
    one = make_env("playmeow_dot-v1", 4, seed=2, max_cycles=9)
    try:
        actions = _actions(env, 12)
        td = env.reset()
        for a in actions[:5]:
            td["mouse", "action"] = a
            _, td = env.step_and_maybe_reset(td)
        blob = env.snapshot()
        env.refresh()
        env.pop_episodes()
        expected = [td["mouse", "observation"].clone()] + _rollout_from(env, td, actions[5:])
        fresh.restore(blob)
        assert _equal(_rollout(fresh, actions[5:]), expected)
        assert fresh.pop_episodes() == env.pop_episodes()
        one.reset()
        with pytest.raises(ValueError, match=r"workers=1.*workers=2"):
            fresh.restore(one.snapshot())
        with pytest.raises(ValueError, match=r"workers=2.*workers=1"):
            one.restore(blob)
        wider = make_env("playmeow_dot-v1", 8, seed=2, workers=2, max_cycles=9)  # no process started
        with pytest.raises(ValueError, match=r"num_envs=4.*num_envs=8"):
            wider.restore(blob)
    finally:
        env.close()
        fresh.close()


def _rollout_from(env, td, actions) -> list:
    """:func:`_rollout` without its reset: on from `td`."""
    out = []
    for a in actions:
        td["mouse", "action"] = a
        step, td = env.step_and_maybe_reset(td)
        nxt = step["next"]
        out += [nxt["mouse", "observation"].clone(), nxt["mouse", "reward"].clone(), nxt["done"].clone(),
                td["mouse", "observation"].clone()]
    return out


def test_vector_view_on_two_workers_repeats_a_seed_and_restarts_ended_worlds():
    def trace():
        venv = make_vector_env("toy_vs_stalker-v0", 4, seed=5, workers=2, max_cycles=3,
                               layout_pool=4)
        try:
            obs, _ = venv.reset(seed=5)
            assert obs.shape == venv.observation_space.shape and obs in venv.observation_space
            venv.action_space.seed(0)
            out, episodes = [obs], []
            for _ in range(4):
                obs, rew, term, trunc, infos = venv.step(venv.action_space.sample())
                assert obs in venv.observation_space and rew.shape == (4,) and rew.dtype == np.float32
                done = term | trunc
                if done.any():
                    assert infos["_final_obs"].tolist() == done.tolist()
                    assert len(infos["episode"]) == int(done.sum())
                    assert not np.array_equal(infos["final_obs"][done], obs[done])
                    episodes += infos["episode"]
                out += [obs, rew, term, trunc]
            return out, episodes
        finally:
            venv.close()

    (a, ea), (b, eb) = trace(), trace()
    assert len(ea) >= 4 and ea == eb
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_batch_speed_workers_writes_each_count_and_the_ratio(tmp_path, capsys):
    """``python -m benchmarks.batch_speed --workers 1 2`` (a tiny run): a figure per task, N and
    worker count, the ratio over one worker, the load averages; a list without 1 is refused."""
    import json

    from benchmarks import batch_speed

    out = tmp_path / "workers.json"
    batch_speed.main(["--workers", "1", "2", "--tasks", "playmeow_dot-v1", "--num-envs", "4", "--steps", "8",
                      "--repeats", "1", "--json", str(out)])
    block = json.loads(out.read_text())["workers"]
    assert block["route"] == "ParallelEnv"
    speeds = block["steps_per_second"]["playmeow_dot-v1"]["4"]
    assert set(speeds) == {"1", "2"} and all(v > 0 for v in speeds.values())
    ratio = block["times_one_worker"]["playmeow_dot-v1"]["4"]["2"]
    assert ratio == pytest.approx(speeds["2"] / speeds["1"])
    assert len(block["load_average_start"]) == 3 and len(block["rounds_cpu_ms_per_step"]) == 1
    assert "2 workers = " in capsys.readouterr().out
    with pytest.raises(SystemExit):
        batch_speed.main(["--workers", "2", "--tasks", "playmeow_dot-v1", "--num-envs", "4", "--steps", "8"])
    assert "must include 1" in capsys.readouterr().err


@pytest.mark.slow
def test_batch_speed_workers_collector_route(tmp_path):
    """``--workers 1 2 --collector``: TorchRL's Collector and MultiSyncCollector (spawned workers,
    so slow to start), the same block with its route named; --collector alone is refused."""
    import json

    from benchmarks import batch_speed

    out = tmp_path / "collector.json"
    batch_speed.main(["--workers", "1", "2", "--collector", "--tasks", "playmeow_dot-v1", "--num-envs", "4",
                      "--steps", "256", "--repeats", "1", "--json", str(out)])
    block = json.loads(out.read_text())["workers"]
    assert block["route"] == "collector"
    speeds = block["steps_per_second"]["playmeow_dot-v1"]["4"]
    assert set(speeds) == {"1", "2"} and all(v > 0 for v in speeds.values())
    with pytest.raises(SystemExit):
        batch_speed.main(["--collector", "--tasks", "playmeow_dot-v1"])
