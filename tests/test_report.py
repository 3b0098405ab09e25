"""benchmarks.report aggregates a fixture of two seeds correctly (mean and 95 % t interval over seeds)."""

import json
import math

import pytest

from benchmarks import report


def metric(m):
    return {"mean": m, "ci95": [m - 1, m + 1], "n": 10}


def write_run(root, task, algo, seed, duration, ret, latency=None, name=None):
    """A run folder ``root/task/<name or algo>/seed_<seed>`` as the runner writes it."""
    d = root / task / (name or algo) / f"seed_{seed}"
    d.mkdir(parents=True)
    cfg = {"run": {"task": {"name": task, "learners": ["mouse_0"]}, "seed": seed},
           "task_description": "a fixture task",
           "provenance": {"command": ["python", "-m", "benchmarks.run", "--algo", algo, "--seeds", "0", "1"],
                          "git_commit": "abc123", "git_dirty": False}, "resumed": []}
    (d / "config.json").write_text(json.dumps(cfg))
    metrics = {k: metric(0.5) for k, _, _ in report.COLUMNS}
    metrics["duration_s"] = metric(duration)
    metrics["return_mouse_0"] = metric(ret)
    metrics["response_latency_s"] = {"mean": latency, "ci95": [None, None], "n": 0 if latency is None else 3}
    metrics["end_reasons"] = {"caught": 3, "abandoned": 1}
    ev = {"algo": algo, "metrics": metrics, "train_steps": 1000,
          "learning_curve": {"step_bin_edges": [0, 500, 1000], "duration_s": [duration / 2, duration],
                             "return_mouse_0": [0, ret]}}
    (d / "eval.json").write_text(json.dumps(ev))


def test_two_seeds_aggregate(tmp_path):
    write_run(tmp_path, "toy_vs_stalker-v0", "qlearning", 0, 10.0, 100.0, latency=0.4)
    write_run(tmp_path, "toy_vs_stalker-v0", "qlearning", 1, 14.0, 300.0, latency=None)
    write_run(tmp_path, "toy_vs_stalker-v0", "scripted_random_walk", 0, 6.0, -5.0)
    (tmp_path / "toy_vs_stalker-v0" / "scripted_random_walk" / "seed_1").mkdir()
    (tmp_path / "toy_vs_stalker-v0" / "scripted_random_walk" / "seed_1" / "config.json").write_text(
        (tmp_path / "toy_vs_stalker-v0" / "scripted_random_walk" / "seed_0" / "config.json").read_text())
    data = report.collect(tmp_path)
    g = data["toy_vs_stalker-v0"]["qlearning"]
    d = report.aggregate(g, "duration_s")
    # two seeds: mean 12, sd = 2*sqrt(2), t(0.975, 1) = 12.706:
    # half-width 12.706 * 2*sqrt(2) / sqrt(2) = 25.41
    assert d["mean"] == pytest.approx(12.0)
    assert d["n"] == 2
    assert (d["ci95"][1] - d["ci95"][0]) / 2 == pytest.approx(12.7062 * 2.0, rel=1e-4)
    lat = report.aggregate(g, "response_latency_s")
    assert lat["n"] == 1 and lat["mean"] == pytest.approx(0.4)  # a run without latency events is left out
    assert report.main(["--results", str(tmp_path)]) == 0
    text = (tmp_path / "README.md").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| qlearning"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "2" and cells[2] == "1,000"
    assert cells[3] == "12.0 ± 25.4"
    assert cells[-2] == "200.0 ± 1270.6"
    assert cells[-1] == "caught 75 %, abandoned 25 %"
    assert "| scripted_random_walk | 1 |" in text and "6.0 |" in text  # one seed: no interval
    assert "unfinished seeds [1]" in text
    assert "python -m benchmarks.run --algo qlearning --seeds 0 1" in text
    assert (tmp_path / "toy_vs_stalker-v0" / "comparison.png").read_bytes()[:4] == b"\x89PNG"
    assert "(toy_vs_stalker-v0/comparison.png)" in text
    centres, m, lo, hi = report.curve(g)
    assert centres == [250.0, 750.0] and m == [6.0, 12.0]
    assert not math.isnan(lo[0])


