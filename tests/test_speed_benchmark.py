"""The speed benchmark's harness runs and writes its figures (the figures themselves are measured
by ``python -m benchmarks.speed``, never asserted in tests)."""

import json

from benchmarks import speed


def test_speed_benchmark_writes_every_row(tmp_path, capsys):
    out = tmp_path / "env.json"
    speed.main(["--steps", "300", "--repeats", "2", "--json", str(out)])
    got = json.loads(out.read_text())
    rows = got["steps_per_second"]
    assert set(rows) == {"default (random layout, kinematic + rays)", "obs_mode=playmeow",
                         "continuous dot, playmeow obs and rewards", speed.FLOOR}
    assert all(v > 0 for v in rows.values()) and got["reset_ms"] > 0
    assert got["fraction_of_floor"]["obs_mode=playmeow"] == rows["obs_mode=playmeow"] / rows[speed.FLOOR]
    printed = capsys.readouterr().out
    assert "obs_mode=playmeow" in printed and "target 40,000" in printed
