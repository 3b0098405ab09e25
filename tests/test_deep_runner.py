"""The deep-RL baselines through the runner: each algorithm end to end on a tiny budget in a
subprocess writes every results file; a resumed run equals an uninterrupted one; a NaN in a loss
stops the run with a clear error and keeps the last good checkpoint."""

import json

import numpy as np
import pytest

from benchmarks.experiment import RunError, RunSpec, run_one
from tests.test_runner import StopAfter, check_run_folder, cli

TINY_PPO = ["num_envs=16", "rollout_len=16", "minibatch_size=128", "epochs=2", "hidden=[32,32]"]
TINY_DQN = ["num_envs=16", "rollout_len=8", "batch_size=64", "updates_per_batch=2", "learning_starts=256",
            "buffer_size=2000", "target_update=20", "hidden=[32,32]"]


@pytest.mark.parametrize("algo,task,learners", [
    ("ppo", "toy_vs_stalker-v0", ["mouse_0"]),
    # the others share the subprocess route; in-process they are tested by test_deep_agents
    pytest.param("ippo", "cat_and_mouse-v0", ["cat_0", "mouse_0"], marks=pytest.mark.slow),
    pytest.param("mappo", "cat_and_mouse-v0", ["cat_0", "mouse_0"], marks=pytest.mark.slow),
    pytest.param("dqn", "cat_and_mouse-v0", ["cat_0", "mouse_0"], marks=pytest.mark.slow),
])
def test_deep_end_to_end_in_a_subprocess(tmp_path, algo, task, learners):
    tiny = TINY_DQN if algo == "dqn" else TINY_PPO
    r = cli("--algo", algo, "--task", task, "--steps", "3072", "--eval-episodes", "2", "--out", str(tmp_path),
            "--quiet", "--set", *tiny, timeout=300)
    assert r.returncode == 0, r.stderr
    run_dir = tmp_path / task / algo / "seed_0"
    cfg, rows, ev = check_run_folder(run_dir, learners, tables=False)
    assert cfg["run"]["algo"] == algo and cfg["run"]["algo_config"]["num_envs"] == 16
    assert int(rows[-1]["steps"]) >= 3072
    policy = json.loads((run_dir / "policy.json").read_text())
    assert sorted(policy["agents"].values()) == sorted(learners)  # group -> agent
    assert (run_dir / "policy.pt").stat().st_size < 1_000_000
    assert len(list((run_dir / "checkpoints").glob("step_*.npz"))) <= 2
    from benchmarks.evaluate import main as evaluate_main
    evaluate_main([str(run_dir), "--out", str(tmp_path / "again.json")])
    assert json.loads((tmp_path / "again.json").read_text())["per_episode"] == ev["per_episode"]


def tensors_equal(a, b) -> bool:
    import torch
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(tensors_equal(a[k], b[k]) for k in a)
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and torch.equal(a, b)
    return a == b


def deep_files(run_dir):
    import torch
    policy = torch.load(run_dir / "policy.pt", weights_only=True)
    return (run_dir / "episodes.csv").read_text(), policy, json.loads((run_dir / "eval.json").read_text())


@pytest.mark.parametrize("algo,task,tiny", [("ppo", "toy_vs_stalker-v0", TINY_PPO),
                                            ("ppo_memory", "toy_vs_stalker-v0",
                                             TINY_PPO + ["frames=3", "stride=2"]),
                                            ("dqn", "cat_and_mouse-v0", TINY_DQN)])
def test_deep_resume_equals_uninterrupted(tmp_path, algo, task, tiny):
    """Interrupted after a checkpoint mid-episode (the worlds' state is in it), then resumed: the
    episodes, the policy and the evaluation equal those of the run that was never stopped."""
    from benchmarks.experiment import parse_value
    overrides = {k: parse_value(v) for k, v in (item.split("=") for item in tiny)}
    kw = dict(task=task, algo=algo, seed=2, steps=4096, eval_episodes=2, checkpoint_every=1024, quiet=True,
              overrides=overrides)
    full = run_one(RunSpec(out=str(tmp_path / "a"), **kw))
    assert full["status"] == "done"
    part = run_one(RunSpec(out=str(tmp_path / "b"), **kw), stop=StopAfter(6))
    assert part["status"] == "interrupted" and part["steps"] < 4096
    again = run_one(RunSpec(out=str(tmp_path / "b"), resume=True, **kw))
    assert again["status"] == "done"
    a = deep_files(tmp_path / "a" / task / algo / "seed_2")
    b = deep_files(tmp_path / "b" / task / algo / "seed_2")
    assert a[0] == b[0]
    assert tensors_equal(a[1], b[1])
    assert a[2] == b[2]


