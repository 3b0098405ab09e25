"""The turret benchmark runs end to end on a tiny budget (numbers are reported, not asserted)."""

import pytest

from benchmarks import turret_bench


def test_speed_and_jitter_tiny(tmp_path, monkeypatch):
    res = turret_bench.bench_speed(calls=300)
    assert res["nominal"]["calls"] == 200 and res["nominal"]["reasons"].keys() <= {"slew_limit"}
    assert "keepout" in res["intervention"]["reasons"]
    res = turret_bench.bench_jitter(0.3)
    assert res["loop_timing"]["ticks"] > 0 and res["loop_timing"]["host_watchdog_trips"] == 0
    assert set(res) >= {"pass", "loop_timing", "target_max_period_s"}


def test_hil_tiny(tmp_path, monkeypatch):
    pytest.importorskip("pymunk")
    monkeypatch.setattr(turret_bench, "OUT", tmp_path)
    res = turret_bench.bench_hil(episodes=2, max_seconds=3.0, cat="stalker", toy="run_away")
    assert len(res["pure_simulation"]["episodes"]) == 2 and len(res["through_turret"]["episodes"]) == 2
    assert (tmp_path / "hil.png").exists()
    for e in res["through_turret"]["episodes"]:
        assert 0.0 <= e["engaged_s"] <= e["duration_s"] + 1e-9 <= 3.0 + 1e-9
