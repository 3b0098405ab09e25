"""``--policy run:DIR``: a learned toy of the benchmark runner driving the turret, and the one
namespace of ``--policy`` names.

The toy's env observation is rebuilt from what the turret sees and the run's own policy (a
tabular learner's greedy ``QTablePolicy``; a deep learner's networks, rebuilt from its
``policy.json``) picks the action: checked for exact equality against the agent's evaluation
policy on the env's own observation, in the task's env with no furniture (the turret knows none).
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
from catmouse.core import rules as R  # noqa: E402
from catmouse.core.config import jsonable, make_config  # noqa: E402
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
    from catmouse.core.params import Params
    toy = LearnedToy(RUNS[0])
    toy.prepare((4.0, 3.0), 1, 0.02)
    assert toy.every == 5  # 10 Hz decisions on a 50 Hz loop
    assert toy.params == Params.of(toy.config)  # the env's derived values, for the turret's room
    vmax = toy.toy_vmax
    assert vmax == 1.5
    cases = [((0, 0), 8, (1, 1)), ((1, 1), 8, (2, 2)), ((2, 2), 8, (2, 2)), ((2, 0), 3, (1, 0)),
             ((-2, 1), 0, (-2, 0))]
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
                                cats={"cat_0": (1.0 + 0.02 * k, 1.2, 1.0, 0.0), "cat_1": None},
                                arena=(4.0, 3.0), dot_speed=4.0)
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
    with pytest.raises(ValueError, match="has no tables.npz or policy.pt \\(not a run directory\\)"):
        _load(f"run:{tmp_path}")
    (tmp_path / "x.txt").write_text("x")
    with pytest.raises(ValueError, match="neither a run directory nor a .npz"):
        _load(f"run:{tmp_path / 'x.txt'}")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="bad.npz: not a Q-table file"):
        _load(f"run:{tmp_path / 'bad.npz'}")
    d = _fake_run(tmp_path)
    (d / TABLES_FILE).unlink()
    with pytest.raises(ValueError, match="has no tables.npz or policy.pt \\(an unfinished run"):
        _load(f"run:{d}")


def test_error_an_old_table_file_without_its_run_config(tmp_path):
    """An older tables.npz carries no env config: it is read from the run's config.json, and
    without one the error says what is missing."""
    d = _fake_run(tmp_path)
    (d / "config.json").write_text('{"something": 1}')
    with pytest.raises(ValueError, match="carries no env config, and .*config.json does not give one"):
        _load(f"run:{d}")


def test_error_a_scripted_run_has_no_tables():
    with pytest.raises(ValueError, match=r"has no tables.npz or policy.pt \(a scripted toy's run "
                                         r"\(scripted\): "
                                         "use --policy scripted:NAME"):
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
    with pytest.raises(ValueError, match=r"mouse_0 has shape \(100, 9\), but its discretiser .* "
                       r"has 7200 states"):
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


def test_a_playmeow_q_table_loads_now(tmp_path):
    """A Q table learned on PlayMeow observations loads (the turret rebuilds them, engagement included)."""
    playmeow = json.loads(json.dumps(jsonable(make_config(**{**TASK.env, "obs_mode": "playmeow"}))))
    d = _fake_run(tmp_path, edit=_set(["task", "env_config"], playmeow),
                  tables={"mouse_0": np.zeros((768, 9))})
    toy = _load(f"run:{d}")
    assert isinstance(toy, LearnedToy) and toy.task_config.obs.mode == "playmeow"


# ------------------------------------------------------------------------------------------------
# deep learners' runs (PPO, BC->PPO, BC) and PlayMeow observations
# ------------------------------------------------------------------------------------------------

DOT = ROOT / "results" / "playmeow_dot-v1"
DOT_TASK = get_task("playmeow_dot-v1")
DOT_RUNS = [("ppo", DOT / "ppo" / "seed_0"), ("bc_ppo", DOT / "bc_ppo" / "seed_0"),
            ("bc", DOT / "bc" / "seed_0"), ("qlearning", DOT / "qlearning" / "seed_0")]


def _dot_env():
    from catmouse.env import parallel_env

    env = parallel_env(**{**DOT_TASK.env, "layout": "empty"})
    return env, DOT_TASK.make_stepper(env)


def _face_the_dot(env):
    """The cat's first heading where the adapter starts it (the env draws it at random)."""
    w = env.world
    w.heading[0] = math.atan2(w.y[1] - w.y[0], w.x[1] - w.x[0])


