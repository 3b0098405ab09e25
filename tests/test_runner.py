"""The benchmark runner end to end: every algorithm on a tiny budget in a subprocess writes every
file; resume equals an uninterrupted run; Ctrl-C; bad input is refused without touching files."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from benchmarks import run as runner
from benchmarks.experiment import RunSpec, run_one
from benchmarks.metrics import EVAL_METRICS

ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def cli(*args, timeout=120, **kw):
    return subprocess.run([sys.executable, "-m", "benchmarks.run", *args], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout, **kw)


def check_run_folder(run_dir: Path, learners, agents=("cat_0", "mouse_0"), tables=True):
    cfg = json.loads((run_dir / "config.json").read_text())
    assert cfg["provenance"]["command"][:3] == ["python", "-m", "benchmarks.run"]
    assert "numpy" in cfg["provenance"]["packages"] and "git_commit" in cfg["provenance"]
    assert cfg["run"]["task"]["env_config"]["max_cycles"] == 1000  # the full env config
    rows = list(csv.DictReader((run_dir / "episodes.csv").open()))
    assert rows and [int(r["episode"]) for r in rows] == list(range(len(rows)))
    for a in agents:
        assert f"return_{a}" in rows[0]
    for k in ("steps", "length", "duration_s", "end_reason", "bumps", "prohibited", "engaged_fraction"):
        assert k in rows[0]
    ev = json.loads((run_dir / "eval.json").read_text())
    for k in EVAL_METRICS + tuple(f"return_{a}" for a in agents):
        m = ev["metrics"][k]
        assert set(m) == {"mean", "ci95", "n"}, k
    assert all(s >= 2_000_000_000 for s in ev["env_seeds"])  # held out
    assert len(ev["learning_curve"]["duration_s"]) == 20
    assert (run_dir / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert list((run_dir / "checkpoints").glob("step_*.npz"))
    if tables:
        with np.load(run_dir / "tables.npz") as z:
            assert sorted(json.loads(str(z["meta"]))["agents"]) == sorted(learners)
            for a in learners:
                assert z[a].shape == (7200, 9)
    return cfg, rows, ev


@pytest.mark.parametrize("algo", ["qlearning", "mc_control"])
def test_tabular_end_to_end_in_a_subprocess(tmp_path, algo):
    r = cli("--algo", algo, "--task", "cat_and_mouse-v0", "--steps", "1500", "--eval-episodes", "2",
            "--out", str(tmp_path), "--quiet")
    assert r.returncode == 0, r.stderr
    assert "steps/s" in r.stdout
    run_dir = tmp_path / "cat_and_mouse-v0" / algo / "seed_0"
    _, _, ev = check_run_folder(run_dir, ["cat_0", "mouse_0"])
    # the saved tables evaluate again to the same episodes
    from benchmarks.evaluate import main as evaluate_main
    evaluate_main([str(run_dir), "--out", str(tmp_path / "again.json")])
    assert json.loads((tmp_path / "again.json").read_text())["per_episode"] == ev["per_episode"]


def test_scripted_and_toy_learning_in_parallel_workers(tmp_path):
    """Two runs in --workers 2: the scripted random-walk toy and Q-learning of the toy alone,
    both against the stalking cat."""
    r = cli("--algo", "qlearning", "scripted", "--task", "toy_vs_stalker-v0", "--steps", "600",
            "--eval-episodes", "2", "--out", str(tmp_path), "--workers", "2", "--quiet")
    assert r.returncode == 0, r.stderr
    base = tmp_path / "toy_vs_stalker-v0"
    check_run_folder(base / "qlearning" / "seed_0", ["mouse_0"])
    check_run_folder(base / "scripted_random_walk" / "seed_0", [], tables=False)
    assert json.loads((base / "scripted_random_walk" / "seed_0" / "scripted.json")
                      .read_text())["toy"] == "random_walk"


class StopAfter:
    """A Ctrl-C that arrives after `n` episodes (the runner polls it once per episode)."""

    def __init__(self, n):
        self.n = n

    def is_set(self):
        self.n -= 1
        return self.n < 0


def files_of(run_dir):
    with np.load(run_dir / "tables.npz") as z:
        tables = {k: z[k].copy() for k in z.files}
    ev = json.loads((run_dir / "eval.json").read_text())
    return (run_dir / "episodes.csv").read_text(), tables, ev


@pytest.mark.parametrize("algo", ["qlearning", "mc_control"])
def test_resume_equals_uninterrupted(tmp_path, algo):
    kw = dict(task="cat_and_mouse-v0", algo=algo, seed=3, steps=3000, eval_episodes=2, checkpoint_every=700,
              quiet=True)
    full = run_one(RunSpec(out=str(tmp_path / "a"), **kw))
    assert full["status"] == "done"
    part = run_one(RunSpec(out=str(tmp_path / "b"), **kw), stop=StopAfter(60))
    assert part["status"] == "interrupted" and part["steps"] < 3000
    run_b = tmp_path / "b" / "cat_and_mouse-v0" / algo / "seed_3"
    assert not (run_b / "eval.json").exists()
    # a crash after the checkpoint: episodes.csv ahead of it must be cut back on resume
    (run_b / "episodes.csv").write_text((run_b / "episodes.csv").read_text()
                                        + "999,1,1,0.1,0,0,caught,0,0,0,0,0\n")
    again = run_one(RunSpec(out=str(tmp_path / "b"), resume=True, **kw))
    assert again["status"] == "done"
    a = files_of(tmp_path / "a" / "cat_and_mouse-v0" / algo / "seed_3")
    b = files_of(run_b)
    assert a[0] == b[0]
    assert a[1].keys() == b[1].keys()
    for k in a[1]:
        np.testing.assert_array_equal(a[1][k], b[1][k])
    assert a[2] == b[2]
    cfg = json.loads((run_b / "config.json").read_text())
    assert len(cfg["resumed"]) == 1


def test_end_steps_logs_every_episode_the_ledger_finished_since_the_last_call(tmp_path):
    """Session.end_steps reads the stepper's ledger: called once after two episodes and part of a
    third, it logs both episodes (each row with the steps counted at the call) and counts every
    env step; a batched learner's session has no ledger before make_env."""
    from benchmarks.experiment.run import Run
    from benchmarks.experiment.spec import prepare
    spec = RunSpec(task="cat_and_mouse-v0", algo="qlearning", seed=0, steps=100_000, checkpoint_every=10**6,
                   eval_every=0, out=str(tmp_path), quiet=True)
    run = Run(prepare(spec))
    run.build()
    session = run.restore()
    rng = np.random.default_rng(0)
    lengths = []
    for k in range(3):
        session.stepper.reset(seed=session.env_seed(k))
        for _ in range(10_000 if k < 2 else 5):
            session.stepper.step({a: int(rng.integers(9)) for a in session.env.agents})
            if not session.env.agents:
                lengths.append(session.stepper.episode["length"])
                break
    assert len(lengths) == 2
    session.end_steps((0.25,))
    total = sum(lengths) + 5
    assert (session.steps, session.episodes) == (total, 2)
    assert [(r["episode"], r["steps"], r["length"], r["epsilon"]) for r in run.rows] == [
        (0, total, lengths[0], 0.25), (1, total, lengths[1], 0.25)]
    session.end_steps((0.5,))  # nothing new: no row, no steps
    assert (session.steps, len(run.rows)) == (total, 2)

    batched = Run(prepare(RunSpec(task="playmeow_dot-v1", algo="ppo", seed=0, steps=4096, out=str(tmp_path),
                                  quiet=True)))
    batched.build()
    with pytest.raises(RuntimeError, match="make_env"):
        batched.restore().end_steps()


