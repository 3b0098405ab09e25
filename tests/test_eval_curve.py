"""Periodic held-out evaluation (eval_curve.csv): it does not change training (episodes.csv and the
final policy are the same bytes with and without it), its seeds are held out, and a resumed run's
curve continues as an uninterrupted one's."""

import json

import pytest

from benchmarks.experiment import RunSpec, run_one
from benchmarks.experiment.curve import CURVE_FILE, curve_env_seeds, read_curve
from benchmarks.tasks import eval_env_seeds, train_env_seed
from tests.test_runner import StopAfter

KW = dict(task="cat_and_mouse-v0", seed=3, steps=1500, eval_episodes=2, checkpoint_every=350, quiet=True)


def _dir(root, algo="qlearning"):
    return root / "cat_and_mouse-v0" / algo / "seed_3"


def _same_points(a: dict, b: dict):
    """Equal curves but for the wall-clock columns."""
    assert set(a) == set(b)
    for k in a:
        if k not in ("wall_s", "eval_s"):
            assert a[k] == pytest.approx(b[k], nan_ok=True, rel=0, abs=0), k


def test_curve_seeds_are_held_out():
    seeds = set(curve_env_seeds(1999, 1000)) | set(curve_env_seeds(0, 1000))
    assert not seeds & set(eval_env_seeds(1999, 1000)) and not seeds & set(eval_env_seeds(0, 1000))
    assert min(seeds) > train_env_seed(1999, 999_999)
    with pytest.raises(ValueError, match="episodes=0"):
        curve_env_seeds(0, 0)


@pytest.mark.parametrize("algo", ["qlearning"])
def test_periodic_evaluation_leaves_training_unchanged(tmp_path, algo):
    on = run_one(RunSpec(out=str(tmp_path / "on"), algo=algo, curve_episodes=3, **KW))
    off = run_one(RunSpec(out=str(tmp_path / "off"), algo=algo, eval_every=0, **KW))
    assert on["status"] == off["status"] == "done"
    a, b = _dir(tmp_path / "on", algo), _dir(tmp_path / "off", algo)
    assert (a / "episodes.csv").read_bytes() == (b / "episodes.csv").read_bytes()
    assert (a / "tables.npz").read_bytes() == (b / "tables.npz").read_bytes()
    ev_a, ev_b = (json.loads((d / "eval.json").read_text()) for d in (a, b))
    assert ev_a["metrics"] == ev_b["metrics"]
    assert not (b / CURVE_FILE).exists()
    assert json.loads((b / "config.json").read_text())["eval_curve"] is None
    curve = read_curve(a / CURVE_FILE)
    steps = [int(s) for s in curve["steps"]]
    # a point at the first episode end past each multiple of 350, and one at the end of the budget
    assert len(steps) == 5 and steps == sorted(steps) and steps[-1] == on["steps"]
    assert all(s >= 350 * (i + 1) for i, s in enumerate(steps[:-1]))
    assert curve["n"] == [3.0] * 5 and all(0 < d <= 100 for d in curve["duration_s"])
    assert curve["wall_s"] == sorted(curve["wall_s"]) and all(e > 0 for e in curve["eval_s"])
    settings = json.loads((a / "config.json").read_text())["eval_curve"]
    assert settings == {"every": 350, "episodes": 3, "env_seeds": curve_env_seeds(3, 3)[::2]}
    timing = json.loads((a / "timing.json").read_text())["segments"][0]
    assert timing["eval_curve_seconds"] == pytest.approx(sum(curve["eval_s"]), abs=0.01)
    assert 20 < timing["peak_rss_mib"] < 64 * 1024  # this process's peak so far: torch alone is more than 20


def test_resumed_curve_continues_as_an_uninterrupted_one(tmp_path):
    full = run_one(RunSpec(out=str(tmp_path / "a"), algo="qlearning", curve_episodes=3, **KW))
    part = run_one(RunSpec(out=str(tmp_path / "b"), algo="qlearning", curve_episodes=3, **KW),
                   stop=StopAfter(70))
    assert part["status"] == "interrupted" and 700 < part["steps"] < 1050
    run_b = _dir(tmp_path / "b")
    assert len(read_curve(run_b / CURVE_FILE)["steps"]) == 2  # its points before the stop
    # a crash after a point past the checkpoint: the row is dropped and played again
    with (run_b / CURVE_FILE).open("a") as f:
        f.write("99999" + ",1" * (len(read_curve(run_b / CURVE_FILE)) - 1) + "\n")
    again = run_one(RunSpec(out=str(tmp_path / "b"), algo="qlearning", curve_episodes=3, resume=True, **KW))
    assert again["status"] == "done" and full["status"] == "done"
    _same_points(read_curve(_dir(tmp_path / "a") / CURVE_FILE), read_curve(run_b / CURVE_FILE))


