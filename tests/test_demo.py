"""``python -m catmouse.demo``: expert sets remade byte for byte, the window driven headless by
posted pointer events, the HUD's values, and refused input."""

import math
import subprocess
import sys

import numpy as np
import pytest

from catmouse.behaviours import ScriptedDriver
from catmouse.data import read_session
from catmouse.demo import DemoError, PointerToy, hud_lines, main, record_demonstrations
from catmouse.env import parallel_env
from catmouse.render import Renderer
from catmouse.tasks import get_task


def _files(folder):
    return sorted(p.name for p in folder.iterdir())


# ---------------------------------------------------------------------------------------- experts
def test_expert_sessions_are_remade_byte_for_byte(tmp_path, capsys):
    args = ["--expert", "run_away", "--seeds", "0", "1", "--max-seconds", "2"]
    assert main(["--record", str(tmp_path / "a"), *args]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2 and "demo_seed0.csv: 20 steps, time_limit, 2.0 s" in out[0]
    assert main(["--record", str(tmp_path / "b"), *args]) == 0
    names = _files(tmp_path / "a")
    assert names == ["demo_seed0.csv", "demo_seed0.json", "demo_seed1.csv", "demo_seed1.json"]
    assert names == _files(tmp_path / "b")
    for n in names:
        assert (tmp_path / "a" / n).read_bytes() == (tmp_path / "b" / n).read_bytes(), n
    logs = [read_session(tmp_path / "a" / f"demo_seed{s}") for s in (0, 1)]
    for s, log in enumerate(logs):
        assert log.meta["demonstrator"] == "expert:run_away" and log.meta["task"] == "playmeow_dot-v1"
        assert log.meta["seed"] == s and log.meta["complete"] and log.meta["steps"] == 20
        assert log.meta["scripted"] == {"cat_0": {"behaviour": "stalker", "params": {}}}
        assert "recorded_at" not in log.meta
    assert not np.array_equal(logs[0].columns["mouse_0_x"], logs[1].columns["mouse_0_x"])
    assert not np.array_equal(logs[0].columns["mouse_0_y"], logs[1].columns["mouse_0_y"])


def test_episodes_alone_gives_seeds_from_zero(tmp_path):
    res = record_demonstrations(tmp_path, expert="still", episodes=2, max_seconds=0.3, name="x")
    assert [r.seed for r in res] == [0, 1] and [r.path.name for r in res] == ["x_seed0.csv", "x_seed1.csv"]
    assert all(r.steps == 3 and r.end_reason == "time_limit" for r in res)


def test_noise_pushes_the_expert_off_its_path_and_logs_what_it_meant(tmp_path, capsys):
    args = ["--expert", "circle", "--seeds", "3", "--max-seconds", "3", "--name", "c"]
    assert main(["--record", str(tmp_path / "clean"), *args]) == 0
    for d in ("a", "b"):
        assert main(["--record", str(tmp_path / d), *args, "--noise", "0.3"]) == 0
    for n in ("c_seed3.csv", "c_seed3.json"):  # remade byte for byte with noise too
        assert (tmp_path / "a" / n).read_bytes() == (tmp_path / "b" / n).read_bytes(), n
    clean, noisy = read_session(tmp_path / "clean" / "c_seed3"), read_session(tmp_path / "a" / "c_seed3")
    assert "mouse_0_intended_ax" not in clean.columns and "noise" not in clean.meta
    assert (noisy.meta["noise"] == 0.3 and noisy.meta["units"]["mouse_0_intended_ay"] == "1 (normalised, x "
            "v_max)")
    played = np.stack([noisy.column("mouse_0_ax"), noisy.column("mouse_0_ay")], axis=1)
    meant = np.stack([noisy.column("mouse_0_intended_ax"), noisy.column("mouse_0_intended_ay")], axis=1)
    assert np.abs(played).max() <= 1.0
    noise = (played - meant)[1::get_task("playmeow_dot-v1").config.substeps]  # one row per step
    assert 0.2 < noise.std() < 0.4 and abs(noise.mean()) < 0.1  # clipping at +-1 trims it a little
    # the expert answered the noisy path: what it meant differs from its clean session after step 0
    assert noisy.column("mouse_0_intended_ax")[0] == clean.column("mouse_0_ax")[0]
    assert not np.allclose(noisy.column("mouse_0_intended_ax")[-1], clean.column("mouse_0_ax")[-1])


def test_noise_needs_an_expert_and_a_number(tmp_path, capsys):
    assert main(["--record", str(tmp_path), "--noise", "0.3", "--seeds", "0"]) == 2
    assert "noise is injected into an expert's actions" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--record", str(tmp_path), "--expert", "circle", "--seeds", "0", "--noise", "-1"])
    with pytest.raises(DemoError, match="noise=nan"):
        record_demonstrations(tmp_path, expert="circle", seeds=[0], noise=float("nan"))
    with pytest.raises(DemoError, match="at most 1, in discrete mode"):
        record_demonstrations(tmp_path, task="toy_vs_stalker-v0", expert="circle", seeds=[0], noise=2.0)
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------- the window
@pytest.fixture
def dummy_video(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    pygame = pytest.importorskip("pygame")
    return pygame


def test_the_window_steers_the_dot_to_the_pointer_and_quit_keeps_the_session(tmp_path, dummy_video):
    pygame = dummy_video
    target = (3.0, 1.0)  # m; floor in the living room
    calls = []

    def before_step(window, env):
        calls.append(env.world.step)
        if len(calls) == 1:
            px, py = window.renderer.to_px(*target)
            pygame.event.post(pygame.event.Event(pygame.MOUSEMOTION, pos=(round(px), round(py)), rel=(0, 0),
                                                 buttons=(0, 0, 0)))
        elif len(calls) == 26:
            pygame.event.post(pygame.event.Event(pygame.QUIT))

    res = record_demonstrations(tmp_path, realtime=False, before_step=before_step)
    assert len(res) == 1 and res[0].end_reason == "quit" and res[0].steps == 25  # no second session
    assert _files(tmp_path) == ["demo_seed0.csv", "demo_seed0.json"]
    log = read_session(res[0].path)
    assert log.meta["complete"] is True and log.meta["end_reason"] == "quit" and log.meta["steps"] == 25
    assert log.meta["demonstrator"] == "human" and log.meta["task"] == "playmeow_dot-v1"
    x, y = log.columns["mouse_0_x"], log.columns["mouse_0_y"]
    assert math.hypot(x[0] - target[0], y[0] - target[1]) > 1.0
    assert math.hypot(x[-1] - target[0], y[-1] - target[1]) < 0.02
    assert log.n_rows == 1 + 25 * 5


def test_the_window_plays_one_session_per_seed_and_esc_stops(tmp_path, dummy_video):
    pygame = dummy_video
    seen = []

    def before_step(window, env):
        seen.append(env.world.step)
        if len(seen) == 8:  # 5 steps of seed 4, then 2 of seed 9: Esc before the third
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0, unicode="",
                                                 scancode=41))

    res = record_demonstrations(tmp_path, seeds=[4, 9, 11], max_seconds=0.5, realtime=False,
                                before_step=before_step)
    assert [(r.seed, r.steps, r.end_reason) for r in res] == [(4, 5, "time_limit"), (9, 2, "quit")]
    first = read_session(res[0].path)
    assert first.meta["end_reason"] == "time_limit" and first.meta["complete"]
    # no pointer yet: the dot stands still
    assert np.ptp(first.columns["mouse_0_x"]) < 1e-9 and np.ptp(first.columns["mouse_0_y"]) < 1e-9


