"""``--policy run:DIR``: a learned toy of the benchmark runner driving the turret.

The toy's env observation is rebuilt from what the turret sees and its own greedy policy (the
run's ``TablePolicy``) picks the action: checked for exact equality against the agent's policy on
the env's own observation, in the task's env with no furniture (the turret knows none).
"""

import dataclasses
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymunk")

from agents.tabular import TABLES_FILE  # noqa: E402
from benchmarks.io import write_npz_atomic  # noqa: E402
from benchmarks.registry import get_algorithm  # noqa: E402
from benchmarks.tasks import get_task  # noqa: E402
from catmouse import rules as R  # noqa: E402
from catmouse.config import jsonable, make_config  # noqa: E402
from catmouse.turret.policies import (LearnedToy, TurretObservation, _WorldFromObs, load_policy,  # noqa: E402
                                      unit_action)

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results" / "toy_vs_stalker-v0"
TASK = get_task("toy_vs_stalker-v0")
RUNS = [RESULTS / "qlearning" / "seed_0", RESULTS / "mc_control" / "seed_2"]


def _task_env_without_furniture():
    from catmouse.env import parallel_env

    env = parallel_env(**{**TASK.env, "layout": "empty"})
    return env, TASK.make_stepper(env)


@pytest.mark.parametrize("run", RUNS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_driving_the_task_env_it_is_the_agents_own_greedy_policy(run):
    """Closed loop in the task's env: the rebuilt observation is the env's, bit for bit; the
    action is the one the run's own evaluation policy picks on it; the velocity levels the toy
    keeps are the env's."""
    env, stepper = _task_env_without_furniture()
    ref = get_algorithm(run.parent.name).load_policy(run, TASK)
    toy = LearnedToy(run)
    toy.prepare((env.config.room.width, env.config.room.height), env.config.n_cats, env.config.dt)
    assert toy.every == 1  # the task's own rate: a decision every step
    steps = 0
    for seed in (3, 11, 2024):
        obs, _ = stepper.reset(seed=seed)
        ref.reset(seed)
        toy.reset(seed)
        for _ in range(60):
            assert np.array_equal(toy.env_observation(env.world), obs["mouse_0"])
            want = ref.act(obs)["mouse_0"]
            vx, vy = toy.act_world(env.world)
            assert toy.last_action == want
            obs, _, term, trunc, _ = stepper.step({"mouse_0": want})
            steps += 1
            lvl = (env.world.level_x[-1], env.world.level_y[-1])
            assert toy.level == lvl
            assert (vx, vy) == R.target_velocity_discrete(*lvl, env.config.toy_body.v_max)
            if term["mouse_0"] or trunc["mouse_0"]:
                break
    assert steps > 60
    env.close()


def _turret_obs(world, t, dt, target):
    return TurretObservation(t=t, dt=dt, dot=target, target=target, laser_on=True,
                             cats={"cat_0": (world.x[0], world.y[0], world.vx[0], world.vy[0])},
                             arena=(4.0, 3.0), dot_speed=4.0)


@pytest.mark.parametrize("spec", ["run:{run}", "run:{run}/tables.npz", "run:{ckpt}"])
def test_turret_action_equals_the_greedy_pick_on_the_same_env_observation(spec):
    """Through ``load_policy`` and ``act(TurretObservation)``: on seeded env states the turret
    action is the velocity the agent's own greedy pick commands, divided by the dot speed."""
    run = RUNS[0]
    ckpt = next((run / "checkpoints").glob("step_*.npz"))
    env, stepper = _task_env_without_furniture()
    ref = get_algorithm("qlearning").load_policy(run, TASK)
    vmax = env.config.toy_body.v_max
    dt = env.config.dt
    checked = 0
    for seed in range(10):
        obs, _ = stepper.reset(seed=seed)
        rng = np.random.default_rng(seed)
        over = False
        for _ in range(int(rng.integers(2, 12))):  # a few random steps: moving cat and toy, levels != 0
            obs, _, term, trunc, _ = stepper.step({"mouse_0": int(rng.integers(9))})
            over = term["mouse_0"] or trunc["mouse_0"]
            if over:
                break
        if over:
            continue
        w = env.world
        toy = load_policy(spec.format(run=run, ckpt=ckpt), rng=np.random.default_rng(seed), dot_speed=4.0)
        assert isinstance(toy, LearnedToy)
        # the tick before: the target one step back along the toy's velocity, so the velocity the
        # toy reads from the target's motion is the env's
        before = _turret_obs(w, 0.0, dt, (w.x[1] - w.vx[1] * dt, w.y[1] - w.vy[1] * dt))
        now = _turret_obs(w, dt, dt, (w.x[1], w.y[1]))
        toy.act(before)
        assert toy.every == 1
        toy.level = (w.level_x[1], w.level_y[1])
        ref.rng.setstate(toy.greedy.rng.getstate())  # the same tie-breaking draws
        a = toy.act(now)
        rebuild = _WorldFromObs(["cat_0"])  # what the toy saw: the env's observation up to rounding
        rebuild.world(before)
        assert np.allclose(toy.env_observation(rebuild.world(now)), obs["mouse_0"], atol=1e-6)
        want = ref.act(obs)["mouse_0"]
        assert toy.last_action == want
        dx, dy = R.DISCRETE_ACTIONS[want]
        lvl = (R.next_level(w.level_x[1], dx), R.next_level(w.level_y[1], dy))
        assert toy.level == lvl
        assert a == unit_action(*R.target_velocity_discrete(*lvl, vmax), 4.0)
        assert all(-1.0 <= v <= 1.0 for v in a) and math.hypot(*a) <= vmax / 4.0 + 1e-12
        checked += 1
    assert checked >= 5
    env.close()


def test_discrete_index_to_dot_action_mapping():
    """An index changes the velocity level by DISCRETE_ACTIONS[i]; the dot moves at the level's
    velocity (v_max/2 a level, capped at v_max) in m/s, so the action is that over dot_speed."""
    from catmouse.params import Params
    toy = LearnedToy(RUNS[0])
    toy.prepare((4.0, 3.0), 1, 0.02)
    assert toy.every == 5  # 10 Hz decisions on a 50 Hz loop
    assert toy.params == Params.of(toy.config)  # the env's derived values, for the turret's room
    vmax = toy.toy_vmax
    assert vmax == 1.5
    cases = [((0, 0), 8, (1, 1)), ((1, 1), 8, (2, 2)), ((2, 2), 8, (2, 2)), ((2, 0), 3, (1, 0)), ((-2, 1), 0, (-2, 0))]
    for level, idx, new in cases:
        toy.level = level
        toy.greedy.act = lambda obs, idx=idx: {"mouse_0": idx}
        v = toy.decide(_FakeWorld())
        assert toy.level == new
        assert v == R.target_velocity_discrete(*new, vmax)
    toy.level = (0, 0)
    toy.greedy.act = lambda obs: {"mouse_0": 5}  # +1 level in x: 0.75 m/s east
    assert toy.decide(_FakeWorld()) == (0.75, 0.0) and unit_action(0.75, 0.0, 4.0) == (0.1875, 0.0)
    toy.level = (2, 2)  # the diagonal is capped at v_max
    assert math.hypot(*toy.decide(_FakeWorld())) == pytest.approx(vmax)
    assert unit_action(3.0, 4.0, 2.0) == pytest.approx((0.6, 0.8))  # slower dot: capped at length 1


class _FakeWorld:
    """A world state with the cat and the toy standing in the middle of a 4 x 3 m room."""

    def __init__(self):
        self.x, self.y, self.vx, self.vy = [1.0, 2.0], [1.0, 1.5], [0.0, 0.0], [0.0, 0.0]
        self.heading, self.tiredness = [0.0], [0.0]


def test_decides_at_the_tasks_rate_and_stays_in_bounds():
    toy = load_policy(f"run:{RUNS[1]}", rng=np.random.default_rng(1), dot_speed=4.0)
    actions, decisions = [], 0
    target = (2.0, 1.5)
    for k in range(40):
        obs = TurretObservation(t=k * 0.02, dt=0.02, dot=target, target=target, laser_on=True,
                                cats={"cat_0": (1.0 + 0.02 * k, 1.2, 1.0, 0.0), "cat_1": None}, arena=(4.0, 3.0),
                                dot_speed=4.0)
        before = toy.last_action, toy._tick
        a = toy.act(obs)
        decisions += before[1] % toy.every == 0
        actions.append(a)
        target = (target[0] + a[0] * 4.0 * 0.02, target[1] + a[1] * 4.0 * 0.02)
    assert decisions == 8 and toy.every == 5
    assert all(actions[i] == actions[i - i % 5] for i in range(40))  # held between decisions
    assert all(math.hypot(*a) <= 1.0 and all(-1 <= v <= 1 for v in a) for a in actions)
    assert toy.config.n_cats == 2 and toy.config.room.width == 4.0  # the turret's cats and room


def test_cli_session_with_a_learned_toy(capsys):
    from catmouse.turret import __main__ as cli

    rc = cli.main(["run", "--policy", f"run:{RUNS[0]}", "--backend", "sim", "--cat-source", "sim", "--fast",
                   "--duration", "2", "--seed", "4"])
    out = capsys.readouterr().out
    assert rc == 0, out
    summary = json.loads(out)
    assert summary["ticks"] > 10  # until the duration or the simulated cat's catch
    assert summary["end_reason"] == "duration" or summary["end_reason"].startswith("source_finished:")


def test_an_older_table_file_and_a_checkpoint_describe_their_run():
    for path in (RUNS[0], next((RUNS[0] / "checkpoints").glob("step_*.npz"))):
        d = LearnedToy(path).describe()
        assert (d["task"], d["seed"], d["run_dir"]) == ("toy_vs_stalker-v0", 0, str(RUNS[0]))
        assert d["algo"] in ("QLearning", "qlearning")


def test_a_run_with_the_cat_and_the_toy_learning_uses_the_toys_table():
    run = ROOT / "results" / "cat_and_mouse-v0" / "qlearning" / "seed_0"
    toy = LearnedToy(run)
    with np.load(run / TABLES_FILE) as z:
        assert np.array_equal(toy.table, z["mouse_0"]) and not np.array_equal(toy.table, z["cat_0"])


# ------------------------------------------------------------------------------------------------
# bad input: a ValueError that says what is wrong
# ------------------------------------------------------------------------------------------------


def _fake_run(tmp_path, tables: dict | None = None, meta: dict | None = None, edit=None, name="run") -> Path:
    """A run folder with the committed qlearning seed_0 config.json (edited by `edit`) and the
    given tables (default: the real ones; `meta` updates their meta)."""
    src = RUNS[0]
    d = tmp_path / name
    d.mkdir()
    cfg = json.loads((src / "config.json").read_text())
    if edit:
        edit(cfg["run"])
    (d / "config.json").write_text(json.dumps(cfg))
    if tables is None:
        shutil.copy(src / TABLES_FILE, d / TABLES_FILE)
    else:
        with np.load(src / TABLES_FILE) as z:
            m = json.loads(str(z["meta"]))
        m.update(meta or {})
        m["agents"] = list(tables)
        write_npz_atomic(d / TABLES_FILE, meta=np.array(json.dumps(m)), **tables)
    return d


def _set(path, value):
    def edit(run):
        node = run
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return edit


def _load(spec):
    return load_policy(spec, rng=np.random.default_rng(0))


def test_errors_missing_and_not_a_run(tmp_path):
    with pytest.raises(ValueError, match=r"run:.*nope.* does not exist"):
        _load(f"run:{tmp_path / 'nope'}")
    with pytest.raises(ValueError, match="needs a run directory"):
        _load("run:")
    with pytest.raises(ValueError, match="has no tables.npz \\(not a run directory\\)"):
        _load(f"run:{tmp_path}")
    (tmp_path / "x.txt").write_text("x")
    with pytest.raises(ValueError, match="neither a run directory nor a .npz"):
        _load(f"run:{tmp_path / 'x.txt'}")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="bad.npz: not a Q-table file"):
        _load(f"run:{tmp_path / 'bad.npz'}")
    d = _fake_run(tmp_path)
    (d / TABLES_FILE).unlink()
    with pytest.raises(ValueError, match="has no tables.npz \\(an unfinished run"):
        _load(f"run:{d}")


