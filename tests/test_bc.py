"""Behavioural cloning (agents.bc) and BC then PPO (agents.bc_ppo): demonstrations replayed into
(observation, action) pairs, the cloning loss going down, both algorithms end to end in a subprocess."""

import csv
import json

import numpy as np
import pytest
import torch

from agents.bc import BC, BCConfig, BCPolicy, Responsibility, clone, load_demonstrations, replay_session
from agents.bc_ppo import BCPPO, BCPPOConfig, set_scale
from agents.nets import task_shapes
from catmouse.data import SessionLogWriter, read_session
from catmouse.demo import record_demonstrations
from catmouse.tasks import get_task
from tests.test_deep_runner import TINY_PPO
from tests.test_runner import check_run_folder, cli

TASK = get_task("playmeow_dot-v1")
OBS = task_shapes(TASK).obs_dim["mouse"]


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    folder = tmp_path_factory.mktemp("demos")
    record_demonstrations(folder, task=TASK.name, expert="circle", seeds=[0, 1, 2, 3, 4], max_seconds=6.0,
                          realtime=False)
    return folder


def test_a_session_replays_into_the_toys_observations_and_actions(demos):
    log = read_session(demos / "demo_seed0.csv")
    obs, acts = replay_session(TASK, log)
    assert obs.shape == (log.meta["steps"], OBS) and acts.shape == (log.meta["steps"], 2)
    m = TASK.config.substeps
    np.testing.assert_array_equal(acts[:, 0], log.column("mouse_0_ax")[1::m][:len(acts)])
    assert np.abs(acts).max() <= 1.0 and np.isfinite(obs).all()


def test_a_noisy_experts_session_replays_what_it_played_and_teaches_what_it_meant(tmp_path):
    record_demonstrations(tmp_path, task=TASK.name, expert="circle", seeds=[2], max_seconds=4.0, noise=0.3)
    log = read_session(tmp_path / "demo_seed2.csv")
    obs, acts = replay_session(TASK, log)  # the replay follows the played (noisy) actions, step by step
    m = TASK.config.substeps
    assert obs.shape == (40, OBS)
    np.testing.assert_array_equal(acts[:, 0], log.column("mouse_0_intended_ax")[1::m])
    np.testing.assert_array_equal(acts[:, 1], log.column("mouse_0_intended_ay")[1::m])
    assert np.abs(acts - np.stack([log.column("mouse_0_ax"), log.column("mouse_0_ay")], 1)[1::m]).mean() > 0.1


def test_a_session_that_does_not_replay_is_refused_naming_the_step(demos, tmp_path):
    log = read_session(demos / "demo_seed1.csv")
    cols = dict(log.columns)
    cols["mouse_0_x"] = cols["mouse_0_x"].copy()
    cols["mouse_0_x"][3 * TASK.config.substeps:] += 0.01  # from step 3 on the log is not what the env does
    with SessionLogWriter(tmp_path / "bent", log.column_names, {k: v for k, v in log.meta.items()
                                                                   if k not in ("n_rows", "complete")}) as w:
        for row in zip(*(cols[c] for c in log.column_names)):
            w.write(list(row))
    with pytest.raises(ValueError, match="bent.csv: the replay leaves the recorded path at step 3"):
        replay_session(TASK, read_session(tmp_path / "bent"))


def test_a_session_whose_toy_is_clamped_back_from_a_wall_replays(tmp_path):
    # mouse_days-v0's run_away toy, session 0, sinks into the bottom wall at step 66 and the env puts
    # it back inside; the log's last tick of that step must be the clamped state the replay reaches
    task = get_task("mouse_days-v0")
    record_demonstrations(tmp_path, task=task.name, expert="run_away", seeds=[0], realtime=False)
    log = read_session(tmp_path / "demo_seed0.csv")
    y, vy = log.column("mouse_0_y")[::task.config.substeps], log.column("mouse_0_vy")[::task.config.substeps]
    r = task.config.toy_body.radius
    assert ((y == r) & (vy == 0.0)).sum() == 1  # one step ends with the toy put back on the wall
    assert (y >= r).all()
    obs, acts = replay_session(task, log)
    assert obs.shape == (log.meta["steps"], task_shapes(task).obs_dim["mouse"]) and len(acts) == len(obs)