class _Killed(BaseException):
    """The process killed: nothing after the raise runs, no file is written at the end."""


class KillAfter(StopAfter):
    def is_set(self):
        if super().is_set():
            raise _Killed
        return False


def test_a_killed_run_resumes_with_the_time_it_had_trained(tmp_path):
    kw = dict(out=str(tmp_path), algo="qlearning", curve_episodes=3, **KW)
    with pytest.raises(_Killed):
        run_one(RunSpec(**kw), stop=KillAfter(70))
    run_dir = _dir(tmp_path)
    assert not (run_dir / "timing.json").exists()  # written only at the end of a segment
    done = run_one(RunSpec(resume=True, **kw))
    assert done["status"] == "done"
    resumed = json.loads((run_dir / "config.json").read_text())["resumed"][0]["from"]
    first, second = json.loads((run_dir / "timing.json").read_text())["segments"]
    # the killed segment's time up to the checkpoint resumed from, kept in that checkpoint
    assert resumed == f"step_{first['end_steps']:012d}.npz" and first["start_steps"] == 0
    assert 350 <= first["end_steps"] < 1050 and first["seconds"] > 0
    assert second["start_steps"] == first["end_steps"] and second["end_steps"] == done["steps"]
    # and the curve's training seconds go on from it
    wall = read_curve(run_dir / CURVE_FILE)["wall_s"]
    assert wall == sorted(wall)


def test_bad_curve_settings_are_refused(tmp_path):
    from benchmarks.experiment import RunError
    with pytest.raises(RunError, match="--eval-every=-1"):
        run_one(RunSpec(out=str(tmp_path), algo="qlearning", eval_every=-1, **KW))
    with pytest.raises(RunError, match="--curve-episodes=0"):
        run_one(RunSpec(out=str(tmp_path), algo="qlearning", curve_episodes=0, **KW))
    assert not any(tmp_path.iterdir())


TINY_PPO = {"num_envs": 16, "rollout_len": 16, "minibatch_size": 128, "epochs": 2, "hidden": [32, 32]}


@pytest.mark.slow  # two PPO runs and their single-env evaluations: a minute and a half on a busy machine
def test_periodic_evaluation_leaves_a_batched_learner_unchanged(tmp_path):
    pytest.importorskip("torchrl")
    kw = dict(task="toy_vs_stalker-v0", algo="ppo", seed=0, steps=1536, eval_episodes=1, checkpoint_every=512,
              quiet=True, overrides=TINY_PPO)
    on = run_one(RunSpec(out=str(tmp_path / "on"), curve_episodes=1, **kw))
    off = run_one(RunSpec(out=str(tmp_path / "off"), eval_every=0, **kw))
    assert on["status"] == off["status"] == "done"
    a, b = (tmp_path / d / "toy_vs_stalker-v0" / "ppo" / "seed_0" for d in ("on", "off"))
    for name in ("episodes.csv", "policy.pt", "policy.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    steps = read_curve(a / CURVE_FILE)["steps"]
    assert steps == [512.0, 1024.0, 1536.0]  # at the batch ends (256 frames) that reach 512 and 1024, the end


def test_a_scripted_run_has_no_curve_unless_asked(tmp_path):
    kw = dict(task="toy_vs_stalker-v0", algo="scripted", seed=0, steps=300, eval_episodes=1, quiet=True,
              overrides={"toy": "circle"})
    run_one(RunSpec(out=str(tmp_path / "default"), **kw))
    run_one(RunSpec(out=str(tmp_path / "asked"), eval_every=150, **kw))
    default, asked = (tmp_path / d / "toy_vs_stalker-v0" for d in ("default", "asked"))
    assert not list(default.glob(f"*/seed_0/{CURVE_FILE}"))
    (curve,) = asked.glob(f"*/seed_0/{CURVE_FILE}")
    # 2 points of 10 episodes up to 1,000 steps would be far over a tenth of 300 steps: 1 a point, as asked
    assert read_curve(curve)["n"] == [1.0, 1.0]


def test_a_budget_too_small_for_a_curve_gets_none_by_default(tmp_path):
    run_one(RunSpec(out=str(tmp_path), algo="qlearning", **KW))  # 1,500 steps: under 10 points x 1 x 1,000
    run_dir = _dir(tmp_path)
    assert not (run_dir / CURVE_FILE).exists()
    assert json.loads((run_dir / "config.json").read_text())["eval_curve"] is None