def damage_checkpoint(path: Path, how: str) -> str:
    """Damage checkpoint `path` in place; returns what the warning names."""
    if how == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
        return "BadZipFile"
    if how == "empty":
        path.write_bytes(b"")
        return "EOFError"
    with np.load(path) as z:  # wrong content: a whole npz whose Q table has another shape
        arrays = {k: z[k] for k in z.files}
    arrays["state__q_cat_0"] = np.zeros((3, 9))
    np.savez(path, **arrays)
    return "has shape (3, 9)"


@pytest.mark.parametrize("how", ["truncated", "empty", "wrong_shape"])
def test_resume_falls_back_from_a_damaged_latest_checkpoint(tmp_path, how):
    from benchmarks.experiment import DamagedCheckpointWarning
    kw = dict(task="cat_and_mouse-v0", algo="qlearning", seed=3, steps=3000, eval_episodes=2,
              checkpoint_every=700, quiet=True)
    assert run_one(RunSpec(out=str(tmp_path / "a"), **kw))["status"] == "done"
    assert run_one(RunSpec(out=str(tmp_path / "b"), **kw), stop=StopAfter(60))["status"] == "interrupted"
    run_b = tmp_path / "b" / "cat_and_mouse-v0" / "qlearning" / "seed_3"
    previous, latest = sorted((run_b / "checkpoints").glob("step_*.npz"))
    what = damage_checkpoint(latest, how)
    with pytest.warns(DamagedCheckpointWarning) as caught:
        again = run_one(RunSpec(out=str(tmp_path / "b"), resume=True, **kw))
    assert again["status"] == "done"
    (message,) = [str(w.message) for w in caught if w.category is DamagedCheckpointWarning]
    assert str(latest) in message and what in message and message.endswith(f"from {previous.name}")
    a, b = files_of(tmp_path / "a" / "cat_and_mouse-v0" / "qlearning" / "seed_3"), files_of(run_b)
    assert a[0] == b[0]
    assert a[1].keys() == b[1].keys()
    for k in a[1]:
        np.testing.assert_array_equal(a[1][k], b[1][k])
    assert a[2] == b[2]
    (resumed,) = json.loads((run_b / "config.json").read_text())["resumed"]
    assert (resumed["from"] == previous.name and len(resumed["skipped"]) == 1
            and str(latest) in resumed["skipped"][0])


