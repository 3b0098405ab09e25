"""benchmarks.evaluate: the check's classes (identical, within tolerance, another path, differs)
and exit statuses on a tiny run made here and perturbed; the rewrite; sampled and mean actions."""

import copy
import json
import shutil
from pathlib import Path

import pytest

from benchmarks.evaluate import ATOL, RTOL, acting, compare, evaluate_run, main
from benchmarks.experiment import RunSpec, run_one
from benchmarks.metrics import summarize_episodes
from benchmarks.tasks import get_task

ROOT = Path(__file__).resolve().parent.parent
TASK, EPISODES = "playmeow_dot-v1", 3


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A finished Q-learning run of the dot (a few episodes of training, 3 of evaluation)."""
    out = tmp_path_factory.mktemp("runs")
    res = run_one(RunSpec(task=TASK, algo="qlearning", seed=0, out=str(out), steps=1500,
                          eval_episodes=EPISODES, eval_every=0, quiet=True))
    assert res["status"] == "done"
    return out / TASK / "qlearning" / "seed_0"


@pytest.fixture
def run(tiny_run, tmp_path) -> Path:
    """A copy of the tiny run, to perturb."""
    return Path(shutil.copytree(tiny_run, tmp_path / TASK / "qlearning" / "seed_0"))


def edit(run_dir: Path, change) -> dict:
    """Apply `change` to the folder's eval.json (in place) and return the new contents."""
    ev = json.loads((run_dir / "eval.json").read_text())
    change(ev)
    (run_dir / "eval.json").write_text(json.dumps(ev))
    return ev


def agents():
    return get_task(TASK).config.agents


def another_path(ev, noise=True):
    """Episode 0 one step longer (as on another CPU), episode 1's path 3e-6 longer (float noise),
    and the metrics those rows give: a consistent eval.json of the same seeds."""
    ev["per_episode"][0]["length"] += 1
    ev["per_episode"][0]["duration_s"] += 0.1
    if noise:
        ev["per_episode"][1]["path_m"] *= 1 + 3e-6
    ev["metrics"] = summarize_episodes(ev["per_episode"], agents())


def test_compare_tolerance_is_relative_and_integers_are_exact():
    assert compare(1.5, 1.5) == []
    assert compare(1.0, 1.0 + 0.9 * RTOL) == [("", True, 1.0, 1.0 + 0.9 * RTOL)]
    assert compare(1.0, 1.0 + 2 * RTOL)[0][1] is False
    assert compare(0.0, ATOL / 2)[0][1] is True and compare(0.0, 2 * ATOL)[0][1] is False
    assert compare(3, 4) == [("", False, 3, 4)]
    assert compare("timeout", "cat_tired")[0][1] is False
    # a metric's bounds compare relative to its largest figure (a bound near 0 is no finer)
    metric = {"mean": 100.0, "ci95": [-0.001, 200.0], "n": 30}
    near = copy.deepcopy(metric)
    near["ci95"][0] += 1e-4
    assert compare(metric, near, "m") == [("m.ci95.0", True, -0.001, -0.001 + 1e-4)]
    # keys only the new evaluation has are not compared; a missing one is a difference
    assert compare({"a": 1}, {"a": 1, "b": 2}) == []
    assert compare({"a": 1, "b": 2}, {"a": 1}) == [("b", False, 2, "<absent>")]


def test_a_fresh_run_checks_identical(tiny_run, capsys):
    assert main(["--check", str(tiny_run)]) == 0
    out = capsys.readouterr().out
    assert f"floats within rtol {RTOL:g} + atol {ATOL:g}" in out
    assert f"identical         {tiny_run}" in out
    assert "1 of 1 run folders reproduce their eval.json (1 identical, 0 within tolerance)" in out


def test_save_writes_what_the_check_evaluated(tiny_run, tmp_path):
    assert main(["--check", str(tiny_run), "--save", str(tmp_path / "saved")]) == 0
    saved = json.loads((tmp_path / "saved" / TASK / "qlearning" / "seed_0.json").read_text())
    recorded = json.loads((tiny_run / "eval.json").read_text())
    assert saved["per_episode"] == recorded["per_episode"] and saved["metrics"] == recorded["metrics"]


