"""Session recording (catmouse.record) and record -> replay exactness (ReplayCat)."""

import json
import math

import numpy as np
import pytest

from catmouse.behaviours import RandomWalkToy, ReplayCat, RunAwayToy, ScriptedDriver, StalkingCat
from catmouse.behaviours.base import ScriptedPolicy
from catmouse.data import SessionLogError, read_session
from catmouse.data.sessionlog import SCHEMA_VERSION
from catmouse.env import parallel_env
from catmouse.record import SessionRecorder, action_columns, record_session, replay_reset

MODES = ["discrete", "continuous"]


def _record(tmp_path, mode="continuous", seed=3, name="s", turn_taking=False, toy=RandomWalkToy, **kw):
    env = parallel_env(action_mode=mode, turn_taking=turn_taking, **kw)
    m = record_session(env, {"cat_0": StalkingCat(env.config), "mouse_0": toy(env.config)}, tmp_path / name,
                       seed=seed)
    return env, m, read_session(tmp_path / name)


@pytest.mark.parametrize("mode", MODES)
def test_a_recorded_episode_has_every_tick(tmp_path, mode):
    env, m, log = _record(tmp_path, mode)
    cfg = env.config
    assert log.n_rows == 1 + m["length"] * cfg.substeps
    np.testing.assert_allclose(log.column("t"), np.arange(log.n_rows) / cfg.physics_hz, atol=1e-12)
    meta = log.meta
    assert meta["schema_version"] == SCHEMA_VERSION and meta["complete"]
    assert meta["rates"] == {"physics_hz": 50.0, "control_hz": 10.0}
    assert meta["seed"] == 3 and meta["action_mode"] == mode and meta["steps"] == m["length"]
    assert meta["end_reason"] == m["end_reason"]
    assert len(meta["room"]["furniture"]) == len(env.world.shapes)
    assert meta["units"]["cat_0_x"] == "m" and meta["units"]["mouse_0_vx"] == "m/s"
    for c in action_columns(["cat_0", "mouse_0"], mode):
        assert c in log.columns
    events = [e for e in log.column("events") if e]
    assert events[-1].split(";")[-1] == f"end_{m['end_reason']}"
    assert log.column("events")[-1].endswith(f"end_{m['end_reason']}")
    # the bumps and engagement events add up to the episode's metrics
    names = [n for e in events for n in e.split(";")]
    assert names.count("bump") == m["bumps"]
    assert names.count("cat_0_engaged") >= (1 if m["engaged_fraction"] > 0 else 0)


def test_rows_match_the_env_step_by_step(tmp_path):
    env = parallel_env(action_mode="continuous")
    rec = SessionRecorder(env, tmp_path / "lock")
    d = ScriptedDriver(rec, {"cat_0": StalkingCat(env.config), "mouse_0": RunAwayToy(env.config)})
    d.reset(seed=1)
    states = [(list(env.world.x), list(env.world.y), list(env.world.tiredness), list(env.world.interest))]
    while env.agents:
        d.step()
        states.append((list(env.world.x), list(env.world.y), list(env.world.tiredness),
                       list(env.world.interest)))
    log = read_session(tmp_path / "lock")
    m = env.config.substeps
    for k, (x, y, tired, interest) in enumerate(states):
        r = k * m
        assert log.column("cat_0_x")[r] == x[0] and log.column("mouse_0_y")[r] == y[1]
        if k:
            assert log.column("cat_0_tiredness")[r] == tired[0]
            assert log.column("cat_0_interest")[r] == interest[0]
    assert env.on_substep is None  # the hook is given back


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("turn_taking", [False, True])
def test_record_then_replay_reproduces_the_cat_path(tmp_path, mode, turn_taking):
    env, m, log = _record(tmp_path, mode, turn_taking=turn_taking)
    assert m["length"] > 10
    env2 = parallel_env(action_mode=mode, turn_taking=turn_taking)
    cat = ReplayCat(env2.config, "cat_0", log=tmp_path / "s")
    assert cat.mode == "actions"
    rec2 = SessionRecorder(env2, tmp_path / "replayed")
    d = ScriptedDriver(rec2, {"cat_0": cat, "mouse_0": RandomWalkToy(env2.config)})
    d.reset(**replay_reset(log))
    while env2.agents:
        d.step()
    out = read_session(tmp_path / "replayed")
    assert out.n_rows == log.n_rows
    err = np.hypot(out.column("cat_0_x") - log.column("cat_0_x"),
                   out.column("cat_0_y") - log.column("cat_0_y"))
    assert err.max() < 1e-3
    assert np.array_equal(out.column("cat_0_x"), log.column("cat_0_x"))  # in fact exactly
    assert out.meta["end_reason"] == log.meta["end_reason"]