def test_resume_with_every_checkpoint_damaged_is_an_error_naming_them(tmp_path, capsys):
    base = ["--algo", "qlearning", "--steps", "300", "--eval-episodes", "1", "--out", str(tmp_path),
            "--quiet", "--checkpoint-every", "100"]
    run_dir = tmp_path / "cat_and_mouse-v0" / "qlearning" / "seed_0"
    assert runner.main(base) == 0
    (run_dir / "eval.json").unlink()
    found = sorted((run_dir / "checkpoints").glob("step_*.npz"))
    assert len(found) == 2
    damage_checkpoint(found[0], "empty")
    damage_checkpoint(found[1], "truncated")
    before = snapshot(tmp_path)
    assert runner.main(["--resume", *base]) == 2
    err = capsys.readouterr().err
    assert f"--resume: no valid checkpoint in {run_dir / 'checkpoints'}; tried {found[1]}: BadZipFile" in err
    assert f"; {found[0]}: EOFError" in err
    assert snapshot(tmp_path) == before


def test_ctrl_c_writes_what_is_done_and_resume_finishes(tmp_path):
    args = ["--algo", "qlearning", "--steps", "15000", "--eval-episodes", "2", "--out",
            str(tmp_path), "--quiet"]
    run_dir = tmp_path / "cat_and_mouse-v0" / "qlearning" / "seed_0"
    p = subprocess.Popen([sys.executable, "-m", "benchmarks.run", *args], cwd=ROOT, env=ENV,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while not list((run_dir / "checkpoints").glob("step_*.npz")) and time.time() - t0 < 60:
        time.sleep(0.05)
    time.sleep(0.3)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == runner.EXIT_INTERRUPTED, (out, err)
    assert "--resume" in out
    rows = (run_dir / "episodes.csv").read_text().splitlines()
    assert len(rows) > 1 and not (run_dir / "eval.json").exists()
    r = cli(*args, "--resume")
    assert r.returncode == 0, r.stderr
    check_run_folder(run_dir, ["cat_0", "mouse_0"])


# --------------------------------------------------------------------------- bad input
def test_unknown_algorithm_and_task_exit_non_zero(tmp_path):
    r = cli("--algo", "nope", "--out", str(tmp_path))
    assert r.returncode == 2 and "invalid choice" in r.stderr and "qlearning" in r.stderr
    r = cli("--algo", "qlearning", "--task", "nope-v0", "--out", str(tmp_path))
    assert r.returncode == 2 and "cat_and_mouse-v0" in r.stderr
    assert not any(tmp_path.iterdir())


def test_help_lists_algorithms_and_tasks():
    r = cli("--help")
    assert r.returncode == 0
    for name in ("qlearning", "mc_control", "scripted", "cat_and_mouse-v0",
                 "toy_vs_stalker-v0", "playmeow_dot-v1"):
        assert name in r.stdout


def snapshot(root: Path) -> dict:
    return {p: p.read_bytes() for p in root.rglob("*") if p.is_file()}


def test_bad_input_refused_and_nothing_overwritten(tmp_path, capsys):
    out = str(tmp_path)
    base = ["--algo", "qlearning", "--steps", "300", "--eval-episodes", "1", "--out", out, "--quiet"]
    assert runner.main(["--resume", *base]) == 2
    assert "no run to resume" in capsys.readouterr().err
    assert runner.main(base) == 0
    before = snapshot(tmp_path)
    capsys.readouterr()
    # the same finished run again, another config in the same folder, bad --set values
    assert runner.main(base) == 2
    assert "already holds this finished run" in capsys.readouterr().err
    assert runner.main([*base, "--set", "alpha=0.5"]) == 2
    err = capsys.readouterr().err
    assert "another config" in err and "alpha" in err
    assert runner.main([*base[:3], "600", *base[4:]]) == 2
    assert "steps" in capsys.readouterr().err
    assert runner.main([*base, "--set", "alpha=2"]) == 2
    assert "alpha" in capsys.readouterr().err
    assert runner.main([*base, "--set", "nope=1"]) == 2
    assert "no argument 'nope'" in capsys.readouterr().err
    assert runner.main(["--algo", "scripted", "--task", "cat_and_mouse-v0", "--out", out]) == 2
    assert "scripted" in capsys.readouterr().err
    assert snapshot(tmp_path) == before
    # --resume of a finished run skips it
    assert runner.main(["--resume", *base]) == 0
    assert snapshot(tmp_path) == before


def test_out_that_is_a_file_or_the_reference_results_is_refused(tmp_path, capsys):
    base = ["--algo", "qlearning", "--steps", "300", "--eval-episodes", "1", "--quiet"]
    f = tmp_path / "a_file"
    f.write_text("x")
    assert runner.main([*base, "--out", str(f)]) == 2
    assert f"--out {f}: is a file, not a folder" in capsys.readouterr().err
    assert runner.main([*base, "--out", str(f / "below")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    results = ROOT / "results"
    before = snapshot(results)
    assert runner.main([*base, "--out", str(results)]) == 2
    err = capsys.readouterr().err
    assert "committed reference results" in err and "--reference" in err
    assert snapshot(results) == before
    assert runner.parser().parse_args(["--algo", "qlearning"]).out == "runs"  # the scratch default


def test_committed_runs_of_env_v0_still_match_their_tasks(capsys):
    """Recorded with env v0's head keep-out (0.05 m, a dot-only field), a toy-mouse run is still its
    task's run: --resume skips it, and nothing is written."""
    results = ROOT / "results"
    before = snapshot(results / "toy_vs_stalker-v0" / "qlearning")
    args = ["--algo", "qlearning", "--task", "toy_vs_stalker-v0", "--seeds", "0", "--out", str(results),
            "--reference", "--resume", "--quiet"]
    assert runner.main(args) == 0
    assert "complete (skipped)" in capsys.readouterr().out
    assert snapshot(results / "toy_vs_stalker-v0" / "qlearning") == before
    cfg = json.loads((results / "toy_vs_stalker-v0" / "qlearning" / "seed_0" / "config.json").read_text())
    assert cfg["run"]["task"]["env_config"]["head_keep_out"] == 0.05  # what it was recorded with


def test_resume_without_checkpoint_is_an_error(tmp_path, capsys):
    base = ["--algo", "qlearning", "--steps", "300", "--eval-episodes", "1", "--out",
            str(tmp_path), "--quiet"]
    run_dir = tmp_path / "cat_and_mouse-v0" / "qlearning" / "seed_0"
    assert runner.main(base) == 0
    (run_dir / "eval.json").unlink()
    for p in (run_dir / "checkpoints").glob("*.npz"):
        p.unlink()
    before = snapshot(tmp_path)
    assert runner.main(base) == 2
    assert "unfinished run" in capsys.readouterr().err
    assert runner.main(["--resume", *base]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    assert snapshot(tmp_path) == before


@pytest.mark.slow  # ray.init and its workers take most of a minute
def test_ray_local_writes_the_same_layout(tmp_path):
    pytest.importorskip("ray")
    r = cli("--algo", "qlearning", "--steps", "400", "--eval-episodes", "1", "--seeds", "0", "1", "--out",
            str(tmp_path), "--ray", "local", timeout=300)
    assert r.returncode == 0, r.stderr
    for s in (0, 1):
        check_run_folder(tmp_path / "cat_and_mouse-v0" / "qlearning" / f"seed_{s}", ["cat_0", "mouse_0"])
    local = tmp_path / "local"
    run_one(RunSpec(task="cat_and_mouse-v0", algo="qlearning", seed=1, steps=400, eval_episodes=1, quiet=True,
                    out=str(local)))
    ray_run = files_of(tmp_path / "cat_and_mouse-v0" / "qlearning" / "seed_1")
    loc_run = files_of(local / "cat_and_mouse-v0" / "qlearning" / "seed_1")
    assert ray_run[0] == loc_run[0] and ray_run[2] == loc_run[2]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 10_000), st.floats(-1e6, 1e6), st.floats(0, 1),
                          st.sampled_from(["caught", "bump", "time_limit"])), min_size=1, max_size=20))
