"""benchmarks.suite: the normalised score, its interval, and the suite command on a tiny day."""

import json
import math

import numpy as np
import pytest

from benchmarks import suite


def test_normalised():
    assert suite.normalised(5.0, 2.0, 8.0) == 0.5
    assert suite.normalised(2.0, 2.0, 8.0) == 0.0
    assert suite.normalised(8.0, 2.0, 8.0) == 1.0
    assert suite.normalised(11.0, 2.0, 8.0) == 1.5  # above the ceiling: the oracle must get stronger
    assert suite.normalised(0.0, 2.0, 8.0) == pytest.approx(-1 / 3)
    with pytest.raises(ValueError, match="ceiling=2.0 must be above floor=2.0"):
        suite.normalised(1.0, 2.0, 2.0)
    with pytest.raises(ValueError, match="policy=nan"):
        suite.normalised(math.nan, 2.0, 8.0)


def test_normalised_score_of_means_and_its_interval():
    floor = [10.0, 20.0, 30.0, 40.0]
    ceiling = [110.0, 220.0, 330.0, 440.0]
    # each day halfway: every resample of the days gives 0.5 exactly
    half = [f + 0.5 * (c - f) for f, c in zip(floor, ceiling)]
    s = suite.normalised_score(half, floor, ceiling, n=500)
    assert (s["score"], s["lo"], s["hi"]) == pytest.approx((0.5, 0.5, 0.5))
    assert (s["days"], s["resamples"]) == (4, 500)
    # the score is that of the means, not the mean of the days' scores
    p = [10.0, 20.0, 30.0, 440.0]
    s = suite.normalised_score(p, floor, ceiling, rng_seed=3, n=2000)
    assert s["score"] == pytest.approx((np.mean(p) - 25.0) / (275.0 - 25.0))
    assert s["lo"] < s["score"] < s["hi"]
    assert s == suite.normalised_score(p, floor, ceiling, rng_seed=3, n=2000)  # seeded
    g = np.random.default_rng(0)
    f12, c12 = g.uniform(0, 10, 12), g.uniform(50, 60, 12)
    p12 = g.uniform(10, 40, 12)
    assert (suite.normalised_score(p12, f12, c12, rng_seed=3)["lo"]
            != suite.normalised_score(p12, f12, c12, rng_seed=4)["lo"])
    with pytest.raises(ValueError, match="same days"):
        suite.normalised_score([1.0, 2.0], floor, ceiling)
    with pytest.raises(ValueError, match="floor must be a non-empty"):
        suite.normalised_score(p, [1.0, math.nan, 2.0, 3.0], ceiling)
    with pytest.raises(ValueError, match="n=0"):
        suite.normalised_score(p, floor, ceiling, n=0)


def test_day_rows():
    sessions = [dict(engagement_s=10.0, duration_s=50.0, response_latency_s=0.2, engagements=4,
                     path_m=8.0, tiredness=12.0),
                dict(engagement_s=5.0, duration_s=20.0, response_latency_s=math.nan, engagements=1,
                     path_m=2.0, tiredness=20.0)]
    d = suite.day_rows(sessions)
    assert d == {"engaged_s": 15.0, "duration_s": 70.0, "latency_s": 0.2, "path_efficiency": 0.5,
                 "tiredness": 16.0, "sessions": 2}


def _tiny(out, *extra):
    return ["--task", "playmeow_days-v0", "--days-train", "1", "--days-heldout", "2", "--sessions", "2",
            "--max-cycles", "15", "--toys", "still", "--out", str(out), "--quiet", *extra]