def test_no_runs_is_an_error(tmp_path, capsys):
    assert report.main(["--results", str(tmp_path)]) == 2
    assert "no runs" in capsys.readouterr().err


def test_the_reference_report_is_rewritten_only_when_asked(tmp_path, capsys):
    from pathlib import Path
    results = Path(report.__file__).resolve().parents[1] / "results"
    before = (results / "README.md").read_bytes()
    assert report.main(["--results", str(results)]) == 2
    assert "--reference" in capsys.readouterr().err
    assert (results / "README.md").read_bytes() == before
    # read from results/, written elsewhere: allowed, figures beside the written README
    assert report.main(["--results", str(results), "--out", str(tmp_path / "r" / "README.md")]) == 0
    assert (tmp_path / "r" / "toy_vs_stalker-v0" / "comparison.png").exists()
    assert (results / "README.md").read_bytes() == before


def test_report_renders_the_batched_speed_training_speed_and_parity(tmp_path):
    import json as _json

    from benchmarks.report import batched_sections
    (tmp_path / "speed").mkdir()
    (tmp_path / "speed" / "batch.json").write_text(_json.dumps({
        "command": "python -m benchmarks.batch_speed", "tasks": {
            "playmeow_dot-v1": {"single_env": 3000.0,
                                "batched": {"256": {"steps_per_second": 42000.0, "times_single": 14.0,
                                                    "physics_us": 6.0, "rest_us": 17.81}},
                                "target": {"num_envs": 256, "steps_per_second": 150000, "met": False}}}}))
    (tmp_path / "speed" / "train.json").write_text(_json.dumps({"command": "python -m benchmarks.train_speed",
                                                               "task": "playmeow_dot-v1",
                                                               "frames_per_second": {"ppo_batched": 4467.0},
                                                               "default_config_ceiling": {
                                                                   "ceiling": 9000.0,
                                                                   "optimisation_alone": 12000.0,
                                                                   "env_alone": 36000.0,
                                                                   "ppo_batched_of_ceiling": 0.4963}}))
    (tmp_path / "speed" / "parity.json").write_text(_json.dumps({
        "command": "python -m benchmarks.parity", "toy": "random_walk", "episodes": 512, "tasks": {
            "toy_vs_stalker-v0": {"cat": "stalker",
                                  "duration_s": {"single": [7.5, 0.5], "batched": [7.2, 0.5],
                                                 "intervals_overlap": True}}}}))
    text = "\n".join(batched_sections(tmp_path))
    assert "| playmeow_dot-v1 | 3,000 | 256 | 42,000 | 14.0 | 6.00 + 17.81 | ≥ 150,000: not met |" in text
    assert "| ppo_batched | 4,467 |" in text
    assert ("ceiling here: 9,000 frames/s, its optimisation alone (12,000 frames/s, plain torch) and the "
            "batched env alone (36,000) in sequence; ppo_batched reaches 50% of it.") in text
    assert "| toy_vs_stalker-v0 | duration_s | 7.500 ± 0.500 | 7.200 ± 0.500 | yes |" in text
    assert batched_sections(tmp_path / "none") == []


