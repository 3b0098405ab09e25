"""The speed benchmark's harness runs and writes its figures (the figures themselves are measured
by ``python -m benchmarks.speed``, never asserted in tests)."""

import datetime
import json
import os
import sys

import numpy as np
import pytest

from benchmarks import machine, speed
from catmouse.core.extras import install_hint


def assert_measured_on(got, argv):
    """A speed JSON says when, where and on what it was measured (benchmarks.machine)."""
    m = got["measured_on"]
    assert set(machine.KEYS) | {"load_average_end"} == set(m)
    date = datetime.datetime.fromisoformat(m["date"])
    assert date.utcoffset() == datetime.timedelta(0)
    assert abs((datetime.datetime.now(datetime.timezone.utc) - date).total_seconds()) < 3600
    assert m["cpu_count"] == os.cpu_count() and m["cpu_affinity"] == len(os.sched_getaffinity(0))
    assert isinstance(m["cpu_model"], str) and m["cpu_model"]
    for load in (m["load_average"], m["load_average_end"]):
        assert len(load) == 3 and all(isinstance(v, float) and v >= 0 for v in load)
    assert m["packages"]["numpy"] == np.__version__ and m["command"][-len(argv):] == argv
    assert m["git_commit"] is None or (len(m["git_commit"]) == 40 and int(m["git_commit"], 16) >= 0)


def test_speed_benchmark_writes_every_row(tmp_path, capsys):
    out = tmp_path / "env.json"
    speed.main(["--steps", "300", "--repeats", "2", "--json", str(out)])
    got = json.loads(out.read_text())
    assert_measured_on(got, ["--steps", "300", "--repeats", "2", "--json", str(out)])
    rows = got["steps_per_second"]
    assert set(rows) == {"default (random layout, kinematic + rays)", "obs_mode=playmeow",
                         "continuous dot, playmeow obs and rewards", speed.FLOOR}
    assert all(v > 0 for v in rows.values()) and got["reset_ms"] > 0
    assert got["fraction_of_floor"]["obs_mode=playmeow"] == rows["obs_mode=playmeow"] / rows[speed.FLOOR]
    printed = capsys.readouterr().out
    assert "obs_mode=playmeow" in printed
    if speed._mpe_simple_tag() is None:  # the compare extra is not installed
        assert "mpe2 is not installed" in printed and "times_mpe2" not in got
        return
    mpe = got["mpe2"]["steps_per_second"]
    assert got["mpe2"]["env"] in ("mpe2.simple_tag_v4", "mpe2.simple_tag_v3") and mpe > 0
    times = got["times_mpe2"][speed.DEFAULT]
    assert times == rows[speed.DEFAULT] / mpe and got["target"]["met"] == (times >= 7.0)
    assert f"{times:.1f}x, {'met' if times >= 7 else 'NOT met'}" in printed


def test_speed_refuses_to_write_into_the_reference_results_unasked(capsys):
    import pytest
    with pytest.raises(SystemExit):
        speed.main(["--steps", "10", "--repeats", "1", "--json", str(speed.REFERENCE_JSON)])
    assert "--reference" in capsys.readouterr().err