# ---------------------------------------------------------------------------------------- the toy
@pytest.mark.parametrize("mode", ["discrete", "continuous"])
def test_pointer_toy_goes_to_the_pointer_in_both_action_modes(mode):
    env = parallel_env(action_mode=mode, toy="mouse", layout="empty")
    cfg = env.config
    toy = PointerToy(cfg)
    driver = ScriptedDriver(env, {"mouse_0": toy})
    neutral = 4 if mode == "discrete" else np.zeros(2, np.float32)
    driver.reset(seed=0, options={"positions": {"cat_0": (0.5, 2.5), "mouse_0": (1.0, 1.0)}})
    for _ in range(5):
        driver.step({"cat_0": neutral})
    assert (env.world.x[1], env.world.y[1]) == pytest.approx((1.0, 1.0), abs=1e-9)
    toy.point_at(3.0, 9.0)  # clipped to the room
    assert toy.pointer == (3.0, cfg.room.height)
    toy.point_at(3.0, 2.0)
    for _ in range(40):
        driver.step({"cat_0": neutral})
    assert math.hypot(env.world.x[1] - 3.0, env.world.y[1] - 2.0) < 0.1


def test_renderer_to_m_inverts_to_px():
    r = Renderer(get_task("playmeow_dot-v1").config)
    for x, y in [(0.0, 0.0), (1.25, 2.5), (4.0, 3.0)]:
        assert r.to_m(*r.to_px(x, y)) == pytest.approx((x, y))