def test_rows_in_memory_are_the_rows_episodes_csv_gives_back(episodes):
    """The runner keeps rows as dicts and formats them only at the CSV edge; their floats are
    rounded to the CSV's decimals, so a resumed run's rows (read back) equal an uninterrupted one's."""
    from benchmarks.experiment import csv_columns, csv_row, format_rows, parse_rows
    cols = csv_columns(["cat_0", "mouse_0"], ("epsilon",))
    rows = [csv_row(cols, {"episode": i, "steps": 10 * i, "length": n, "duration_s": n * 0.1,
                           "return_cat_0": r, "return_mouse_0": -r / 3, "end_reason": e, "bumps": 1,
                           "prohibited": 0, "catches": 2, "engaged_fraction": f, "epsilon": f / 2})
            for i, (n, r, f, e) in enumerate(episodes)]
    text = format_rows(cols, rows)
    assert text.splitlines()[0].split(",") == list(cols)
    assert parse_rows(cols, text, "episodes.csv", len(rows)) == rows


def test_repeated_set_options_add_up_instead_of_replacing_each_other():
    args = runner.parser().parse_args(["--algo", "bc", "--set", "demos=runs/d",
                                       "threads=1", "--set", "lr=0.01"])
    assert args.overrides == ["demos=runs/d", "threads=1", "lr=0.01"]
    assert runner.parser().parse_args(["--algo", "bc"]).overrides == []  # the default list is not shared


