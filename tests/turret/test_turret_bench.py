"""The turret benchmark runs end to end on a tiny budget (numbers are reported, not asserted)."""

import pytest

from benchmarks import turret_bench


def test_speed_and_jitter_tiny(tmp_path, monkeypatch):
    res = turret_bench.bench_speed(calls=300)
    # from home
    assert res["nominal"]["calls"] == 200 and res["nominal"]["reasons"].keys() <= {"slew_limit", "large_move"}
    assert "keepout" in res["intervention"]["reasons"]
    res = turret_bench.bench_jitter(0.3)
    assert res["loop_timing"]["ticks"] > 0 and res["loop_timing"]["host_watchdog_trips"] == 0
    assert set(res) >= {"pass", "loop_timing", "target_max_period_s", "platform_bare_loop"}
    bare = res["platform_bare_loop"]
    assert 14 <= bare["ticks"] <= 17 and 0.015 < bare["mean_period_s"] < 0.03  # 0.3 s at 50 Hz
    assert bare["max_period_s"] >= bare["p99_period_s"] > 0 and bare["max_period_s"] >= bare["mean_period_s"]
    assert "platform_bare_loop" not in turret_bench.bench_jitter(0.1, baseline=False)


def test_hil_tiny(tmp_path, monkeypatch):
    pytest.importorskip("pymunk")
    monkeypatch.setattr(turret_bench, "OUT", tmp_path)
    res = turret_bench.bench_hil(episodes=2, max_seconds=3.0, cat="stalker", toy="run_away")
    assert len(res["pure_simulation"]["episodes"]) == 2 and len(res["through_turret"]["episodes"]) == 2
    assert (tmp_path / "hil.png").exists()
    for e in res["through_turret"]["episodes"]:
        assert 0.0 <= e["engaged_s"] <= e["duration_s"] + 1e-9 <= 3.0 + 1e-9


def test_the_learned_toys_auto_picks():
    """``--learned auto``: the best tabular toy of toy_vs_stalker-v0, and the best PPO, BC->PPO and
    BC dots of playmeow_dot-v1 chosen by the algo their policy.json names (not by folder name)."""
    import json

    pick = turret_bench.best_learned_run()
    assert pick is not None and pick["algo"] in ("qlearning", "mc_control")
    assert pick["eval"]["duration_s"]["mean"] >= 8.0 and "run_away_eval_same_seeds" in pick
    deep = turret_bench.best_deep_runs()
    assert [d["algo"] for d in deep] == ["PPO", "BCPPO", "BC"]
    base = turret_bench.ROOT / "results" / "playmeow_dot-v1"
    for d in deep:
        best = max(json.loads(ev.read_text())["metrics"]["duration_s"]["mean"]
                   for ev in base.glob("*/seed_*/eval.json")
                   if (ev.parent / "policy.json").exists()
                   and json.loads((ev.parent / "policy.json").read_text()).get("algo") == d["algo"])
        assert d["eval"]["duration_s"]["mean"] == best and "run_away_eval_same_seeds" in d
        assert json.loads((turret_bench.ROOT / d["run_dir"] / "policy.json").read_text())["algo"] == d["algo"]
    assert deep[0]["eval"]["duration_s"]["mean"] > 95.0  # the PPO dot keeps the cat playing the whole session


def test_hil_tiny_with_learned_toys(tmp_path, monkeypatch):
    """A tabular toy (an empty room: its task has random furniture) and a deep one (PPO, in its
    task's living room), each on the same seeds in pure simulation and through the turret."""
    pytest.importorskip("pymunk")
    pytest.importorskip("torch")
    pick = turret_bench.best_learned_run()
    ppo = turret_bench.best_deep_runs()[0]
    monkeypatch.setattr(turret_bench, "OUT", tmp_path)
    res = turret_bench.bench_hil(episodes=2, max_seconds=2.0, cat="stalker", toy="run_away",
                                 learned=[str(pick["run_dir"]), f"{ppo['run_dir']}#mean"], learned_episodes=2)
    tab, deep = res["learned"]
    assert (tab["run_dir"] == str(pick["run_dir"])
            and (tab["layout"], tab["obs_mode"]) == ("empty", "kinematic"))
    assert tab["rebuilt_engagement_agrees"] is None
    assert deep["run_dir"] == str(ppo["run_dir"]) and deep["algo"] == "PPO" and deep["action"] == "mean"
    assert (deep["layout"], deep["obs_mode"]) == ("living_room", "playmeow")
    assert 0.0 <= deep["rebuilt_engagement_agrees"] <= 1.0
    for lr in (tab, deep):
        for part in ("pure_simulation", "through_turret"):
            assert [e["seed"] for e in lr[part]["episodes"]] == [0, 1]
            for e in lr[part]["episodes"]:
                assert 0.0 <= e["engaged_s"] <= e["duration_s"] + 1e-9 <= 2.0 + 1e-9
    assert (tmp_path / "hil.png").exists()
    res = turret_bench.bench_hil(episodes=1, max_seconds=1.0, cat="stalker", toy="run_away", plot=False)
    assert "learned" not in res


def test_jitter_with_the_console_and_a_page_connected():
    pytest.importorskip("fastapi")
    res = turret_bench.bench_jitter(1.0, baseline=False, console=True)
    assert res["console"] is True and res["page"] in ("chromium", "sse-reader")
    assert abs(res["loop_timing"]["ticks"] - 50) <= 2 and abs(res["without_console"]["ticks"] - 50) <= 2
    extra = res["console_extra_work_per_tick_s"]
    assert extra == res["loop_timing"]["mean_work_s"] - res["without_console"]["mean_work_s"]
    assert res["console_pass"] == (extra < 0.001)