def test_sample_efficiency_counts_the_steps_until_ppos_final_engagement(tmp_path):
    def episodes(task, algo, seed, engaged_by_bin, name=None):
        write_run(tmp_path, task, algo, seed, 50.0, 1.0, name=name)
        lines = ["episode,steps,duration_s,engaged_fraction"]
        for k, e in enumerate(engaged_by_bin):  # two episodes in each 50k-step bin, both engaged e seconds
            for j, steps in enumerate((k * 50_000 + 20_000, k * 50_000 + 50_000)):
                lines.append(f"{2 * k + j},{steps},100.0,{e / 100.0}")
        (tmp_path / task / (name or algo) / f"seed_{seed}" / "episodes.csv").write_text(
            "\n".join(lines) + "\n")

    task = "playmeow_dot-v1"
    episodes(task, "ppo", 0, [10, 40, 70, 80, 90])
    episodes(task, "ppo", 1, [10, 30, 60, 86, 90])
    episodes(task, "bc_ppo", 0, [50, 86, 88])
    episodes(task, "bc_ppo", 1, [40, 60, 70])
    groups = report.collect(tmp_path)[task]
    se = report.sample_efficiency(tmp_path, groups, task)
    import gzip
    bc_ppo1 = tmp_path / task / "bc_ppo" / "seed_1"
    (bc_ppo1 / "episodes.csv.gz").write_bytes(gzip.compress((bc_ppo1 / "episodes.csv").read_bytes()))
    (bc_ppo1 / "episodes.csv").unlink()  # a committed reference folder keeps it gzipped
    se = report.sample_efficiency(tmp_path, groups, task)
    assert se["final"] == 90.0  # the mean of ppo's last bins; 95 % of it is 85.5 s
    assert se["reach"] == {"ppo": [250_000, 200_000], "bc_ppo": [100_000, None]}
    text = "\n".join(report.sample_efficiency_lines(se, groups))
    assert "| ppo | 1,000 | 250,000, 200,000 | 225,000 (2 of 2) |" in text
    assert "| bc_ppo | 1,000 | 100,000, not reached | 100,000 (1 of 2) |" in text
    assert report.main(["--results", str(tmp_path)]) == 0
    assert (tmp_path / task / "sample_efficiency.png").read_bytes()[:4] == b"\x89PNG"
    assert "### Sample efficiency: bc_ppo against ppo" in (tmp_path / "README.md").read_text()
    # a variant of --algo bc_ppo under --name: compared too
    episodes(task, "bc_ppo", 0, [86, 90], name="scale1")
    episodes(task, "bc", 0, [88, 90], name="bc_ppo_like")  # a run whose name says bc_ppo but is not: left out
    groups = report.collect(tmp_path)[task]
    se = report.sample_efficiency(tmp_path, groups, task)
    assert se["reach"] == {"ppo": [250_000, 200_000], "bc_ppo": [100_000, None], "scale1": [50_000]}
    text = "\n".join(report.sample_efficiency_lines(se, groups))
    assert text.startswith("### Sample efficiency: bc_ppo, scale1 against ppo")
    assert "| scale1 | 1,000 | 50,000 | 50,000 (1 of 1) |" in text


def test_report_renders_the_predictor_against_its_guesses(tmp_path):
    write_run(tmp_path, "toy_vs_stalker-v0", "qlearning", 0, 10.0, 100.0)
    (tmp_path / "predictor").mkdir()
    err = {n: {"mean": m, "ci95": [m - 0.02, m + 0.02], "n": 16} for n, m in
           (("predictor", 0.3), ("constant_velocity", 0.4), ("last_position", 0.25),
            ("predictor_over_folds", 0.31))}
    (tmp_path / "predictor" / "metrics.json").write_text(json.dumps(
        {"command": ["python", "-m", "benchmarks.predict"], "sessions": 80, "holdout_sessions": ["a"] * 16,
         "horizon_s": 1.0, "best_fold": 2, "folds": [{}] * 5, "holdout_error_m": err}))
    assert report.main(["--results", str(tmp_path), "--no-plot"]) == 0
    text = (tmp_path / "README.md").read_text()
    assert "| predictor | 0.300 ± 0.020 |" in text and "| constant velocity | 0.400 ± 0.020 |" in text
    assert ("80 sessions, 16 held out" in text and "Over the 5 folds' models the predictor's "
            "error is 0.310 m" in text)


def test_table_and_claim_rows():
    assert report.table_head(["task", "N"]) == ["| task | N |", "|---|---|"]
    assert report.table_row(["a", 4, ""]) == "| a | 4 |  |"
    assert report.claim_row("A beats B (d 1)", "per seed 1, 2") == "- A beats B (d 1); per seed 1, 2."
    assert report.claim_row("A beats B (d 1)") == "- A beats B (d 1)."