def test_float_noise_is_within_tolerance_and_exits_0(run, capsys):
    ev = edit(run, lambda ev: ev["per_episode"][1].update(path_m=ev["per_episode"][1]["path_m"] * (1 + 3e-6)))
    assert main(["--check", str(run)]) == 0
    out = capsys.readouterr().out
    assert f"within tolerance  {run}" in out
    assert "largest relative difference 3.0e-06: per_episode.1.path_m" in out
    assert repr(ev["per_episode"][1]["path_m"]) in out
    assert "(0 identical, 1 within tolerance)" in out


def test_an_episode_on_another_path_is_named_and_exits_3_or_1_with_strict(run, capsys):
    ev = edit(run, another_path)
    assert main(["--check", str(run)]) == 3
    out = capsys.readouterr().out
    seed, length = ev["env_seeds"][0], ev["per_episode"][0]["length"]
    assert f"another path      {run}" in out
    assert f"1 of {EPISODES} episodes took another path" in out
    assert f"episode 0 (env seed {seed}): length {length} there, {length - 1} here" in out
    assert "0 of 1 run folders reproduce" in out and "1 with episodes on another path; 0 differ" in out
    assert main(["--check", "--strict", str(run)]) == 1


def test_a_float_drifted_beyond_tolerance_with_the_same_events_is_another_path(run, capsys):
    def drift(ev):
        ev["per_episode"][0]["path_m"] *= 1 + 1e-4
        ev["per_episode"][1]["path_m"] *= 1 + 3e-6  # noise elsewhere
        ev["metrics"] = summarize_episodes(ev["per_episode"], agents())
    ev = edit(run, drift)
    assert main(["--check", str(run)]) == 3
    out = capsys.readouterr().out
    first = ev["per_episode"][0]
    assert f"episode 0 (env seed {ev['env_seeds'][0]}): path_m {first['path_m']!r} there" in out
    assert "(relative 1.0e-04; no event differs)" in out


def test_another_path_without_float_noise_differs(run, capsys):
    edit(run, lambda ev: another_path(ev, noise=False))
    assert main(["--check", str(run)]) == 1
    out = capsys.readouterr().out
    assert f"differs           {run}" in out and "no float noise to amplify" in out


def test_a_metric_that_does_not_follow_differs(run, capsys):
    def change(ev):
        ev["metrics"]["duration_s"]["mean"] += 0.5
    old = edit(run, change)["metrics"]["duration_s"]["mean"]
    assert main(["--check", str(run)]) == 1
    assert f"metrics.duration_s.mean: {old!r} there, {old - 0.5!r} here" in capsys.readouterr().out

    def both(ev):  # episodes on another path, and a metric their rows do not give
        another_path(ev)
        ev["metrics"]["engagements"]["n"] = 99
    edit(run, both)
    assert main(["--check", str(run)]) == 1
    out = capsys.readouterr().out
    assert f"metrics.engagements.n: 99 there, {EPISODES} here (recomputed from eval.json's own rows)" in out


def test_other_seeds_or_fewer_episodes_differ(run, capsys):
    edit(run, lambda ev: ev["env_seeds"].__setitem__(2, 7))
    assert main(["--check", str(run)]) == 1
    assert "env_seeds.2: 7 there" in capsys.readouterr().out

    def fewer(ev):
        ev["env_seeds"][2] = ev["per_episode"][2]["env_seed"]  # the seeds as they were
        ev["per_episode"].pop()
    edit(run, fewer)
    assert main(["--check", str(run)]) == 1
    assert f"per_episode: {EPISODES - 1} episodes there, {EPISODES} here" in capsys.readouterr().out