def test_evaluate_on_another_task_with_the_same_spaces_and_refuses_other_spaces(tmp_path, capsys):
    from benchmarks.evaluate import main as evaluate_main
    ppo = ROOT / "results" / "playmeow_dot-v1" / "ppo" / "seed_0"
    out = tmp_path / "vs_playmeow_cat.json"
    assert evaluate_main([str(ppo), "--task", "dot_vs_playmeow_cat-v0", "--episodes", "2",
                          "--out", str(out)]) == 0
    ev = json.loads(out.read_text())
    assert len(ev["per_episode"]) == 2 and ev["metrics"]["duration_s"]["n"] == 2
    still = ROOT / "results" / "toy_vs_stalker-v0" / "scripted_still" / "seed_0"
    assert evaluate_main([str(still), "--task", "playmeow_dot-v1", "--episodes", "2"]) == 2
    assert "--task playmeow_dot-v1: mouse_0's observation space" in capsys.readouterr().err


# --------------------------------------------------------------------------- help
def _table(text: str) -> dict:
    """The default-budget table of ``--help``: task -> algorithm -> cell."""
    lines = text.splitlines()
    head = next(i for i, line in enumerate(lines) if line.split()[:1] == ["task"])
    algos = lines[head].split()[1:]
    out = {}
    for line in lines[head + 1:]:
        cells = line.split()
        if len(cells) != len(algos) + 1:
            break
        out[cells[0]] = dict(zip(algos, cells[1:]))
    return out


def test_help_shows_the_default_budget_the_runner_uses_for_every_task_and_algorithm(tmp_path):
    from benchmarks.experiment import prepare
    from benchmarks.registry import ALGORITHMS, get_algorithm
    from benchmarks.tasks import TASKS, get_task
    r = cli("--help")
    assert r.returncode == 0, r.stderr
    table = _table(r.stdout)
    assert list(table) == list(TASKS) and list(table["cat_and_mouse-v0"]) == list(ALGORITHMS)
    for task in ("playmeow_dot-v1", "cat_and_mouse-v0"):  # PPO's own budgets, not the task's
        steps = prepare(RunSpec(task=task, algo="ppo", seed=0, out=str(tmp_path))).steps
        assert steps != get_task(task).steps
        assert table[task]["ppo"] == runner._compact(steps)
    assert table["playmeow_dot-v1"]["ppo"] == "2M" and table["cat_and_mouse-v0"]["ppo"] == "1M"
    for task, row in table.items():
        for algo, cell in row.items():
            cls = get_algorithm(algo)
            try:
                cls.check_task(get_task(task))
            except ValueError:
                assert cell == "-", (task, algo)
                continue
            assert cell == runner._compact(cls.default_steps(get_task(task))), (task, algo)
    assert not any(tmp_path.iterdir())
    text = " ".join(r.stdout.split())
    assert ("ppo, ippo, mappo, ppo_memory, bc_ppo to whole batches of 256 worlds x 32 steps = 8,192 env steps"
            in text)
    assert "dqn to whole batches of 64 worlds x 16 steps = 1,024 env steps" in text
    assert "qlearning, mc_control, bc, scripted to whole episodes" in text
    assert "--algo NAME --help" in text