def paired_entry(predictor, guess, lo, hi, p, n=8):
    return {"n": n, "predictor_m": predictor, "guess_m": guess, "diff_m": predictor - guess, "ci95": [lo, hi],
            "p": p, "method": "paired bootstrap", "verdict": "written by predict.py, not read"}


def test_report_renders_the_population_predictor_with_its_paired_differences(tmp_path):
    write_run(tmp_path, "toy_vs_stalker-v0", "qlearning", 0, 10.0, 100.0)
    (tmp_path / "predictor_v1").mkdir()
    err = {n: {"mean": m, "ci95": [m - 0.04, m + 0.04], "n": 16} for n, m in
           (("predictor", 0.3), ("constant_velocity", 0.4), ("last_position", 0.25))}
    paired = {"last_position": {"overall": paired_entry(0.3, 0.25, 0.01, 0.09, 0.01, 16),
                                "still": paired_entry(0.3, 0.1, 0.1, 0.3, 0.0),
                                "moving": paired_entry(0.3, 0.3, -0.02, 0.02, 0.9)},
              "constant_velocity": {"overall": paired_entry(0.3, 0.4, -0.15, -0.05, 0.0, 16),
                                    "still": {"n": 1, "verdict": "too few sessions"},
                                    "moving": paired_entry(0.3, 0.45, -0.2, -0.1, 0.0)}}
    (tmp_path / "predictor_v1" / "metrics.json").write_text(json.dumps(
        {"command": ["python", "-m", "benchmarks.predict", "--cats", "population"], "sessions": 64,
         "train_sessions": ["t"] * 48, "holdout_sessions": ["h"] * 16, "toys": ["circle", "still"],
         "cats": {"train": ["Ada", "Bart"], "holdout": ["Miso"]}, "horizon_s": 1.0, "best_fold": 0,
         "holdout_error_m": err, "paired": paired,
         "provenance": {"git_commit": "abc123", "git_dirty": False}}))
    assert report.main(["--results", str(tmp_path), "--no-plot"]) == 0
    text = (tmp_path / "README.md").read_text()
    assert "## Cat-motion predictor on the population's held-out cats" in text
    assert "at commit `abc123`: 64 sessions (48 to train on, 16 held out)" in text
    assert "| last position | 0.250 ± 0.040 |" in text and "held-out cats Miso." in text
    assert "| overall | 16 | +0.050 [+0.010, +0.090] | -0.100 [-0.150, -0.050] |" in text
    assert "| still | 8 | +0.200 [+0.100, +0.300] | – |" in text
    assert ("- overall: the last-position guess beats the predictor (difference 0.05 m, 95 % interval "
            "[0.01, 0.09], paired bootstrap p = 0.01).") in text
    assert "- overall: the predictor beats the constant-velocity guess (difference -0.1 m" in text
    assert "- moving: not shown: the predictor beats the last-position guess (difference 0 m" in text
    assert "still: the constant-velocity" not in text and "written by predict.py" not in text