def test_runner_speed_says_what_it_does_as_it_goes(tmp_path, capsys):
    from benchmarks import runner_speed
    out = tmp_path / "runner.json"
    assert runner_speed.main(["--steps", "300", "--repeats", "1", "--json", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith("4 measurements of 300 env steps each")
    assert sum(line.startswith("  round 1/1:") for line in printed) == 4
    got = json.loads(out.read_text())
    assert_measured_on(got, ["--json", str(out)])
    assert len(got["steps_per_second"]) == 4 and all(v > 0 for _, v in got["steps_per_second"])


def test_batch_speed_and_parity_benchmarks_write_their_figures(tmp_path, capsys):
    from benchmarks import batch_speed, parity
    out = tmp_path / "batch.json"
    batch_speed.main(["--tasks", "cat_and_mouse-v0", "--num-envs", "8", "256", "--steps", "2048",
                      "--single-steps", "200", "--repeats", "1", "--json", str(out)])
    assert_measured_on(json.loads(out.read_text()), ["--repeats", "1", "--json", str(out)])
    got = json.loads(out.read_text())["tasks"]["cat_and_mouse-v0"]
    assert got["single_env"] > 0 and set(got["batched"]) == {"8", "256"}
    b = got["batched"]["256"]
    assert b["times_single"] == b["steps_per_second"] / got["single_env"]
    assert 0 < b["physics_share"] < 1 and b["physics_us"] > 0 and b["rest_us"] > 0
    assert abs(b["physics_us"] + b["rest_us"] - 1e6 / b["steps_per_second"]) < 1e-9 * b["rest_us"] + 1e-9
    assert got["target"]["budget_us"] == 10.0
    assert got["target"]["met"] == (b["steps_per_second"] >= 100_000)
    out = tmp_path / "parity.json"
    parity.main(["--tasks", "toy_vs_stalker-v0", "--episodes", "8", "--num-envs", "2", "--json", str(out)])
    got = json.loads(out.read_text())
    entry = got["tasks"]["toy_vs_stalker-v0"]
    assert entry["single_episodes"] == entry["batched_episodes"] == 8
    for key in parity.FIGURES:
        (m1, c1), (m2, c2) = entry[key]["single"], entry[key]["batched"]
        assert entry[key]["intervals_overlap"] == (abs(m1 - m2) <= c1 + c2)
    assert got["command"].startswith("python -m benchmarks.parity --tasks toy_vs_stalker-v0")
    printed = capsys.readouterr().out
    assert "target at N = 256" in printed and "duration_s" in printed


@pytest.mark.slow  # ~45 s: it trains PPO three ways
def test_train_speed_writes_every_row_and_the_default_configs_ceiling(tmp_path, capsys):
    from benchmarks import train_speed
    out = tmp_path / "train.json"
    train_speed.main(["--frames", "16384", "--wrapper-frames", "256", "--wrapper-envs", "2",
                      "--sb3-frames", "1024", "--sb3-envs", "1", "--json", str(out)])
    got = json.loads(out.read_text())
    assert_measured_on(got, ["--json", str(out)])
    rows = got["frames_per_second"]
    assert {"ppo_batched", "ppo_batched_fast", "ppo_pettingzoo_wrapper"} <= set(rows)
    assert all(v > 0 for v in rows.values())
    c = got["default_config_ceiling"]
    assert c["ceiling"] == 1.0 / (1.0 / c["optimisation_alone"] + 1.0 / c["env_alone"])
    assert c["ppo_batched_of_ceiling"] == rows["ppo_batched"] / c["ceiling"]
    assert got["target"]["met"] == (rows["ppo_batched"] >= train_speed.TARGET)
    assert got["target"]["within_default_ceiling"] == (c["ceiling"] >= train_speed.TARGET)
    assert got["default_config"] == {"epochs": 10, "minibatch_size": 1024, "lr": 3e-4, "threads": 2}
    printed = capsys.readouterr().out
    assert "ceiling: the two in sequence" in printed and "target: batched PPO >= 10,000" in printed


def test_train_speed_refuses_a_thread_count_below_one(capsys):
    from benchmarks import train_speed
    with pytest.raises(SystemExit) as e:
        train_speed.main(["--threads", "0"])
    assert e.value.code == 2 and "--threads 0: must be at least 1" in capsys.readouterr().err


def test_optimisation_floor_counts_the_configs_gradient_steps():
    # the floor's work grows with the epochs: 4 passes cost less time per frame than 10
    from benchmarks import train_speed
    from catmouse.tasks import get_task
    task = get_task("playmeow_dot-v1")
    # the best of 3 batches each: the default tests run in two processes, and one slow batch of the
    # other's must not decide the comparison
    small = dict(num_envs=8, rollout_len=32, minibatch_size=64, hidden=(16, 16), repeats=3)
    fast = train_speed.optimisation_frames_per_second(task, epochs=1, **small)
    slow = train_speed.optimisation_frames_per_second(task, epochs=20, **small)
    assert fast > 3 * slow > 0


PEERS_ARGV = ["--peers", "--num-envs", "8", "--steps", "64", "--repeats", "2"]


def test_batch_speed_peers_without_vmas_names_the_compare_extra(monkeypatch, capsys):
    from benchmarks import batch_speed
    monkeypatch.setitem(sys.modules, "vmas", None)  # import vmas raises ImportError
    with pytest.raises(SystemExit) as e:
        batch_speed.main(PEERS_ARGV)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--peers: VMAS is not installed" in err and install_hint("compare") in err


def test_batch_speed_peers_writes_vmas_beside_catmouse_and_the_ratios(tmp_path, monkeypatch, capsys):
    pytest.importorskip("vmas")
    from benchmarks import batch_speed
    monkeypatch.setitem(sys.modules, "jaxmarl", None)
    out = tmp_path / "peers.json"
    batch_speed.main(PEERS_ARGV + ["--json", str(out)])
    got = json.loads(out.read_text())
    assert_measured_on(got, PEERS_ARGV + ["--json", str(out)])
    peers = got["peers"]
    names = {"catmouse playmeow_dot-v1", "catmouse cat_and_mouse-v0", batch_speed.VMAS}
    assert set(peers["rounds_steps_per_second"]) == names == set(peers["steps_per_second"])
    vmas = peers["rounds_steps_per_second"][batch_speed.VMAS]["8"]
    for task in batch_speed.PEER_TASKS:
        rounds = peers["rounds_steps_per_second"][f"catmouse {task}"]["8"]
        assert len(rounds) == 2 and all(v > 0 for v in rounds + vmas)
        assert peers["steps_per_second"][f"catmouse {task}"]["8"] == (rounds[0] + rounds[1]) / 2
        ratio = peers["times"]["8"][f"{task} / {batch_speed.VMAS}"]
        assert ratio == (rounds[0] / vmas[0] + rounds[1] / vmas[1]) / 2
    assert "target" not in peers  # no N = 1024 in this run
    printed = capsys.readouterr().out
    assert "JaxMARL is not installed" in printed and "round 2/2: VMAS simple_tag 1v1, N = 8" in printed
