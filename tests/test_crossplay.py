"""Cross-play and exploitability on cat_and_mouse-v0 (benchmarks.crossplay), and the agent driven
by a callable (catmouse.behaviours.external) that lets a frozen learned cat play as a script."""

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.crossplay import (METRICS, FrozenAgent, algorithm_table, crossplay, exploit_run,
                                  frozen_cat_task, main, run_crossplay, summarize)
from benchmarks.tasks import eval_env_seeds, get_task
from catmouse.behaviours import SCRIPTED_CATS
from catmouse.behaviours.batched import BATCHED_CATS
from catmouse.behaviours.external import BatchExternalPolicy, ExternalPolicy
from catmouse.envs.batched import BatchEnv

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "results" / "cat_and_mouse-v0"
BASE = get_task("cat_and_mouse-v0")
CAT_OBS = 19


def torch_or_skip():
    return pytest.importorskip("torch", reason="the deep runs' policies need torch (the rl extra)")


def fixed(action):
    """A callable that always plays `action` in every world."""
    def policy(obs, rng):
        return np.full(len(obs), action, dtype=np.int64)
    return policy


# --------------------------------------------------------------------------- cross-play
def test_crossplay_shape_and_diagonal_is_each_runs_own_evaluation():
    dirs = {0: RUNS / "qlearning" / "seed_0", 1: RUNS / "qlearning" / "seed_1"}
    res = crossplay(BASE, dirs, episodes=2)
    assert res["env_seeds"] == eval_env_seeds(0, 2) + eval_env_seeds(1, 2)
    assert res["figures"].shape == (2, 2, 4, len(METRICS))
    assert res["diagonal"] == {0: [], 1: []}  # every number of each block is its eval.json's
    for i, seed in enumerate((0, 1)):
        rows = json.loads((dirs[seed] / "eval.json").read_text())["per_episode"][:2]
        expected = np.array([[float(r[m]) for m in METRICS] for r in rows])
        assert np.array_equal(res["figures"][i, i, 2 * i:2 * i + 2], expected)
    # a toy against another seed's cat plays other episodes than its own pair
    assert not np.array_equal(res["figures"][0, 1], res["figures"][0, 0])
    s = summarize(res)
    pairs = np.array(s["duration_s"]["pairs"])
    assert pairs.shape == (2, 2)
    assert s["duration_s"]["diagonal_mean"] == pytest.approx((pairs[0, 0] + pairs[1, 1]) / 2)
    assert s["duration_s"]["off_diagonal_mean"] == pytest.approx((pairs[0, 1] + pairs[1, 0]) / 2)
    assert s["duration_s"]["difference"]["method"] == "welch"


def test_crossplay_files_and_resume_keep_the_algorithms_done(tmp_path):
    root = tmp_path / "runs"
    for algo in ("qlearning", "mc_control"):
        for s in (0, 1):
            (root / algo).mkdir(parents=True, exist_ok=True)
            (root / algo / f"seed_{s}").symlink_to(RUNS / algo / f"seed_{s}")
    out = tmp_path / "out"
    first = run_crossplay(BASE, ["qlearning"], root, out, 1, ["first"])
    assert list(first["algorithms"]) == ["qlearning"] and first["episodes_per_pair"] == 2
    with np.load(out / "crossplay_episodes.npz") as z:
        q = z["qlearning"]
    doc = run_crossplay(BASE, ["qlearning", "mc_control"], root, out, 1, ["second"], resume=True)
    assert list(doc["algorithms"]) == ["qlearning", "mc_control"]
    assert doc["algorithms"]["qlearning"] == first["algorithms"]["qlearning"]
    assert [p["command"] for p in [doc["provenance"], *doc["resumed"]]] == [["first"], ["second"]]
    with np.load(out / "crossplay_episodes.npz") as z:
        assert np.array_equal(z["qlearning"], q) and z["mc_control"].shape == (2, 2, 2, len(METRICS))
    assert json.loads((out / "crossplay.json").read_text()) == doc
    assert "## mc_control" in (out / "crossplay.md").read_text()
    with pytest.raises(ValueError, match="--episodes 1, not cat_and_mouse-v0 with 2"):
        run_crossplay(BASE, ["qlearning"], root, out, 2, ["third"], resume=True)


def test_algorithm_table_pairs_seed_with_seed_and_its_diagonal_is_the_own_runs():
    dirs = {a: {s: RUNS / a / f"seed_{s}" for s in (0, 1)} for a in ("qlearning", "mc_control")}
    res = algorithm_table(BASE, dirs, episodes=1)
    assert res["figures"].shape == (2, 2, 2, 2, len(METRICS))
    for k in (0, 1):  # qlearning against itself, seed k: its own evaluation's first episode on its seed
        row = json.loads((dirs["qlearning"][k] / "eval.json").read_text())["per_episode"][0]
        assert np.array_equal(res["figures"][0, 0, k, k], [float(row[m]) for m in METRICS])
    cell = res["cells"]["duration_s"][0][1]  # qlearning's toys against mc_control's cats
    assert cell["n"] == 2
    assert cell["mean"] == pytest.approx(res["figures"][0, 1, :, :, 0].mean())