def test_report_renders_each_suite(tmp_path):
    write_run(tmp_path, "toy_vs_stalker-v0", "qlearning", 0, 10.0, 100.0)

    def row(name, engaged, lo, hi, train, heldout):
        score = {"days": 4, "level": 0.95, "resamples": 10000}
        return {"name": name, "run": None,
                "heldout": {"days": 4, "engaged_s": engaged, "engaged_ci95": [lo, hi]},
                "train_normalised": {**score, "score": train, "lo": train - 0.1, "hi": train + 0.1},
                "heldout_normalised": {**score, "score": heldout, "lo": heldout - 0.2, "hi": heldout + 0.2}}
    for task, rows in (("mouse_days-v0", [row("oracle", 37.45, 21.0, 53.9, 1.0, 1.0),
                                          row("run_away", 18.75, 15.5, 22.0, 0.27, 0.36)]),
                       ("playmeow_days-v0", [row("still", 0.7, -0.2, 1.6, -0.27, -0.24)])):
        (tmp_path / "suite" / task).mkdir(parents=True)
        (tmp_path / "suite" / task / "suite.json").write_text(json.dumps(
            {"task": task, "command": f"python -m benchmarks.suite --task {task}", "git_commit": "def456",
             "git_dirty": task == "playmeow_days-v0", "days": {"train": 4, "heldout": 4}, "sessions": 5,
             "max_cycles": None, "floor": "random_walk", "ceiling": "oracle", "rows": rows,
             **({"summary": {"command": "python -m benchmarks.suite --summary-only",
                             "git_commit": "abc789"}} if task == "mouse_days-v0" else {})}))
    assert report.main(["--results", str(tmp_path), "--no-plot"]) == 0
    text = (tmp_path / "README.md").read_text()
    mouse = text.index("## The suite on `mouse_days-v0`")
    playmeow = text.index("## The suite on `playmeow_days-v0`")
    assert mouse < playmeow
    assert ("`python -m benchmarks.suite --task mouse_days-v0` at commit `def456` (its summaries "
            "rewritten by `python -m benchmarks.suite --summary-only` at commit `abc789`): 4 days") in text
    assert "`python -m benchmarks.suite --task playmeow_days-v0` at commit `def456` (dirty tree)" in text
    assert "| `run_away` | 0.27 [0.17, 0.37] | 18.8 [15.5, 22.0] | 0.36 [0.16, 0.56] |" in text
    assert "| `still` | -0.27 [-0.37, -0.17] | 0.7 [-0.2, 1.6] | -0.24 [-0.44, -0.04] |" in text[playmeow:]
    assert "`suite/mouse_days-v0/suite.md`" in text


def test_the_curve_line_skips_bins_in_which_no_training_episode_ended():
    nan = float("nan")
    assert report.curve_line("ppo", ([1, 2, 3, 4], [4.0, 5.0, 6.0, 7.0])) == (
        "- ppo: training episode duration 4.0 s in the first 25 % of the steps → 7.0 s in the "
        "last (mean over seeds; training episodes binned by the env step at which they ended).")
    line = report.curve_line("bc", ([1, 2, 3, 4], [nan, 5.0, 6.0, nan]))
    assert "5.0 s in the 25–50 % bin of the steps" in line and "→ 6.0 s in the 50–75 % bin" in line
    assert "nan" not in line
    assert report.curve_line("bc", ([1, 2], [nan, nan])) == ""


def test_claims_are_worded_by_the_welch_interval_over_seeds(tmp_path, monkeypatch):
    from scipy import stats as scipy_stats
    task = "toy_vs_stalker-v0"
    for seed, (a, b, c) in enumerate([(10.0, 5.0, 9.0), (12.0, 6.0, 14.0), (11.0, 5.5, 7.0)]):
        write_run(tmp_path, task, "ppo", seed, a, 1.0)
        write_run(tmp_path, task, "scripted_run_away", seed, b, 1.0)
        write_run(tmp_path, task, "mc_control", seed, c, 1.0)
    monkeypatch.setitem(report.CLAIMS, task, (
        report.Claim("ppo", "scripted_run_away", "duration_s", "PPO lasts longer than run-away"),
        report.Claim("mc_control", "scripted_run_away", "duration_s", "MC lasts longer than run-away"),
        report.Claim("ppo", "mc_control", "duration_s", "PPO's and MC's durations", "same"),
        report.Claim("ppo", "absent", "duration_s", "a folder that is not there is left out"),
    ))
    data = report.collect(tmp_path)
    lines = report.claim_lines(tmp_path, data, task)
    ref = scipy_stats.ttest_ind([10, 12, 11], [5, 6, 5.5], equal_var=False)
    lo, hi = ref.confidence_interval(0.95)
    assert lines[0] == "### Claims and their intervals"
    body = [x for x in lines if x.startswith("- ")]
    assert len(body) == 3
    assert body[0].startswith(
        f"- PPO lasts longer than run-away (difference 5.5 s, 95 % interval [{lo:.3g}, {hi:.3g}]")
    assert body[1].startswith("- not shown: MC lasts longer than run-away (difference 4.5 s")
    assert body[2].startswith("- no difference shown between PPO's and MC's durations (difference 1 s")
    assert report.main(["--results", str(tmp_path), "--no-plot"]) == 0
    assert body[0] in (tmp_path / "README.md").read_text()