def test_a_committed_folder_reproduces_and_a_changed_copy_differs(tmp_path, capsys):
    committed = ROOT / "results" / "toy_vs_stalker-v0" / "scripted_still" / "seed_0"
    copy_dir = Path(shutil.copytree(committed, tmp_path / "toy_vs_stalker-v0" / "scripted_still" / "seed_0"))

    def longer(ev):
        ev["per_episode"][3]["duration_s"] += 0.1
    edit(copy_dir, longer)
    assert main(["--check", str(committed), str(copy_dir)]) == 1
    out = capsys.readouterr().out
    assert f"identical         {committed}" in out and f"differs           {copy_dir}" in out
    assert "episode 3 (env seed" in out and "1 of 2 run folders reproduce their eval.json" in out


def test_rewrite_replaces_the_evaluation_and_records_the_command(run, tiny_run, capsys):
    before = json.loads((run / "eval.json").read_text())
    edit(run, another_path)
    assert main(["--rewrite", str(run)]) == 0
    out = capsys.readouterr().out
    assert f"another path      {run}" in out and "eval.json rewritten" in out
    after = json.loads((run / "eval.json").read_text())
    re = after.pop("reevaluated")
    assert re["command"] == ["python", "-m", "benchmarks.evaluate", "--rewrite", str(run)]
    assert set(re) >= {"git_commit", "git_dirty", "platform", "packages", "started"}
    assert re["replaced"] == ["env_seeds", "metrics", "per_episode"]
    assert after == before  # the evaluation as it was, every training key kept
    assert main(["--check", str(run)]) == 0


def test_rewrite_inside_results_needs_reference_and_options_are_checked(capsys):
    committed = ROOT / "results" / "toy_vs_stalker-v0" / "scripted_still" / "seed_0"
    text = (committed / "eval.json").read_text()
    for argv, message in [(["--rewrite", str(committed)], "--rewrite"),
                          (["--check", "--rewrite", str(committed)], "not both"),
                          (["--check", "--episodes", "2", str(committed)], "take no --task, --episodes"),
                          (["--strict", str(committed)], "--strict and --save go with --check"),
                          ([str(committed)] * 2, "several run folders need --check or --rewrite")]:
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2
        assert message in capsys.readouterr().err
    assert (committed / "eval.json").read_text() == text


@pytest.mark.slow  # 3 PPO episodes (~900 steps) on the single env: 30 s on the busy 2-core machine
def test_ppo_is_evaluated_with_sampled_and_mean_actions_on_the_same_seeds(tmp_path):
    ppo = ROOT / "results" / "toy_vs_stalker-v0" / "ppo" / "seed_0"  # short episodes: the cat catches the toy
    both = evaluate_run(ppo, episodes=1)
    assert both["policy"] == "stochastic"
    assert [r["env_seed"] for r in both["per_episode_mean_action"]] == both["env_seeds"]
    assert both["metrics_mean_action"]["duration_s"]["n"] == 1
    assert both["per_episode_mean_action"] != both["per_episode"]
    assert main([str(ppo), "--episodes", "1", "--actions", "mean", "--out", str(tmp_path / "mean.json")]) == 0
    mean = json.loads((tmp_path / "mean.json").read_text())
    assert mean["policy"] == "deterministic" and "metrics_mean_action" not in mean
    assert mean["per_episode"] == both["per_episode_mean_action"]
    assert mean["metrics"] == both["metrics_mean_action"]


def test_acting_switches_a_ppo_policy_and_restores_it():
    from agents.ppo import PPO
    run_dir = ROOT / "results" / "toy_vs_stalker-v0" / "ppo" / "seed_0"
    policy = PPO.load_policy(run_dir, get_task("toy_vs_stalker-v0"))
    assert policy.both_actions and policy.kind == "stochastic"
    with acting(policy, "mean"):
        assert policy.kind == "deterministic"
    assert policy.kind == "stochastic"
    message = "--actions 'greedy': must be one of sampled, mean"
    with pytest.raises(ValueError, match=message), acting(policy, "greedy"):
        pass


def test_bc_acts_one_way_only(capsys):
    bc = ROOT / "results" / "playmeow_dot-v1" / "bc" / "seed_0"
    assert main([str(bc), "--episodes", "1", "--actions", "sampled"]) == 2
    err = capsys.readouterr().err
    assert "--actions sampled: this policy acts one way only (deterministic: mean actions)" in err