@pytest.mark.parametrize("algo,run", DOT_RUNS, ids=[a for a, _ in DOT_RUNS])
def test_a_playmeow_dot_driving_the_task_env_is_the_runs_own_evaluation_policy(algo, run):
    """playmeow_dot-v1 (window 10, the stalking cat) without furniture, closed loop: the rebuilt
    PlayMeow observation — the cat's engagement and time since engagement evolved by the env's
    rule from its position, velocity and the dot — is the env's bit for bit, and the action is the
    one the run's own evaluation policy picks (PPO and BC->PPO sample it, from the same seed)."""
    pytest.importorskip("torch")
    env, stepper = _dot_env()
    ref = get_algorithm(algo).load_policy(run, DOT_TASK)
    toy = load_policy(f"run:{run}", rng=np.random.default_rng(0))
    toy.prepare((4.0, 3.0), 1, env.config.dt)
    assert toy.every == 1
    steps, engaged = 0, 0
    for seed in (3, 11):
        obs, _ = stepper.reset(seed=seed)
        _face_the_dot(env)
        ref.reset(seed)
        toy.reset(seed)
        for _ in range(150):
            want = ref.act(obs)["mouse_0"]
            toy.act_world(env.world)
            assert np.array_equal(toy.last_obs, obs["mouse_0"])
            assert np.array_equal(np.asarray(toy.last_action), np.asarray(want))
            assert toy._cats.engaged == env.world.engaged
            engaged += env.world.engaged[0]
            obs, _, term, trunc, _ = stepper.step({"mouse_0": want})
            steps += 1
            if term["mouse_0"] or trunc["mouse_0"]:
                break
    assert steps > 150 and engaged > 20  # the cat played: the indicator was checked both ways
    env.close()


def test_mean_and_sampled_actions_of_a_ppo_dot():
    """plain run:DIR samples as the run's evaluation did (eval_deterministic is false); #mean plays
    tanh of the mean: the evaluation policy with sampling off."""
    pytest.importorskip("torch")
    from catmouse.turret.policies import NetworkToy

    run = DOT_RUNS[0][1]
    env, stepper = _dot_env()
    sampled = load_policy(f"run:{run}", rng=np.random.default_rng(0))
    mean = load_policy(f"run:{run}#mean", rng=np.random.default_rng(0))
    assert isinstance(mean, NetworkToy) and (sampled.stochastic, mean.stochastic) == (True, False)
    assert (sampled.describe()["action"], mean.describe()["action"]) == ("sampled", "mean")
    ref = get_algorithm("ppo").load_policy(run, DOT_TASK)
    ref_sampled = get_algorithm("ppo").load_policy(run, DOT_TASK)
    ref.stochastic = False
    assert ref_sampled.stochastic
    obs, _ = stepper.reset(seed=5)
    _face_the_dot(env)
    for toy in (sampled, mean):
        toy.prepare((4.0, 3.0), 1, env.config.dt)
    ref_sampled.reset(sampled._seed)  # the seed the toy drew from its rng
    differs = 0
    for _ in range(20):
        a_mean = mean.decide(env.world)
        sampled.decide(env.world)
        want = ref.act(obs)["mouse_0"]
        assert np.array_equal(mean.last_action, want)
        assert a_mean == R.target_velocity_continuous(float(want[0]), float(want[1]), 4.0)
        assert np.array_equal(sampled.last_action, ref_sampled.act(obs)["mouse_0"])
        differs += not np.array_equal(sampled.last_action, want)
        obs, *_ = stepper.step({"mouse_0": want})
    assert differs >= 15  # (tanh saturates: a draw far out in a saturated direction is the mean's ±1)
    with pytest.raises(ValueError, match="has no learned action scale to sample from; use #mean"):
        load_policy(f"run:{DOT / 'bc' / 'seed_0'}#sample", rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="#mean is for a deep learner's policy"):
        load_policy(f"run:{RUNS[0]}#mean", rng=np.random.default_rng(0))
    env.close()


def test_a_ppo_dot_through_turret_observations():
    """At 50 Hz the dot decides every 5th tick (the task's 10 Hz) and holds its velocity; the
    first decision starts the cat not engaged, facing the dot; the action is the velocity over
    the dot speed."""
    pytest.importorskip("torch")
    toy = load_policy(f"run:{DOT_RUNS[0][1]}#mean", rng=np.random.default_rng(0), dot_speed=2.0)
    target, actions = (2.0, 1.5), []
    for k in range(25):
        obs = TurretObservation(t=k * 0.02, dt=0.02, dot=target, target=target, laser_on=True,
                                cats={"cat_0": (1.0, 1.5 + 0.01 * k, 0.0, 0.5)},
                                arena=(4.0, 3.0), dot_speed=2.0)
        a = toy.act(obs)
        if k == 0:
            # moving north
            assert toy._cats.heading == [math.atan2(0.5, 0.0)] and toy._cats.engaged == [False]
        actions.append(a)
        target = (target[0] + a[0] * 2.0 * 0.02, target[1] + a[1] * 2.0 * 0.02)
    assert toy.every == 5 and all(actions[i] == actions[i - i % 5] for i in range(25))
    assert actions[-1] == unit_action(*toy.velocity, 2.0)
    assert all(math.hypot(*a) <= 1.0 + 1e-12 for a in actions)
    assert toy.last_obs.shape == (80,) and toy.last_obs.dtype == np.float32