def test_suite_command_writes_its_table_and_resumes(tmp_path):
    result = suite.main(_tiny(tmp_path))
    data = json.loads((tmp_path / "suite.json").read_text())
    table = (tmp_path / "suite.md").read_text()
    assert [r["name"] for r in data["rows"]] == ["random_walk", "oracle", "still"]
    assert data["command"].startswith("python -m benchmarks.suite --task playmeow_days-v0")
    assert data["command"] in table and "| `oracle` |" in table
    assert data["algorithms"] == [] and data["comparisons"] == [] and data["headroom"] is None  # no runs
    rows = {r["name"]: r for r in result["rows"]}
    for cats, days in (("train", 1), ("heldout", 2)):
        assert [d["cat"] for d in rows["oracle"][f"{cats}_days"]] == [
            d["cat"] for d in rows["still"][f"{cats}_days"]]  # the same cats on the same days
        assert len(rows["oracle"][f"{cats}_days"]) == days
        assert all(d["sessions"] == 2 and d["duration_s"] <= 3.0 for d in rows["still"][f"{cats}_days"])
        assert rows["random_walk"][f"{cats}_normalised"]["score"] == 0.0
        if rows["oracle"][cats]["engaged_s"] > rows["random_walk"][cats]["engaged_s"]:
            assert rows["oracle"][f"{cats}_normalised"]["score"] == 1.0
    assert {d["cat"] for d in rows["oracle"]["heldout_days"]} <= {"Miso", "Nox", "Olive", "Pip"}
    # a second call reads the parts back instead of playing again
    parts = sorted(p.name for p in (tmp_path / "parts").iterdir())
    assert len(parts) == 6
    stamps = {p: (tmp_path / "parts" / p).stat().st_mtime_ns for p in parts}
    again = suite.main(_tiny(tmp_path))
    assert {p: (tmp_path / "parts" / p).stat().st_mtime_ns for p in parts} == stamps
    assert (json.dumps(again["rows"], default=str, sort_keys=True)
            == json.dumps(result["rows"], default=str, sort_keys=True))


def test_summary_only_rewrites_the_summaries_and_plays_nothing(tmp_path, capsys):
    suite.main(_tiny(tmp_path))
    path = tmp_path / "suite.json"
    data = json.loads(path.read_text())
    # two learned "algorithms" written in as rows (copies of the oracle's and the still toy's days),
    # their summaries left stale, as a suite made by older code would hold them
    by_name = {r["name"]: r for r in data["rows"]}
    for algo, source in (("t/up", "oracle"), ("t/down", "still")):
        for seed in (0, 1):
            data["rows"].append({**by_name[source], "name": f"{algo}/seed_{seed}", "run": f"x/{algo}/{seed}"})
    data["comparisons"] = [{"claim": "stale"}]
    path.write_text(json.dumps(data))
    parts = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "parts").iterdir()}
    argv = ["--task", "playmeow_days-v0", "--out", str(tmp_path), "--summary-only", "--quiet"]
    again = suite.main(argv)
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "parts").iterdir()} == parts  # nothing played
    assert again["rows"] == json.loads(path.read_text())["rows"] == data["rows"]
    assert [a["name"] for a in again["algorithms"]] == ["t/up", "t/down"]
    (c,) = again["comparisons"]
    assert (c["a"], c["b"]) == ("t/up", "t/down") and c["diff"] > 0
    assert again["command"] == data["command"] and again["git_commit"] == data["git_commit"]
    assert again["summary"]["command"] == "python -m benchmarks.suite " + " ".join(argv)
    table = (tmp_path / "suite.md").read_text()
    assert "rewritten by `python -m benchmarks.suite --task playmeow_days-v0" in table
    assert "stale" not in table and "`t/up` scores higher than `t/down`" in table
    with pytest.raises(SystemExit) as e:
        suite.main(["--task", "mouse_days-v0", "--out", str(tmp_path), "--summary-only"])
    assert e.value.code == 2 and "is the suite of 'playmeow_days-v0'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        suite.main(["--task", "playmeow_days-v0", "--out", str(tmp_path / "none"), "--summary-only"])
    assert e.value.code == 2 and "run the suite first" in capsys.readouterr().err


def test_suite_command_refuses_bad_input(tmp_path, capsys):
    out = ["--out", str(tmp_path)]
    days = ["--task", "playmeow_days-v0"]
    for argv, message in (
            (["--task", "playmeow_dot-v1", *out], "not a days task"),
            ([*days, "--toys", "laser", *out], "'laser' is not one of"),
            ([*days, "--days-heldout", "0", *out], "--days-heldout 0"),
            ([*days, "--runs", str(tmp_path)], "not a run folder"),
            ([*days, "--out", str(suite.ROOT / "results" / "suite" / "x")], "--reference")):
        with pytest.raises(SystemExit) as e:
            suite.main(argv)
        assert e.value.code == 2
        assert message in capsys.readouterr().err