class WanderingCat(ScriptedPolicy):
    """A cat on free floor: a figure-8 whose speed jumps every second (so the controller's
    acceleration cap is hit), never touching a wall."""
    role = "cat"

    def _reset(self):
        self.t = self.phase = 0.0

    def desired_velocity(self, world):
        self.t += self.dt
        w = 0.6 * (1.0 + (int(self.t) % 3))  # the pace jumps every second
        self.phase += w * self.dt
        ph = self.phase
        px, py = 2.0 + 0.9 * math.sin(ph), 1.5 + 0.5 * math.sin(2 * ph)
        return (0.9 * w * math.cos(ph) + 2.0 * (px - world.x[0]),
                w * math.cos(2 * ph) + 2.0 * (py - world.y[0]))


def test_tracking_replay_is_within_a_millimetre_in_continuous_mode(tmp_path):
    env = parallel_env(action_mode="continuous", layout="empty", catch_distance=0.01, max_cycles=300)
    record_session(env, {"cat_0": WanderingCat(env.config, "cat_0"), "mouse_0": RunAwayToy(env.config)},
                   tmp_path / "w", seed=5, options={"positions": {"cat_0": (2.0, 1.5)}})
    log = read_session(tmp_path / "w")
    xs, ys = log.column("cat_0_x"), log.column("cat_0_y")
    assert xs.min() > 0.3 and xs.max() < 3.7 and ys.min() > 0.3 and ys.max() < 2.7  # free floor
    env2 = parallel_env(action_mode="continuous", layout="empty", catch_distance=0.01, max_cycles=300)
    cat = ReplayCat(env2.config, "cat_0", log=log, mode="track")
    assert cat.mode == "track"
    d = ScriptedDriver(env2, {"cat_0": cat, "mouse_0": RunAwayToy(env2.config)})
    d.reset(**replay_reset(log))
    worst, k = 0.0, 0
    while env2.agents:
        d.step()
        k += 1
        r = k * env2.config.substeps
        worst = max(worst, math.hypot(env2.world.x[0] - xs[r], env2.world.y[0] - ys[r]))
    assert k == 300
    assert worst < 1e-3


def test_replay_cat_stands_still_after_the_log_and_follows_its_interest(tmp_path):
    env, m, log = _record(tmp_path, "discrete")
    env2 = parallel_env(action_mode="discrete", catch_distance=0.01, max_cycles=m["length"] + 20)
    cat = ReplayCat(env2.config, "cat_0", log=log)
    d = ScriptedDriver(env2, {"cat_0": cat, "mouse_0": RandomWalkToy(env2.config)})
    d.reset(**replay_reset(log))
    seen = []
    while env2.agents:
        d.step()
        seen.append(cat.interest)
    assert seen[0] == log.column("cat_0_interest")[1]
    assert cat.finished


def test_replay_cat_rejects_bad_logs(tmp_path):
    env, m, log = _record(tmp_path, "continuous")
    cfg = env.config
    with pytest.raises(ValueError, match="control_hz"):
        ReplayCat(parallel_env(action_mode="continuous", control_hz=5).config, "cat_0", log=log)
    with pytest.raises(ValueError, match="mode='actions'"):
        ReplayCat(parallel_env(action_mode="discrete").config, "cat_0", log=log, mode="actions")
    with pytest.raises(ValueError, match="needs log"):
        ReplayCat(cfg, "cat_0")
    with pytest.raises(ValueError, match="start_row"):
        ReplayCat(cfg, "cat_0", log=log, start_row=10 ** 6)
    # a log without the cat's columns (another agent's name)
    with pytest.raises(ValueError, match="cat_1_x"):
        ReplayCat(parallel_env(action_mode="continuous", n_cats=2).config, "cat_1", log=log)


def _rewrite(tmp_path, name, edit_csv=None, edit_meta=None):
    """Copy the recorded log `s` to `name`, editing its CSV text and/or sidecar."""
    src_csv, src_json = (tmp_path / "s.csv").read_text(), json.loads((tmp_path / "s.json").read_text())
    if edit_csv:
        src_csv = edit_csv(src_csv)
    if edit_meta:
        edit_meta(src_json)
    (tmp_path / f"{name}.csv").write_text(src_csv)
    (tmp_path / f"{name}.json").write_text(json.dumps(src_json))
    return tmp_path / name


