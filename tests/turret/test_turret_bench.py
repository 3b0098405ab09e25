"""The turret benchmark runs end to end on a tiny budget (numbers are reported, not asserted)."""

import pytest

from benchmarks import turret_bench


def test_speed_and_jitter_tiny(tmp_path, monkeypatch):
    res = turret_bench.bench_speed(calls=300)
    assert res["nominal"]["calls"] == 200 and res["nominal"]["reasons"].keys() <= {"slew_limit"}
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


def test_hil_tiny_with_the_best_learned_toy(tmp_path, monkeypatch):
    pytest.importorskip("pymunk")
    pick = turret_bench.best_learned_run()
    assert pick is not None and pick["algo"] in ("qlearning", "mc_control")
    assert pick["eval"]["duration_s"]["mean"] >= 8.0 and "run_away_eval_same_seeds" in pick
    monkeypatch.setattr(turret_bench, "OUT", tmp_path)
    res = turret_bench.bench_hil(episodes=2, max_seconds=3.0, cat="stalker", toy="run_away", learned="auto")
    lr = res["learned"]
    assert lr["run_dir"] == str(pick["run_dir"]) and lr["eval_json"] == pick["eval"]
    for part in ("pure_simulation", "through_turret"):
        assert [e["seed"] for e in lr[part]["episodes"]] == [0, 1]
        for e in lr[part]["episodes"]:
            assert 0.0 <= e["engaged_s"] <= e["duration_s"] + 1e-9 <= 3.0 + 1e-9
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