def test_oracle_speed_times_whole_sessions():
    (row,) = suite.oracle_speed(seeds=(0,), max_cycles=12)
    assert row["decisions"] == 12 and row["duration_s"] == pytest.approx(1.2)
    assert row["cpu_s"] > 0 and row["wall_s"] > 0 and 0 <= row["engaged_s"] <= 1.2
    assert row["cpu_per_100s"] == pytest.approx(100 * row["cpu_s"] / row["duration_s"])
    (mouse,) = suite.oracle_speed("toy_vs_stalker-v0", seeds=(0,), max_cycles=12)
    # a toy mouse plans every other step while the cat does not crouch, sprint or pounce
    steps = round(mouse["duration_s"] / 0.1)
    assert mouse["task"] == "toy_vs_stalker-v0" and steps / 2 <= mouse["decisions"] <= steps <= 12


def _run_row(name, train, held, engaged=100.0):
    return {"name": name, "run": f"results/{name}",
            "train_normalised": {"score": train}, "heldout_normalised": {"score": held},
            "heldout": {"engaged_s": engaged}}


def test_algorithm_rows_pool_seeds_and_the_gap_is_seed_by_seed():
    from benchmarks.stats import mean_ci
    rows = [{"name": "random_walk", "run": None},
            _run_row("t/ppo/seed_0", 0.30, 0.20, 120.0), _run_row("t/ppo/seed_1", 0.40, 0.25, 130.0),
            _run_row("t/ppo/seed_2", 0.35, 0.30, 140.0), _run_row("t/bc_ppo/seed_0", 0.10, 0.05)]
    algos = suite.algorithm_rows(rows)
    assert [a["name"] for a in algos] == ["t/ppo", "t/bc_ppo"]
    ppo = algos[0]
    assert ppo["runs"] == ["t/ppo/seed_0", "t/ppo/seed_1", "t/ppo/seed_2"]
    ci = mean_ci([0.20, 0.25, 0.30])
    assert (ppo["heldout"]["mean"], ppo["heldout"]["lo"], ppo["heldout"]["hi"]) == (ci.mean, ci.lo, ci.hi)
    assert ppo["gap"]["mean"] == pytest.approx(np.mean([0.10, 0.15, 0.05]))
    assert ppo["heldout_engaged_s"]["mean"] == pytest.approx(130.0)
    one = algos[1]
    assert one["heldout"]["n"] == 1 and math.isnan(one["heldout"]["lo"])  # one seed: no interval
    # one seed cannot be compared; the best algorithm and its headroom
    assert suite.comparisons(algos) == []
    h = suite.headroom(algos)
    assert h == {"best": "t/ppo", "score": ppo["heldout"]["mean"], "threshold": 0.8, "headroom": True}
    assert suite.headroom([]) is None


def test_comparisons_claim_only_what_the_interval_shows():
    rows = [_run_row(f"t/a/seed_{i}", 0.5, v) for i, v in enumerate([0.50, 0.52, 0.48])]
    rows += [_run_row(f"t/b/seed_{i}", 0.5, v) for i, v in enumerate([0.20, 0.22, 0.18])]
    rows += [_run_row(f"t/c/seed_{i}", 0.5, v) for i, v in enumerate([0.10, 0.60, 0.35])]
    (ab, ac, cb) = suite.comparisons(suite.algorithm_rows(rows))
    assert (ab["a"], ab["b"]) == ("t/a", "t/b") and ab["diff"] == pytest.approx(0.30)
    assert ab["claim"].startswith("`t/a` scores higher than `t/b` on the held-out cats (difference 0.3")
    assert ac["claim"].startswith("not shown: `t/a` scores higher than `t/c`")
    # each pair the way its means point: c (mean 0.35) before b (0.20), its difference positive
    assert (cb["a"], cb["b"]) == ("t/c", "t/b") and cb["diff"] == pytest.approx(0.15)
    assert cb["lo"] < 0 < cb["hi"] and cb["claim"].startswith("not shown: `t/c` scores higher than `t/b`")
    rows = [_run_row(f"t/low/seed_{i}", 0.0, v) for i, v in enumerate([0.10, 0.11, 0.09])]
    rows += [_run_row(f"t/high/seed_{i}", 0.0, v) for i, v in enumerate([0.90, 0.91, 0.89])]
    algos = suite.algorithm_rows(rows)
    (d,) = suite.comparisons(algos)
    assert (d["a"], d["b"]) == ("t/high", "t/low") and d["diff"] == pytest.approx(0.80)
    assert d["claim"].startswith("`t/high` scores higher than `t/low` on the held-out cats (difference 0.8")
    assert suite.headroom(algos)["headroom"] is False and suite.headroom(algos)["best"] == "t/high"