def test_bad_logs_raise_clear_errors(tmp_path):
    _record(tmp_path, "continuous")

    def drop_column(text):
        lines = text.splitlines(keepends=True)
        return "".join(",".join(line.rstrip("\n").split(",")[:1] + line.rstrip("\n").split(",")[2:]) + "\n"
                       for line in lines)

    p = _rewrite(tmp_path, "missing", edit_csv=drop_column)
    with pytest.raises(SessionLogError, match=r"missing\.csv.*cat_0_x"):
        read_session(p)

    p = _rewrite(tmp_path, "version", edit_meta=lambda m: m.update(schema_version=99))
    with pytest.raises(SessionLogError, match=r"version\.json.*schema_version"):
        read_session(p)

    def nan_row(text):
        lines = text.splitlines(keepends=True)
        parts = lines[3].split(",")
        parts[1] = "nan"
        lines[3] = ",".join(parts)
        return "".join(lines)

    p = _rewrite(tmp_path, "nan", edit_csv=nan_row)
    with pytest.raises(SessionLogError, match=r"nan\.csv: row 3, column 'cat_0_x'.*not finite"):
        read_session(p)
    with pytest.raises(SessionLogError, match=r"row 3"):
        ReplayCat(parallel_env(action_mode="continuous").config, "cat_0", log=p)

    p = _rewrite(tmp_path, "short", edit_csv=lambda t: "".join(t.splitlines(keepends=True)[:-3]))
    with pytest.raises(SessionLogError, match="n_rows"):
        read_session(p)


def test_recorder_is_one_episode_and_checks_its_use(tmp_path):
    env = parallel_env()
    rec = SessionRecorder(env, tmp_path / "one")
    with pytest.raises(ValueError, match="before reset"):
        rec.step({"cat_0": 4, "mouse_0": 4})
    rec.reset(seed=0)
    rec.step({"cat_0": 5, "mouse_0": 4})
    rec.close()  # early: the log is complete with what was played
    log = read_session(tmp_path / "one")
    assert log.n_rows == 1 + env.config.substeps and log.meta["steps"] == 1
    assert log.column("cat_0_action")[0] == 5 and log.column("cat_0_action")[1] == 5
    with pytest.raises(ValueError, match="one episode"):
        rec.reset(seed=1)
    with pytest.raises(FileExistsError):
        SessionRecorder(env, tmp_path / "one").reset(seed=0)


@pytest.mark.parametrize("mode", MODES)
def test_labels_add_the_intended_actions_after_the_played_ones(tmp_path, mode):
    from catmouse.behaviours.base import NoisyPolicy
    from catmouse.record import intended_columns
    env = parallel_env(action_mode=mode)
    toy = NoisyPolicy(RandomWalkToy(env.config), 0.5)
    rec = SessionRecorder(env, tmp_path / "n", labels={"mouse_0": lambda: toy.intended})
    assert rec.columns[-len(intended_columns(["mouse_0"], mode)):] == intended_columns(["mouse_0"], mode)
    driver = ScriptedDriver(rec, {"cat_0": StalkingCat(env.config), "mouse_0": toy})
    driver.reset(seed=4)
    meant, played = [], []
    while env.agents and len(meant) < 15:
        acts = driver.actions()
        meant.append(toy.intended)
        played.append(acts["mouse_0"])
        rec.step(acts)
    rec.close()
    log = read_session(tmp_path / "n")
    step_rows = slice(1, None, env.config.substeps)
    if mode == "discrete":
        assert intended_columns(["mouse_0"], mode) == ["mouse_0_intended_action"]
        np.testing.assert_array_equal(log.column("mouse_0_intended_action")[step_rows], meant)
        np.testing.assert_array_equal(log.column("mouse_0_action")[step_rows], played)
        assert log.meta["units"]["mouse_0_intended_action"].startswith("index")
    else:
        np.testing.assert_allclose(log.column("mouse_0_intended_ax")[step_rows],
                                   np.asarray(meant)[:, 0], rtol=1e-6)
        np.testing.assert_allclose(log.column("mouse_0_ax")[step_rows], np.asarray(played)[:, 0], rtol=1e-6)
    assert not np.array_equal(np.asarray(meant), np.asarray(played))
    with pytest.raises(ValueError, match="labels: 'mouse_9' is not an agent"):
        SessionRecorder(env, tmp_path / "x", labels={"mouse_9": lambda: 0})