def test_sessions_of_another_env_config_are_refused_naming_the_field(tmp_path):
    record_demonstrations(tmp_path, task="toy_vs_stalker-v0", expert="circle", seeds=[0], max_seconds=1.0,
                          realtime=False)
    with pytest.raises(ValueError, match="recorded with another env config .*action_mode"):
        replay_session(TASK, read_session(tmp_path / "demo_seed0.csv"))


def test_cloning_drives_its_loss_down_and_is_deterministic(demos):
    d = load_demonstrations(TASK, demos)
    assert len(d.names) == 5 and len(d.obs) == len(d.actions) == len(d.session)
    cfg = BCConfig(demos=str(demos), max_epochs=15, hidden=(64, 64))

    def fit():
        torch.manual_seed(0)
        from agents.nets import build_actor
        net = build_actor(OBS, True, cfg.hidden, cfg.activation)
        return net, clone(net, d, [0, 1, 2, 3], [4], cfg, True, seed=1)

    net, hist = fit()
    assert hist[-1]["train_loss"] < 0.5 * hist[0]["train_loss"]
    net2, hist2 = fit()
    assert hist == hist2
    assert all(torch.equal(a, b) for a, b in zip(net.state_dict().values(), net2.state_dict().values()))


def test_bc_needs_its_demonstrations(tmp_path, capsys):
    from benchmarks.run import EXIT_BAD_INPUT, main  # in this process: a subprocess costs ~8 s of imports
    assert main(["--algo", "bc", "--task", TASK.name, "--out", str(tmp_path), "--quiet"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "demos=''" in err and "python -m catmouse.demo" in err
    assert main(["--algo", "bc", "--task", TASK.name, "--out", str(tmp_path), "--quiet",
                 "--set", "demos=nowhere"]) == EXIT_BAD_INPUT
    assert "demos='nowhere': no such folder" in capsys.readouterr().err


@pytest.mark.parametrize("algo", ["bc", "bc_ppo"])
def test_demonstrations_that_do_not_replay_end_the_run_before_its_folder_is_made(tmp_path, capsys, algo):
    from benchmarks.run import EXIT_BAD_INPUT, main
    demos = tmp_path / "demos"
    record_demonstrations(demos, task="toy_vs_stalker-v0", expert="circle", seeds=[0, 1], max_seconds=1.0,
                          realtime=False)  # another task's env config: they cannot replay on TASK
    out = tmp_path / "runs"
    assert main(["--algo", algo, "--task", TASK.name, "--out", str(out), "--quiet",
                 "--set", f"demos={demos}"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "recorded with another env config" in err and "Traceback" not in err
    assert not out.exists()
    assert main(["--algo", "bc", "--task", "toy_vs_stalker-v0", "--out", str(out), "--quiet",
                 "--set", f"demos={demos}"]) == EXIT_BAD_INPUT  # they replay there, but 2 sessions are
    assert "sessions left after the hold-out, fewer than folds=" in capsys.readouterr().err  # too few
    assert not out.exists()


@pytest.mark.parametrize("algo,steps,extra", [("bc", 600, ["max_epochs=3", "hidden=[32,32]", "folds=2"]),
                                              pytest.param("bc_ppo", 4800,
                                                           TINY_PPO + ["bc_max_epochs=3", "warmup_batches=1"],
                                                           marks=pytest.mark.slow)])
def test_bc_and_bc_ppo_end_to_end_in_a_subprocess(tmp_path, demos, algo, steps, extra):
    r = cli("--algo", algo, "--task", TASK.name, "--steps", str(steps), "--eval-episodes", "2", "--out",
            str(tmp_path), "--quiet", "--set", f"demos={demos}", *extra, timeout=300)
    assert r.returncode == 0, r.stderr
    run_dir = tmp_path / TASK.name / algo / "seed_0"
    cfg, rows, ev = check_run_folder(run_dir, ["mouse_0"], tables=False)
    assert cfg["run"]["algo_config"]["demos"] == str(demos)
    hist = json.loads((run_dir / "bc_history.json").read_text())
    if algo == "bc":
        assert len(hist["holdout"]) == 1 and [len(f["val"]) for f in hist["folds"]] == [2, 2]
        assert all(1 <= len(f["epochs"]) <= 3 for f in hist["folds"]) and len(hist["holdout_loss"]) == 2
        assert {r["autonomous"] for r in rows} == {"1.0000"}  # no expert: the clones play every step
        assert json.loads((run_dir / "policy.json").read_text())["ensemble"] == 2
    else:
        assert 1 <= len(hist["epochs"]) <= 3 and len(hist["sessions"]["val"]) == 1
    assert int(rows[-1]["steps"]) >= (600 if algo == "bc" else 256)


def test_bc_ppo_starts_from_the_clone_with_its_scale_and_warms_the_critic_up_alone(demos):
    cfg = BCPPOConfig(demos=str(demos), bc_max_epochs=3, initial_scale=0.3, **{
        k: json.loads(v) if not v.startswith("[") else tuple(json.loads(v))
        for k, v in (s.split("=") for s in TINY_PPO)})
    cfg.validate()
    learner = BCPPO(TASK, cfg, seed=0)
    learner.clone_demonstrations()
    net = learner.actor_nets["mouse"]
    loc, scale = net(torch.zeros(5, OBS))
    torch.testing.assert_close(scale, torch.full((5, 2), 0.3), atol=1e-4, rtol=0)
    from catmouse.torchrl import make_env
    env = make_env(TASK, 16, seed=0)
    batch, _ = learner.collect(env, env.reset())
    actor = {k: v.clone() for k, v in net.state_dict().items()}
    critic = {k: v.clone() for k, v in learner.critic_nets["mouse"].state_dict().items()}
    learner.update(batch, 0, 1000, critic_only=True)
    assert all(torch.equal(actor[k], v) for k, v in net.state_dict().items())  # the clone untouched
    assert not all(torch.equal(critic[k], v) for k, v in learner.critic_nets["mouse"].state_dict().items())
    learner.update(batch, 0, 1000)
    assert not all(torch.equal(actor[k], v) for k, v in net.state_dict().items())
    env.close()


def test_set_scale_makes_the_scale_a_constant():
    from agents.nets import build_actor
    net = build_actor(7, True, (8,), "relu")
    set_scale(net, 0.05)
    _, scale = net(torch.randn(4, 7))
    torch.testing.assert_close(scale, torch.full((4, 2), 0.05), atol=1e-5, rtol=0)


def test_the_responsibility_protocol_hands_over_step_by_step():
    cfg = BCConfig(demos="x", expert="circle", observe_fraction=0.2, autonomy_fraction=0.6, disengaged_s=0.3,
                   intervention_s=0.2)
    p = Responsibility(cfg, total=1000, reference=0.5, control_hz=10)
    assert not p.choose(100, 0.0, True)  # phase 1: the expert plays, however sure the clone is
    assert p.threshold(200) == 0.0 and p.threshold(400) == pytest.approx(0.25) and p.threshold(599) < 0.5
    assert p.choose(400, 0.2, True) and not p.choose(400, 0.3, True)  # phase 2: confident steps only
    # phase 3: the clone plays, until the cat has been disengaged for 3 steps; then the expert plays 2
    assert [p.choose(700, 9.9, e) for e in (True, False, False, False, False, False, True)] == \
        [True, True, True, False, False, True, True]


def test_bc_with_an_expert_follows_the_protocol_and_plots_it(tmp_path, demos):
    r = cli("--algo", "bc", "--task", TASK.name, "--steps", "3000", "--eval-episodes", "2", "--out",
            str(tmp_path), "--quiet", "--set", f"demos={demos}", "max_epochs=3", "hidden=[32,32]", "folds=2",
            "expert=circle", "observe_fraction=0.4", "autonomy_fraction=0.6", timeout=300)
    assert r.returncode == 0, r.stderr
    run_dir = tmp_path / TASK.name / "bc" / "seed_0"
    rows = list(csv.DictReader((run_dir / "episodes.csv").open()))
    share = [float(r["autonomous"]) for r in rows]
    phase1 = [a for r, a in zip(rows, share) if int(r["steps"]) <= 0.4 * 3000]  # episodes that end in phase 1
    assert phase1 and set(phase1) == {0.0}  # the expert played every step of them
    assert share[-1] > 0.5  # and the clone most steps of the last
    assert (run_dir / "responsibility.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    policy = BC.load_policy(run_dir, TASK)
    assert isinstance(policy, BCPolicy) and len(policy.nets) == 2