def _copy_run(tmp_path, run, edit_desc=None, name="deep"):
    d = tmp_path / name
    shutil.copytree(run, d)
    if edit_desc:
        desc = json.loads((d / "policy.json").read_text())
        edit_desc(desc)
        (d / "policy.json").write_text(json.dumps(desc))
    return d


def test_errors_of_a_deep_run(tmp_path):
    pytest.importorskip("torch")
    ppo = DOT_RUNS[0][1]
    d = _copy_run(tmp_path, ppo, name="a")
    (d / "policy.json").unlink()
    with pytest.raises(ValueError, match=r"policy.json is missing \(how to rebuild the networks\)"):
        _load(f"run:{d}")
    d = _copy_run(tmp_path, ppo, name="b")
    (d / "config.json").write_text('{"run": {}}')
    with pytest.raises(ValueError, match=r"config.json gives no env config \(run.task.env_config\)"):
        _load(f"run:{d}")
    d = _copy_run(tmp_path, ppo, lambda c: c.update(agents={"cat": "cat_0"}), name="c")
    with pytest.raises(ValueError, match=r"networks for \['cat_0'\] but none for the toy mouse_0"):
        _load(f"run:{d}")
    d = _copy_run(tmp_path, ppo, lambda c: c.update(hidden=[64, 64]), name="e")
    with pytest.raises(ValueError, match=r"network 'mouse' does not match .*hidden \[64, 64\]"):
        _load(f"run:{d}")
    d = _copy_run(tmp_path, ppo, lambda c: c.pop("obs_dim"), name="f")
    with pytest.raises(ValueError, match=r"not a policy description of benchmarks.run .*KeyError: 'obs_dim'"):
        _load(f"run:{d}")
    d = _copy_run(tmp_path, ppo, name="g")
    (d / "policy.pt").write_bytes(b"not torch")
    with pytest.raises(ValueError, match="policy.pt is not a policy file torch can read"):
        _load(f"run:{d}")
    d = _copy_run(tmp_path, DOT / "bc" / "seed_0", lambda c: c.update(ensemble=6), name="h")
    with pytest.raises(ValueError, match=r"policy.pt has no network 'mouse.5'"):
        _load(f"run:{d}")
    toy = _load(f"run:{ppo}/policy.pt")  # the file names its run
    with pytest.raises(ValueError, match=r"takes observations of 80 values \(1 cat\(s\), playmeow, "
                                         r"window 10\); with 2 tracked cat\(s\) the rebuilt one has 140"):
        toy.prepare((4.0, 3.0), 2, 0.02)