# ---------------------------------------------------------------------------------------- the HUD
def test_hud_lines_show_interest_tiredness_engagement_and_time_left():
    env = get_task("playmeow_dot-v1").make_env(max_cycles=200)
    env.reset(seed=0)
    w = env.world
    w.interest[0], w.tiredness[0], w.engaged[0], w.step = 0.42, 12.5, True, 30
    head, cat = hud_lines(w, env.config, 7, "human")
    assert "seed 7" in head and "time left 17.0 s" in head and "human" in head
    assert cat.startswith("cat_0:") and "interest 0.42" in cat and "tiredness 12.5/50" in cat
    assert "engaged yes" in cat
    w.engaged[0], w.step = False, 200
    _, cat = hud_lines(w, env.config, 7)
    assert "engaged no" in cat and "time left 0.0 s" in hud_lines(w, env.config, 7)[0]


# ---------------------------------------------------------------------------------------- refusals
def test_unknown_expert_and_task_name_the_known_ones(tmp_path, capsys):
    assert main(["--record", str(tmp_path), "--expert", "laser", "--seeds", "0"]) == 2
    err = capsys.readouterr().err
    assert "unknown expert 'laser'" in err and "run_away" in err and "circle" in err
    assert main(["--record", str(tmp_path), "--task", "nope-v0"]) == 2
    assert "playmeow_dot-v1" in capsys.readouterr().err
    assert main(["--record", str(tmp_path), "--task", "cat_and_mouse-v0"]) == 2  # no scripted cat
    assert "cannot be demonstrated" in capsys.readouterr().err
    assert main(["--record", str(tmp_path), "--expert", "circle"]) == 2  # no fixed set of seeds
    assert "--seeds" in capsys.readouterr().err
    assert _files(tmp_path) == []


def test_existing_sessions_are_refused_without_overwrite(tmp_path, capsys):
    args = ["--record", str(tmp_path), "--expert", "still", "--seeds", "3", "--max-seconds", "0.2"]
    assert main(args) == 0
    before = (tmp_path / "demo_seed3.json").read_bytes()
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "demo_seed3.csv" in err and "--overwrite" in err
    assert (tmp_path / "demo_seed3.json").read_bytes() == before
    assert main([*args, "--overwrite"]) == 0
    with pytest.raises(FileExistsError):  # open-ended: any <name>_seed<N> may be reached
        record_demonstrations(tmp_path, episodes=None, show=True)


def test_bad_seeds_are_refused(tmp_path):
    for seeds in ([], [1, 1], [-1]):
        with pytest.raises(DemoError, match="seeds"):
            record_demonstrations(tmp_path, expert="still", seeds=seeds)
    with pytest.raises(SystemExit) as e:
        main(["--record", str(tmp_path), "--expert", "still", "--seeds"])
    assert e.value.code == 2


def test_module_runs_and_documents_its_options():
    out = subprocess.run([sys.executable, "-m", "catmouse.demo", "--help"], capture_output=True, text=True,
                         check=True).stdout
    for opt in ("--record", "--task", "--expert", "--show", "--seeds", "--episodes", "--max-seconds",
                "--name", "--overwrite", "--no-realtime"):
        assert opt in out