def test_command_line_refuses_bad_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["--out", str(tmp_path), "--episodes", "0"])
    assert e.value.code == 2 and "--episodes=0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--out", str(RUNS / "crossplay_test")])  # inside results/ without --reference
    assert "--reference" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path), "--task", "toy_vs_stalker-v0"])
    assert "both learning" in capsys.readouterr().err


# --------------------------------------------------------------------------- the frozen agent
def test_frozen_q_table_cat_is_greedy_and_seeded():
    cat = FrozenAgent(RUNS / "qlearning" / "seed_0")
    assert str(cat) == "qlearning cat_0 of " + (RUNS / "qlearning" / "seed_0").as_posix()
    obs = np.random.default_rng(0).uniform(-1, 1, (200, CAT_OBS)).astype(np.float32)
    a = cat(obs, np.random.default_rng(5))
    assert a.shape == (200,) and a.dtype.kind == "i"
    assert np.array_equal(a, cat(obs, np.random.default_rng(5)))
    for row, act in zip(obs, a):  # always one of the row's best actions
        q = cat.table[cat.index(row)]
        assert q[act] == q.max()


def test_frozen_actor_cat_is_seeded():
    torch_or_skip()
    cat = FrozenAgent(RUNS / "ippo" / "seed_0")
    assert cat.stochastic  # the run's evaluation samples its actions
    obs = np.random.default_rng(1).uniform(-1, 1, (64, CAT_OBS)).astype(np.float32)
    a = cat(obs, np.random.default_rng(2))
    assert a.shape == (64,) and ((a >= 0) & (a < 9)).all()
    assert np.array_equal(a, cat(obs, np.random.default_rng(2)))
    dqn = FrozenAgent(RUNS / "dqn" / "seed_0")
    assert not dqn.stochastic
    assert np.array_equal(dqn(obs, np.random.default_rng(0)), dqn(obs, np.random.default_rng(99)))


def test_frozen_agent_refuses_an_agent_the_run_has_not():
    with pytest.raises(ValueError, match="has no 'cat_1'"):
        FrozenAgent(RUNS / "qlearning" / "seed_0", "cat_1")


# --------------------------------------------------------------------------- catmouse.behaviours.external
def test_external_is_in_both_tables():
    assert SCRIPTED_CATS["external"] is ExternalPolicy
    assert BATCHED_CATS["external"] is BatchExternalPolicy


def test_external_policy_refuses_bad_agents_callables_and_actions():
    cfg = BASE.config
    with pytest.raises(ValueError, match="agent='dog_0'"):
        ExternalPolicy(cfg, "dog_0", policy=fixed(4))
    with pytest.raises(ValueError, match="must be a callable"):
        ExternalPolicy(cfg, "cat_0", policy=None)
    rng = np.random.default_rng(0)
    p = ExternalPolicy(cfg, "cat_0", policy=fixed(4))
    with pytest.raises(ValueError, match="reset"):
        p.act(np.zeros(CAT_OBS))
    p.reset(rng)
    assert p.act(np.zeros(CAT_OBS)) == 4
    with pytest.raises(ValueError, match=r"observation for 'cat_0' has shape \(1, 16\)"):
        p.act(np.zeros(16))
    for bad in (fixed(9), lambda obs, rng: np.zeros((len(obs), 2), dtype=np.int64),
                lambda obs, rng: np.full(len(obs), 1.0)):
        q = ExternalPolicy(cfg, "cat_0", policy=bad)
        q.reset(rng)
        with pytest.raises(ValueError, match="gave 'cat_0' actions"):
            q.act(np.zeros(CAT_OBS))
    b = BatchExternalPolicy(cfg, 3, (), "cat_0", policy=fixed(2))
    with pytest.raises(ValueError, match=r"has shape \(2, 19\), expected \(3, 19\)"):
        b.act(np.zeros((2, CAT_OBS)), rng)
    with pytest.raises(ValueError, match="n_worlds=0"):
        BatchExternalPolicy(cfg, 0, (), "cat_0", policy=fixed(2))