def test_loading_a_deep_run_imports_torch_but_no_env_learners_or_runner():
    pytest.importorskip("torch")
    import os
    import subprocess
    import sys

    code = ("import sys; from catmouse.turret.policies import load_policy; import numpy as np; "
            f"toy = load_policy('run:{DOT_RUNS[0][1]}', rng=np.random.default_rng(0)); toy.prepare((4.0, "
            "3.0), 1, 0.02); bad = [m for m in ('pymunk', 'catmouse.envs.single', 'catmouse.core.physics', "
            "'pettingzoo', 'agents', 'benchmarks') if m in sys.modules]; print(bad, 'torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[] True"


def test_a_committed_finished_ppo_run_is_no_longer_called_unfinished():
    pytest.importorskip("torch")
    from catmouse.turret.policies import NetworkToy

    for folder in ("ppo", "ppo_epochs5", "bc_ppo", "bc_ppo_scale1", "bc", "bc_circle", "bc_circle_dart"):
        toy = _load(f"run:{DOT / folder / 'seed_1'}")
        assert isinstance(toy, NetworkToy) and toy.task_config.obs.mode == "playmeow"
        assert toy.describe()["task"] == "playmeow_dot-v1" and toy.describe()["seed"] == 1


# ------------------------------------------------------------------------------------------------
# one namespace of policy names
# ------------------------------------------------------------------------------------------------


def test_every_scripted_and_builtin_name_loads_and_means_one_policy():
    from catmouse.turret.policies import (BUILTIN_NAMES, POLICY_NAMES, SCRIPTED_TOY_NAMES, BehaviourToy,
                                          ScriptedDot)

    for name in SCRIPTED_TOY_NAMES:
        p = _load(f"scripted:{name}")
        assert isinstance(p, BehaviourToy) and p.name == name and f"scripted:{name}" in POLICY_NAMES
    for name in BUILTIN_NAMES:
        p = _load(f"builtin:{name}")
        assert isinstance(p, ScriptedDot) and p.kind == name and f"builtin:{name}" in POLICY_NAMES
    with pytest.raises(ValueError, match=r"unknown scripted policy 'keep_away'; choose one of \['still', "
                                         r"'random_walk', 'circle', 'figure8', 'run_away'\] "
                                         r"\(builtin:keep_away is a builtin dot\)"):
        _load("scripted:keep_away")
    with pytest.raises(ValueError, match=r"unknown builtin policy 'run_away'; choose one of "
                                         r"\['still', 'circle', 'figure8', 'keep_away', 'wander'\]"):
        _load("builtin:run_away")


@pytest.mark.parametrize("old,new", [("builtin:runaway", "keep_away"), ("scripted:runaway", "keep_away"),
                                     ("scripted:wander", "wander")])
def test_deprecated_names_load_their_new_policy_with_a_warning(old, new, caplog):
    from catmouse.turret.policies import ScriptedDot

    with caplog.at_level("WARNING", logger="catmouse.turret.policies"):
        p = _load(old)
    assert isinstance(p, ScriptedDot) and p.kind == new
    assert f"--policy {old} is deprecated: use --policy builtin:{new}" in caplog.text


def test_run_help_lists_every_policy_name_and_every_option_has_help_and_a_default(capsys):
    from catmouse.turret import __main__ as cli
    from catmouse.turret.policies import DEPRECATED_NAMES, POLICY_NAMES

    parser = cli.build_parser()
    run = next(a for a in parser._subparsers._group_actions[0].choices.items() if a[0] == "run")[1]
    for action in run._actions:
        if action.dest == "help":
            continue
        opt = "/".join(action.option_strings)
        assert action.help, f"{opt} has no help text"
        assert (action.required
                or "default" in action.help), f"{opt}: the help names no default: {action.help!r}"
    with pytest.raises(SystemExit):
        cli.main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name in list(POLICY_NAMES) + list(DEPRECATED_NAMES):
        assert name in text, name
    assert "Deprecated, still accepted: builtin:runaway (now builtin:keep_away)" in text


@pytest.mark.parametrize("algo,spec", [("dqn", ""), ("ippo", "#mean"), ("mappo", "#mean")])
def test_a_toy_of_a_run_where_the_cat_learned_too(algo, spec):
    """cat_and_mouse-v0 (discrete, kinematic; both agents learned) without furniture: the toy's
    network (DQN's greedy Q-net, IPPO's and MAPPO's actor played at its most likely action) picks
    the evaluation policy's action for the toy on the env's own observation, which the adapter
    rebuilds bit for bit; its velocity levels are the env's. (Sampled, IPPO's and MAPPO's
    evaluation draws the cat's action first from the same generator: the toy's draws are from
    the same distribution, not the same numbers.)"""
    pytest.importorskip("torch")
    task = get_task("cat_and_mouse-v0")
    run = ROOT / "results" / "cat_and_mouse-v0" / algo / "seed_0"
    from catmouse.env import parallel_env

    env = parallel_env(**{**task.env, "layout": "empty"})
    stepper = task.make_stepper(env)
    ref = get_algorithm(algo).load_policy(run, task)
    ref.stochastic = False
    toy = load_policy(f"run:{run}{spec}", rng=np.random.default_rng(0))
    assert not toy.stochastic
    toy.prepare((4.0, 3.0), 1, env.config.dt)
    steps = 0
    for seed in (3, 11):
        obs, _ = stepper.reset(seed=seed)
        toy.reset(seed)
        for _ in range(60):
            acts = ref.act(obs)
            toy.act_world(env.world)
            assert np.array_equal(toy.last_obs, obs["mouse_0"]) and toy.last_action == acts["mouse_0"]
            obs, _, term, trunc, _ = stepper.step(acts)
            assert toy.level == (env.world.level_x[-1], env.world.level_y[-1])
            steps += 1
            if any(term.values()) or any(trunc.values()):
                break
    assert steps >= 30  # (the DQN toy is caught early)
    env.close()