def _algo_help(capsys, *argv) -> str:
    with pytest.raises(SystemExit) as e:
        runner.main(list(argv))
    assert e.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("algo", ["qlearning", "mc_control", "ppo", "ippo", "mappo", "dqn", "bc",
                                  "bc_ppo", "scripted"])
def test_algo_help_lists_every_set_argument_with_its_type_default_and_docstring(capsys, algo):
    import dataclasses
    from benchmarks.registry import field_docs, get_algorithm
    cls = get_algorithm(algo)
    text = _algo_help(capsys, "--algo", algo, "--help")
    lines = text.splitlines()
    assert f"--set arguments of {algo}" in text and "rounds up to whole" in text
    docs = field_docs(cls.Config)
    base = cls.Config()
    for f in dataclasses.fields(cls.Config):
        line = f"    {f.name}: {f.type} = {json.dumps(getattr(base, f.name), ensure_ascii=False)}"
        assert line in lines, line
        i = lines.index(line) + 1
        doc = []
        while i < len(lines) and lines[i].startswith(" " * 8):
            doc.append(lines[i].strip())
            i += 1
        assert " ".join(doc) == (docs.get(f.name) or "(undocumented)")


def test_ppo_help_shows_epochs_its_default_and_docstring_in_either_order(capsys):
    from agents.ppo import PPOConfig
    for argv in (["--algo", "ppo", "--help"], ["--help", "--algo", "ppo"], ["-h", "--algo", "ppo", "dqn"]):
        lines = _algo_help(capsys, *argv).splitlines()
        i = lines.index(f"    epochs: int = {PPOConfig().epochs}")
        assert lines[i + 1].strip().startswith("Passes over each batch")
        assert ("    cat_and_mouse-v0            1,000,000" in lines
                and "    playmeow_dot-v1             2,000,000" in lines)
    assert "    learning_starts: int = 5000" in lines  # dqn's too


def test_field_docs_reads_the_string_under_each_field_and_a_subclass_wins():
    import dataclasses
    from benchmarks.registry import arguments, field_docs

    @dataclasses.dataclass
    class Base:
        """Not a field's."""

        a: int = 1
        """A's doc,
        on two lines."""
        b: str = "x"  # a comment
        c: tuple = (1, 2)

        def method(self):
            """Not c's."""

    @dataclasses.dataclass
    class Child(Base):
        b: str = "y"
        '''B, in the child.'''
        d: dict = dataclasses.field(default_factory=dict)
        """D."""

    assert field_docs(Child) == {"a": "A's doc, on two lines.", "b": "B, in the child.", "d": "D."}
    assert [(x.name, x.type, x.default_text, x.doc) for x in arguments(Child)] == [
        ("a", "int", "1", "A's doc, on two lines."), ("b", "str", '"y"', "B, in the child."),
        ("c", "tuple", "[1, 2]", ""), ("d", "dict", "{}", "D.")]


def test_every_set_argument_has_a_docstring():
    import dataclasses
    from benchmarks.registry import ALGORITHMS, field_docs, get_algorithm
    missing = {}
    for algo in ALGORITHMS:
        cfg = get_algorithm(algo).Config
        missing[algo] = [f.name for f in dataclasses.fields(cfg) if f.name not in field_docs(cfg)]
    assert {a: m for a, m in missing.items() if m} == {}


def test_an_unknown_set_key_names_it_and_lists_the_valid_ones(tmp_path, capsys):
    from agents.ppo import PPOConfig
    assert runner.main(["--algo", "ppo", "--task", "cat_and_mouse-v0", "--out", str(tmp_path), "--quiet",
                        "--set", "epoch=3"]) == 2
    err = capsys.readouterr().err
    assert "ppo has no argument 'epoch'" in err and "--algo ppo --help" in err
    assert all(f in err for f in PPOConfig.__dataclass_fields__)
    assert not any(tmp_path.iterdir())