def test_error_an_old_table_file_without_its_run_config(tmp_path):
    """An older tables.npz carries no env config: it is read from the run's config.json, and
    without one the error says what is missing."""
    d = _fake_run(tmp_path)
    (d / "config.json").write_text('{"something": 1}')
    with pytest.raises(ValueError, match="carries no env config, and .*config.json does not give one"):
        _load(f"run:{d}")


def test_error_a_scripted_run_has_no_tables():
    with pytest.raises(ValueError, match="has no tables.npz .*scripted toy's run: use --policy scripted:NAME"):
        _load(f"run:{RESULTS / 'scripted_run_away' / 'seed_0'}")


def test_a_self_describing_table_file_loads_without_its_run_folder(tmp_path):
    """A tables.npz written by the learners today names its env config: copied anywhere, alone,
    it is the same toy."""
    from agents.qlearning import QLearning, QLearningConfig

    ql = QLearning(TASK, QLearningConfig(), seed=0)
    with np.load(RUNS[0] / TABLES_FILE) as z:
        ql.q[0] = z["mouse_0"].tolist()
    ql.save(tmp_path)
    alone = tmp_path / "elsewhere.npz"
    shutil.move(tmp_path / TABLES_FILE, alone)
    toy, ref = LearnedToy(alone), LearnedToy(RUNS[0])
    assert np.array_equal(toy.table, ref.table) and toy.task_config == TASK.config
    # the committed run recorded env v0's head keep-out (it plays no part for a toy mouse)
    assert ref.task_config == dataclasses.replace(TASK.config, head_keep_out=0.05)
    assert toy.describe()["task"] == TASK.name and toy.describe()["algo"] == "QLearning"