def test_the_sample_efficiency_difference_has_its_interval_and_settings(tmp_path):
    def episodes(algo, seed, engaged_by_bin):
        write_run(tmp_path, "playmeow_dot-v1", algo, seed, 50.0, 1.0)
        lines = ["episode,steps,duration_s,engaged_fraction"]
        for k, e in enumerate(engaged_by_bin):  # one episode at the end of each 50k-step bin
            lines.append(f"{k},{(k + 1) * 50_000},100.0,{e / 100.0}")
        run_dir = tmp_path / "playmeow_dot-v1" / algo / f"seed_{seed}"
        (run_dir / "episodes.csv").write_text("\n".join(lines) + "\n")

    for seed, curve_ in enumerate([[10, 20, 40, 90], [10, 20, 30, 40, 90], [10, 20, 30, 90]]):
        episodes("ppo", seed, curve_)
    for seed, curve_ in enumerate([[90, 90], [10, 90, 90], [10, 20, 90]]):
        episodes("bc_ppo", seed, curve_)
    groups = report.collect(tmp_path)["playmeow_dot-v1"]
    se = report.sample_efficiency(tmp_path, groups, "playmeow_dot-v1")
    assert se["reach"] == {"ppo": [200_000, 250_000, 200_000], "bc_ppo": [50_000, 100_000, 150_000]}
    d = se["welch"]["bc_ppo"]
    assert d.diff == pytest.approx(100_000 - 650_000 / 3)
    assert [(r["level"], r["bin_steps"]) for r in se["sensitivity"]] == [(0.9, 50_000), (0.9, 100_000),
                                                                          (0.95, 50_000), (0.95, 100_000)]
    assert se["sensitivity"][2]["welch"]["bc_ppo"] == d
    text = "\n".join(report.sample_efficiency_lines(se, groups))
    assert "bc_ppo reaches it in fewer env steps than ppo (Welch over the 3 and 3 seeds that reach it)" \
        in text
    assert "| 95 % | 100,000 |" in text


def test_the_curve_comes_from_periodic_evaluation_when_every_seed_has_it(tmp_path):
    from benchmarks.experiment.curve import CURVE_FILE
    task = "toy_vs_stalker-v0"
    header = "steps,episodes,wall_s,eval_s,n,duration_s\n"
    for seed, pts in enumerate([[(100, 4.0), (200, 8.0)], [(110, 6.0), (210, 10.0)]]):
        write_run(tmp_path, task, "ppo", seed, 10.0, 1.0)
        rows = "".join(f"{s},1,1.0,0.1,10,{v}\n" for s, v in pts)
        (tmp_path / task / "ppo" / f"seed_{seed}" / CURVE_FILE).write_text(header + rows)
    dirs = [tmp_path / task / "ppo" / f"seed_{n}" for n in (0, 1)]
    steps, m, lo, hi = report.eval_curve(dirs)
    # seed 1 onto seed 0's steps: 6.0 at 100 (its first point, held), 6.0 + 0.9 * 4.0 = 9.6 at 200
    assert steps == [100.0, 200.0] and m == pytest.approx([5.0, 8.8])
    assert report.eval_curve(dirs + [tmp_path / "none"]) is None
    assert report.main(["--results", str(tmp_path)]) == 0
    text = (tmp_path / "README.md").read_text()
    assert "- ppo: held-out evaluation duration 5.0 s at 100 env steps → 8.8 s at 200" in text