def test_external_cat_acts_on_the_observation_the_env_gives():
    seen = []

    def record(obs, rng):
        seen.append(obs.copy())
        return np.zeros(len(obs), dtype=np.int64) + 4

    env = BatchEnv(8, seed=3, scripted={"cat_0": ("external", {"policy": record})}, **BASE.env)
    env.reset()
    assert env.free_agents == ["mouse_0"]
    expected = []
    for _ in range(5):
        expected.append(env.observations()["cat_0"])
        out = env.step({"mouse_0": np.full(8, 4)})
        if (out[2] | out[3]).any():
            env.reset_worlds(out[2] | out[3])
    assert all(np.array_equal(a, b) for a, b in zip(seen, expected)) and len(seen) == 5
    task = frozen_cat_task(BASE, RUNS / "qlearning" / "seed_0")
    single = task.make_env()
    stepper = task.make_stepper(single)
    seen.clear()
    stepper.policies["cat_0"].policy = record  # the frozen cat's place, the recorder
    last, _ = stepper.reset(seed=4)
    for _ in range(3):
        want = last["cat_0"]
        last, *_ = stepper.step({"mouse_0": 4})
        assert np.array_equal(seen[-1][0], want)


def test_frozen_cat_episodes_are_seeded_in_both_envs():
    task = frozen_cat_task(BASE, RUNS / "qlearning" / "seed_2")

    def single_episode(seed):
        env = task.make_env()
        stepper = task.make_stepper(env)
        stepper.reset(seed=seed)
        xs = []
        while env.agents:
            stepper.step({"mouse_0": 2})
            xs.append((tuple(env.world.x), tuple(env.world.y)))
        return xs

    assert single_episode(7) == single_episode(7)

    def batch(seed):
        env = BatchEnv(16, seed=seed, scripted=dict(task.scripted), **task.env)
        env.reset()
        for _ in range(40):
            out = env.step({"mouse_0": np.full(16, 2)})
            if (out[2] | out[3]).any():
                env.reset_worlds(out[2] | out[3])
        return env.st.x.copy(), env.pop_episodes()

    (xa, ea), (xb, eb) = batch(1), batch(1)
    assert np.array_equal(xa, xb) and ea == eb


# --------------------------------------------------------------------------- exploitability
def test_tiny_exploit_run_writes_its_folder_and_resumes_as_complete(tmp_path):
    torch_or_skip()
    small = {"num_envs": 8, "rollout_len": 16, "minibatch_size": 64, "epochs": 1}
    res = exploit_run(BASE, RUNS / "dqn" / "seed_4", tmp_path, steps=256, seed=4, resume=False,
                      command=["test"], overrides=small, eval_episodes=2)
    run_dir = tmp_path / "frozen_dqn_cat" / "ppo" / "seed_4"
    assert res["status"] == "done" and res["dir"] == run_dir.as_posix()
    assert {"config.json", "eval.json", "policy.pt", "policy.json", "episodes.csv"} <= {p.name for p in
                                                                                    run_dir.iterdir()}
    assert not (run_dir / "checkpoints").exists()
    ev = json.loads((run_dir / "eval.json").read_text())
    assert ev["env_seeds"] == eval_env_seeds(4, 2) and ev["train_steps"] == 256
    cfg = json.loads((run_dir / "config.json").read_text())["run"]
    assert cfg["task"]["scripted"]["cat_0"] == {"behaviour": "external", "params": {
        "policy": "dqn cat_0 of " + (RUNS / "dqn" / "seed_4").as_posix()}}
    again = exploit_run(BASE, RUNS / "dqn" / "seed_4", tmp_path, steps=256, seed=4, resume=True,
                        command=["test"], overrides=small, eval_episodes=2)
    assert again["status"] == "complete (skipped)"
    # evaluate rebuilds the task from the frozen cat the folder records, and --check reproduces it
    from benchmarks.evaluate import evaluate_run
    assert evaluate_run(run_dir, both=False)["per_episode"] == ev["per_episode"]


def test_recorded_task_rebuilds_an_exploit_task_and_nothing_else():
    from benchmarks.crossplay import recorded_task
    label = "qlearning cat_0 of results/cat_and_mouse-v0/qlearning/seed_0"
    entry = {"name": "frozen_qlearning_cat",
             "scripted": {"cat_0": {"behaviour": "external", "params": {"policy": label}}}}
    task = recorded_task(entry)
    assert task.name == "frozen_qlearning_cat" and task.learners == ("mouse_0",)
    assert task.env == BASE.env and str(task.scripted["cat_0"][1]["policy"]).startswith("qlearning cat_0 of ")
    assert recorded_task({"name": "cat_and_mouse-v0", "scripted": {}}) is None
    assert recorded_task(dict(entry, name="frozen_dqn_cat")) is None  # the label names another algo
    assert recorded_task({"name": "x", "scripted": {"cat_0": {"behaviour": "stalker", "params": {}}}}) is None