def test_error_table_shape_does_not_match_the_discretiser(tmp_path):
    d = _fake_run(tmp_path, tables={"mouse_0": np.zeros((100, 9))})
    with pytest.raises(ValueError, match=r"mouse_0 has shape \(100, 9\), but its discretiser .* has 7200 states"):
        _load(f"run:{d}")
    with np.load(RUNS[0] / TABLES_FILE) as z:
        real = z["mouse_0"]
    d2 = _fake_run(tmp_path, tables={"mouse_0": real}, edit=_set(["algo_config", "sectors"], 4), name="run2")
    with pytest.raises(ValueError, match=r"'sectors': 4.* has 3600 states"):
        _load(f"run:{d2}")
    d3 = _fake_run(tmp_path, tables={"mouse_0": np.full(real.shape, np.nan)}, name="run3")
    with pytest.raises(ValueError, match="non-finite values"):
        _load(f"run:{d3}")


def test_error_a_run_for_another_agent(tmp_path):
    with np.load(RUNS[0] / TABLES_FILE) as z:
        real = z["mouse_0"]
    d = _fake_run(tmp_path, tables={"cat_0": real})
    with pytest.raises(ValueError, match=r"Q tables for \['cat_0'\] but none for the toy mouse_0"):
        _load(f"run:{d}")
    ck = tmp_path / "run" / "checkpoints"
    ck.mkdir()
    write_npz_atomic(ck / "step_000000000001.npz", meta=np.array("{}"), state__q_cat_0=real)
    with pytest.raises(ValueError, match=r"Q tables for \['cat_0'\] but none for the toy mouse_0"):
        _load(f"run:{ck / 'step_000000000001.npz'}")


def test_error_an_env_the_turret_cannot_observe(tmp_path):
    playmeow = json.loads(json.dumps(jsonable(make_config(**{**TASK.env, "obs_mode": "playmeow"}))))
    d = _fake_run(tmp_path, edit=_set(["task", "env_config"], playmeow), tables={"mouse_0": np.zeros((768, 9))})
    with pytest.raises(ValueError, match="obs_mode='playmeow'; the turret rebuilds only kinematic observations"):
        _load(f"run:{d}")