def test_a_nan_in_a_loss_stops_the_run_and_keeps_the_checkpoint(tmp_path, monkeypatch):
    from torchrl.objectives import ClipPPOLoss

    from benchmarks.experiment import parse_value
    overrides = {k: parse_value(v) for k, v in (item.split("=") for item in TINY_PPO)}
    kw = dict(task="toy_vs_stalker-v0", algo="ppo", seed=0, steps=4096, eval_episodes=2, checkpoint_every=512,
              quiet=True, overrides=overrides, out=str(tmp_path))
    forward = ClipPPOLoss.forward
    calls = {"n": 0}

    def poisoned(self, td):
        out = forward(self, td)
        calls["n"] += 1
        if calls["n"] > 12:  # after a few good updates (and checkpoints)
            out.set("loss_objective", out.get("loss_objective") * float("nan"))
        return out

    monkeypatch.setattr(ClipPPOLoss, "forward", poisoned)
    with pytest.raises(RunError, match=r"training stopped at .*loss term mouse\.loss_objective is "
                       r"nan.*checkpoint"):
        run_one(RunSpec(**kw))
    run_dir = tmp_path / "toy_vs_stalker-v0" / "ppo" / "seed_0"
    ckpts = sorted((run_dir / "checkpoints").glob("step_*.npz"))
    assert ckpts and not (run_dir / "eval.json").exists()
    with np.load(ckpts[-1]) as z:  # the last checkpoint is whole and finite
        meta = json.loads(str(z["meta"]))
        assert 0 < meta["steps"] < 4096
        for k in z.files:
            if k.startswith("state__") and z[k].dtype.kind == "f":
                assert np.isfinite(z[k]).all(), k
    monkeypatch.setattr(ClipPPOLoss, "forward", forward)
    done = run_one(RunSpec(**dict(kw, resume=True)))
    assert done["status"] == "done"


@pytest.mark.parametrize("algo,task,tiny,per_step,per_batch", [
    ("ppo", "toy_vs_stalker-v0", TINY_PPO, 16, 256),
    ("dqn", "cat_and_mouse-v0", TINY_DQN, 16, 128),
])
def test_the_progress_bar_moves_from_the_first_steps_and_changes_no_result(tmp_path, monkeypatch, algo, task,
                                                                           tiny, per_step, per_batch):
    """A batched learner's bar moves after each step of its worlds (16 frames), long before its
    first batch ends; it ends at the budget rounded up to whole batches; the files of the run
    equal a --quiet run's byte for byte."""
    import tqdm
    from benchmarks.experiment import parse_value

    bars = []

    class Recorder(tqdm.tqdm):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            self.counts = []
            bars.append(self)

        def update(self, n=1):
            out = super().update(n)
            self.counts.append(self.n)
            return out

    monkeypatch.setattr(tqdm, "tqdm", Recorder)
    overrides = {k: parse_value(v) for k, v in (item.split("=") for item in tiny)}
    steps = 2 * per_batch - 100  # two batches
    kw = dict(task=task, algo=algo, seed=1, steps=steps, eval_episodes=1, overrides=overrides)
    shown = run_one(RunSpec(out=str(tmp_path / "shown"), **kw))
    quiet = run_one(RunSpec(out=str(tmp_path / "quiet"), quiet=True, **kw))
    assert shown["status"] == quiet["status"] == "done"
    (bar,) = bars
    assert bar.total == 2 * per_batch and bar.n == 2 * per_batch
    assert bar.counts[:3] == [per_step, 2 * per_step, 3 * per_step]  # before the first batch's end
    assert len([c for c in bar.counts if c < per_batch]) == per_batch // per_step - 1
    for name in ("episodes.csv", "eval.json"):
        a = (tmp_path / "shown" / task / algo / "seed_1" / name).read_bytes()
        assert a == (tmp_path / "quiet" / task / algo / "seed_1" / name).read_bytes(), name
