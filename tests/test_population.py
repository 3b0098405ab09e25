"""The cat population, habituation in the batched cat, days of play and the days tasks (issue 24)."""

import dataclasses
import math
import re

import numpy as np
import pytest

from catmouse.behaviours import SCRIPTED_CATS, Habituation, ScriptedDriver, StalkingCat, StalkingParams
from catmouse.behaviours.batched import (BATCHED_CATS, PHASES, BatchPopulationCat, BatchStalkingCat,
                                         motifs_of, rebound)
from catmouse.behaviours import population as population_module
from catmouse.behaviours.population import POPULATION_V0, PopulationCat, get_population
from catmouse.behaviours.stalking import MOTIFS, motif_of
from catmouse.behaviours.toys import CircleToy, RandomWalkToy
from catmouse.core.config import make_config
from catmouse.core.layouts import living_room
from catmouse.core.metrics import RecordEpisodeStatistics
from catmouse.env import parallel_env
from catmouse.envs.batched import BatchEnv
from catmouse.tasks import TASKS, get_task
from tests.test_batched_cats import state, toy_paths, world

W, H = 4.0, 3.0
DOT = dict(action_mode="continuous", toy="dot", obs_mode="playmeow", rewards="playmeow", window=10,
           layout="living_room")


# --------------------------------------------------------------------------- the table
def test_the_split_is_fixed_disjoint_and_versioned():
    pop = get_population("v0")
    assert pop is POPULATION_V0 and pop.version == "v0"
    assert pop.train == ("Ada", "Bart", "Cleo", "Dora", "Eli", "Fig", "Gus", "Hazel", "Iggy", "Juno", "Kit",
                         "Luna")
    assert pop.heldout == ("Miso", "Nox", "Olive", "Pip")
    assert not set(pop.train) & set(pop.heldout) and len(pop.all) == 16
    assert pop.names("all") == pop.train + pop.heldout
    assert pop.names(["Nox", "Ada"]) == ("Nox", "Ada")


def _axes(cat):
    p = cat.params
    d = {f.name: getattr(p, f.name) for f in dataclasses.fields(p) if f.name != "prey_speed"}
    d["prey_speed_max"] = p.prey_speed[1]
    d.update(zip(("rate", "boredom", "short"), cat.habituation))
    return d


def test_heldout_cats_lie_outside_the_train_cats_range_on_their_signature_axes():
    pop = POPULATION_V0
    train = [_axes(pop[n]) for n in pop.train]
    for name in pop.heldout:
        a = _axes(pop[name])
        outside = [k for k in a if a[k] < min(t[k] for t in train) or a[k] > max(t[k] for t in train)]
        assert len(outside) >= 4, (name, outside)


def test_the_docstring_table_is_the_rows():
    """The table in the module docstring shows the literal rows (no hand-copied number differs)."""
    cols = {"walk": "walk_speed", "sprint": "sprint_speed", "react s": "reaction_time",
            "reach": "pounce_reach", "aim m": "pounce_error", "init": "initial_interest",
            "gain prey": "gain_prey_motion",
            "loss pred": "loss_predictable", "walk away": "walk_away_below", "noise m": "perception_noise",
            "erratic": "erratic", "hab rate": "rate", "boredom": "boredom", "rest": "short"}
    doc = population_module.__doc__
    header = next(line for line in doc.splitlines() if line.startswith("| name | set |"))
    names = [c.strip() for c in header.strip("|").split("|")]
    seen = 0
    for line in doc.splitlines():
        m = re.match(r"\| (\w+) \| (train|heldout) \|", line)
        if not m:
            continue
        cells = [c.strip().strip("*") for c in line.strip("|").split("|")]
        cat = POPULATION_V0[cells[0]]
        assert cat.set == cells[1]
        axes = _axes(cat)
        for head, cell in zip(names[2:], cells[2:]):
            assert float(cell) == pytest.approx(axes[cols[head]], abs=6e-4), (cat.name, head)
        seen += 1
    assert seen == 16


def test_every_cat_builds_a_stalking_cat_and_a_habituation():
    for cat in POPULATION_V0.cats:
        assert isinstance(cat.params, StalkingParams)
        h = cat.new_habituation()
        assert h.per_motif and h.level == 0.0 and (h.rate, h.boredom, h.short) == cat.habituation
        assert cat.params.predict_horizon == StalkingParams().predict_horizon


def test_bad_names_sets_and_day_arguments_raise_naming_them():
    cfg = make_config(**DOT)
    with pytest.raises(ValueError, match="'Garfield'"):
        PopulationCat(cfg, cats=["Ada", "Garfield"])
    with pytest.raises(ValueError, match="'test'"):
        PopulationCat(cfg, cats="test")
    with pytest.raises(ValueError, match="cats=\\[\\]"):
        PopulationCat(cfg, cats=[])
    with pytest.raises(ValueError, match="'Garfield'"):
        BatchPopulationCat(cfg, 4, (living_room(W, H),), cats=["Garfield"])
    with pytest.raises(ValueError, match="population='v9'"):
        PopulationCat(cfg, population="v9")
    with pytest.raises(ValueError, match="sessions=0"):
        PopulationCat(cfg, sessions=0)
    with pytest.raises(ValueError, match="rest_s=-1"):
        BatchPopulationCat(cfg, 4, (living_room(W, H),), rest_s=-1)
    with pytest.raises(ValueError, match="draw='sometimes'"):
        PopulationCat(cfg, draw="sometimes")
    with pytest.raises(ValueError, match="per_motif=1"):
        PopulationCat(cfg, per_motif=1)
    with pytest.raises(ValueError, match="Generator"):
        PopulationCat(cfg).reset(0)
    with pytest.raises(ValueError, match="reset"):
        PopulationCat(cfg).act(None)
    with pytest.raises(ValueError, match="perception_noise"):
        StalkingParams(perception_noise=-0.1)
    with pytest.raises(ValueError, match="per_motif"):
        Habituation(per_motif="yes")


# --------------------------------------------------------------------------- playing
def _single_session(cfg, names, toy=RandomWalkToy, seed=0):
    env = parallel_env(config=cfg)
    driver = ScriptedDriver(env, {"cat_0": PopulationCat(cfg, cats=names), "mouse_0": toy(cfg)})
    rec = RecordEpisodeStatistics(driver)
    rec.reset(seed=seed)
    while env.agents:
        rec.step()
    return rec.episode


@pytest.mark.parametrize("name", POPULATION_V0.all)
def test_every_cat_plays_a_session_in_both_envs(name):
    cfg = make_config(**DOT, max_cycles=80)
    row = _single_session(cfg, [name])
    assert row["cat"] == name and row["day"] == 0 and row["session"] == 0 and 0 < row["length"] <= 80
    env = BatchEnv(3, seed=1, scripted={"cat_0": ("population", {"cats": [name]}),
                                        "mouse_0": ("random_walk", {})}, config=cfg)
    env.reset()
    rows = []
    for _ in range(80):
        _, _, term, trunc, _ = env.step({})
        env.reset_worlds(term | trunc)
        rows += env.pop_episodes()
    assert len(rows) >= 3 and {r["cat"] for r in rows} == {name}
    assert all(0 < r["length"] <= 80 and r["day"] == 0 for r in rows)
    cat = env.scripted["cat_0"]
    assert np.all((cat.interest >= 0) & (cat.interest <= 1))


def test_a_day_is_sessions_episodes_of_one_cat_with_its_habituation_rested_between():
    cfg = make_config(**DOT, max_cycles=60)
    env = parallel_env(config=cfg)
    pc = PopulationCat(cfg, cats="heldout", sessions=3, rest_s=300.0, draw="cycle")
    driver = ScriptedDriver(env, {"cat_0": pc, "mouse_0": CircleToy(cfg)})
    seen = []
    for ep in range(7):
        driver.reset(seed=ep)
        if pc.session > 0:  # the rest since the last session, applied before this one
            assert pc.cat.habituation.level == pytest.approx(before * (1 - pc.cat.habituation.rebound(300.0)))
        while env.agents:
            driver.step()
        before = pc.cat.habituation.level
        seen.append((pc.name, pc.day, pc.session))
    assert seen == [("Miso", 0, 0), ("Miso", 0, 1), ("Miso", 0, 2), ("Nox", 1, 0), ("Nox", 1, 1),
                    ("Nox", 1, 2), ("Olive", 2, 0)]
    assert pc.cat.habituation.level == 0.0 or pc.session == 0  # a new day: fresh habituation
    assert isinstance(pc.cat, StalkingCat) and pc.cat.params == POPULATION_V0["Olive"].params


def test_a_repeated_toy_fades_over_a_day():
    """The same toy, seeds and cat, five sessions a day with 5-minute rests against five fresh
    days of one session: from the second session on, the habituated cat plays much less."""
    cfg = make_config(**DOT, max_cycles=600)

    def engaged(name, toy, sessions):
        env = parallel_env(config=cfg)
        cat = PopulationCat(cfg, cats=[name], sessions=sessions)
        rec = RecordEpisodeStatistics(ScriptedDriver(env, {"cat_0": cat, "mouse_0": toy(cfg)}))
        out = []
        for s in range(5):
            rec.reset(seed=s)
            while env.agents:
                rec.step()
            assert rec.episode["session"] == (s if sessions == 5 else 0)
            out.append(rec.episode["engagement_s"])
        return np.array(out)

    for name, toy in (("Ada", CircleToy), ("Miso", RandomWalkToy)):
        day, fresh = engaged(name, toy, 5), engaged(name, toy, 1)
        assert day[0] == fresh[0]
        assert day[1:].sum() < 0.8 * fresh[1:].sum(), (name, day, fresh)


def test_seeded_days_give_identical_rows():
    cfg = make_config(**DOT, max_cycles=40)

    def single():
        env = parallel_env(config=cfg)
        rec = RecordEpisodeStatistics(ScriptedDriver(env, {"cat_0": PopulationCat(cfg, sessions=2),
                                                           "mouse_0": RandomWalkToy(cfg)}))
        rows = []
        for s in range(5):
            rec.reset(seed=s)
            while env.agents:
                rec.step()
            rows.append(rec.episode)
        return rows

    def batched():
        spec = {"cat_0": ("population", {"sessions": 2}), "mouse_0": ("random_walk", {})}
        env = BatchEnv(4, seed=3, scripted=spec, config=cfg)
        env.reset()
        rows = []
        for _ in range(150):
            _, _, term, trunc, _ = env.step({})
            env.reset_worlds(term | trunc)
            rows += env.pop_episodes()
        return rows

    a, b = single(), single()
    assert a == b and [r["session"] for r in a] == [0, 1, 0, 1, 0]
    assert [r["day"] for r in a] == [0, 0, 1, 1, 2]
    c, d = batched(), batched()
    assert c == d and len(c) > 10 and {r["day"] for r in c} >= {0, 1}


def test_snapshot_and_restore_go_on_exactly_with_the_population_cat():
    cfg = make_config(**DOT, max_cycles=30)
    spec = {"cat_0": ("population", {"sessions": 2}), "mouse_0": ("random_walk", {})}

    def run(env, n):
        out = []
        for _ in range(n):
            obs, rew, term, trunc, _ = env.step({})
            env.reset_worlds(term | trunc)
            out.append((obs["mouse_0"].copy(), rew["mouse_0"].copy(), env.pop_episodes()))
        return out

    a = BatchEnv(4, seed=5, scripted=spec, config=cfg)
    a.reset()
    run(a, 70)  # past the first day of some worlds
    blob = a.snapshot()
    a.refresh()
    b = BatchEnv(4, seed=99, scripted=spec, config=cfg)
    b.restore(blob)
    ra, rb = run(a, 90), run(b, 90)
    for (oa, wa, ea), (ob, wb, eb) in zip(ra, rb):
        assert np.array_equal(oa, ob) and np.array_equal(wa, wb) and ea == eb
    ca, cb = a.scripted["cat_0"], b.scripted["cat_0"]
    assert ca.cat_names == cb.cat_names and np.array_equal(ca.habit, cb.habit)
    assert np.array_equal(ca.day, cb.day)
    assert ca.day.max() >= 2


# --------------------------------------------------------------------------- batched == single
def _lockstep(cfg, singles, batch, steps, engaged_every=3, sessions=1, rest_s=0.0):
    """Feed the same states to N single cats and the batch (the cat moves by its own velocity);
    compare every step. Sessions: reset after `steps` steps, resting the singles' habituation."""
    N = len(singles)
    shapes = living_room(W, H) if cfg.layout == "living_room" else ()
    tx, ty, tvx, tvy = toy_paths(N, steps * sessions, cfg.dt)
    cat = np.random.default_rng(5).uniform([0.5, 0.5], [1.5, 2.5], (N, 2))
    r = cfg.cat_body.radius
    for c in singles:
        c.reset(np.random.default_rng(0))
    batch.reset(np.ones(N, dtype=bool), np.random.default_rng(0))
    for k in range(steps * sessions):
        if k and k % steps == 0:
            for c in singles:
                c.habituation.rest(rest_s)
                c.reset(np.random.default_rng(0))
            batch.reset(np.ones(N, dtype=bool), np.random.default_rng(0))
            for w, c in enumerate(singles):
                assert batch.interest[w] == pytest.approx(c.interest, abs=1e-12)
        st = state(cat, np.column_stack([tx[k], ty[k]]), np.column_stack([tvx[k], tvy[k]]), shapes)
        st.engaged[:, 0] = (np.arange(N) + k) % engaged_every == 0
        bvx, bvy = batch.desired_velocity(st, np.random.default_rng(1))
        for w, c in enumerate(singles):
            ws = dataclasses.replace(world(st, w, shapes), engaged=[bool(st.engaged[w, 0])])
            svx, svy = c.desired_velocity(ws)
            assert batch.interest[w] == pytest.approx(c.interest, abs=1e-12), (k, w)
            assert PHASES[batch.phase[w]] == c.phase, (k, w)
            assert batch.motif[w] == c.motif, (k, w)
            h = c.habituation
            levels = [h.levels.get(h._key(m), 0.0) for m in range(batch.habit.shape[1])]
            np.testing.assert_allclose(batch.habit[w], levels, rtol=0, atol=1e-12)
            assert math.hypot(bvx[w], bvy[w]) == pytest.approx(math.hypot(svx, svy), abs=1e-9), (k, w)
            x, y = cat[w]
            cat[w] = (min(max(x + svx * cfg.dt, r), W - r), min(max(y + svy * cfg.dt, r), H - r))


@pytest.mark.parametrize("per_motif", [False, True])
def test_batched_habituation_follows_the_single_equations(per_motif):
    """One Habituation for every world: levels, motifs, interest and phases of the batch equal N
    single cats' on the same states, over two sessions with a 5-minute rest between."""
    cfg = make_config(layout="living_room", toy="dot", action_mode="continuous")
    N = 8
    params = StalkingParams(pounce_error=0.0, pounce_lead=0.5)
    template = Habituation(rate=0.05, boredom=0.2, per_motif=per_motif)
    singles = [StalkingCat(cfg, params=params, habituation=dataclasses.replace(template, levels={}))
               for _ in range(N)]
    batch = BatchStalkingCat(cfg, N, (living_room(W, H),), params=params, habituation=template, rest_s=300.0)
    _lockstep(cfg, singles, batch, 150, sessions=2, rest_s=300.0)
    assert batch.habit.max() > 0.2  # the habituation did grow


def test_a_cat_per_world_matches_single_cats_with_those_params():
    """Each world its own population cat (noise and wobble off, so no draws enter), per-world
    habituation rates: the batch equals the single cats."""
    cfg = make_config(layout="living_room", toy="dot", action_mode="continuous")
    cats = [POPULATION_V0[n] for n in POPULATION_V0.all[::2]]
    params = [dataclasses.replace(c.params, perception_noise=0.0, erratic=0.0, pounce_error=0.0)
              for c in cats]
    habs = [c.new_habituation(per_motif=True) for c in cats]
    singles = [StalkingCat(cfg, params=p, habituation=dataclasses.replace(h, levels={}))
               for p, h in zip(params, habs)]
    batch = BatchStalkingCat(cfg, len(cats), (living_room(W, H),), params=params, habituation=habs,
                             rest_s=300.0)
    _lockstep(cfg, singles, batch, 120, sessions=2, rest_s=300.0)


def test_single_and_batched_agree_in_distribution_for_a_cat():
    """The parity harness on one held-out cat, whole days of short sessions: the batch's episode
    figures agree with the single env's (95 % intervals overlap)."""
    from benchmarks import parity
    task = get_task("playmeow_days-v0")
    task = dataclasses.replace(task, env=dict(task.env, max_cycles=150))
    out = parity.population_parity([task], ["Pip"], episodes=10, num_envs=2)
    entry = out["playmeow_days-v0/Pip"]
    assert entry["single_episodes"] == entry["batched_episodes"] == 10
    for key in ("duration_s", "engaged_fraction", "catches"):
        assert entry[key]["intervals_overlap"], (key, entry[key])
    with pytest.raises(ValueError, match="no population cat"):
        parity.population_parity(["playmeow_dot-v1"], "train", 5, 1)


def test_one_params_per_world_is_the_scalar_cat_bit_for_bit():
    cfg = make_config(layout="living_room", toy="dot", action_mode="continuous")
    N = 16
    tx, ty, tvx, tvy = toy_paths(N, 200, cfg.dt, seed=4)
    cat = np.random.default_rng(2).uniform([0.3, 0.3], [3.7, 2.7], (N, 2))
    a = BatchStalkingCat(cfg, N, (living_room(W, H),))
    b = BatchStalkingCat(cfg, N, (living_room(W, H),), params=[StalkingParams()] * N)
    for c in (a, b):
        c.reset(np.ones(N, dtype=bool), np.random.default_rng(0))
    ga, gb = np.random.default_rng(7), np.random.default_rng(7)
    for k in range(200):
        st = state(cat, np.column_stack([tx[k], ty[k]]), np.column_stack([tvx[k], tvy[k]]), living_room(W, H))
        assert np.array_equal(a.act(st, ga), b.act(st, gb)), k
        assert np.array_equal(a.interest, b.interest) and np.array_equal(a.phase, b.phase)


def test_rebound_and_motifs_match_the_single_ones():
    habs = [Habituation(), Habituation(short=0.5, tau_short=60.0), Habituation(tau_long=3600.0)]
    table = np.array([[getattr(h, k) for h in habs] for k in Habituation.PARAMS])
    for s in (0.0, 300.0, 1800.0, 86400.0):
        np.testing.assert_allclose(rebound(table, s), [h.rebound(s) for h in habs], rtol=0, atol=1e-12)
    rng = np.random.default_rng(0)
    speed, turn = rng.uniform(0, 2, 500), rng.normal(0, 1, 500)
    assert motifs_of(speed, turn, 0.05).tolist() == [motif_of(v, w, 0.05) for v, w in zip(speed, turn)]
    assert motif_of(0.8, 1.33, 0.05) == MOTIFS.index("brisk_turning")


def test_a_varied_toy_keeps_the_appetite_better_than_a_repeated_one():
    repeated, varied = Habituation(per_motif=True), Habituation(per_motif=True)
    for k in range(600):
        repeated.play(0.1, motif=3)
        varied.play(0.1, motif=(1, 3, 5)[k % 3])
    assert varied.appetite_for(3) > repeated.appetite_for(3)
    assert repeated.appetite_for(3) == pytest.approx(math.exp(-repeated.rate * 60.0))
    assert varied.appetite_for(1) == pytest.approx(math.exp(-varied.rate * 20.0))
    assert repeated.appetite_for(0) == 1.0 and repeated.level == pytest.approx(1 - math.exp(-0.0064 * 60))
    per_toy = Habituation()
    per_toy.play(60.0, motif=3)
    per_toy.play(60.0, motif=5)  # per toy: the motif is ignored
    assert per_toy.level == pytest.approx(1 - math.exp(-0.0064 * 120))


def test_noise_and_wobble_draw_only_when_set():
    cfg = make_config(**DOT)
    env = parallel_env(config=cfg)

    def run(**fields):
        driver = ScriptedDriver(env, {"cat_0": StalkingCat(cfg, **fields), "mouse_0": RandomWalkToy(cfg)})
        driver.reset(seed=2)
        xs = []
        for _ in range(60):
            driver.step()
            xs.append((env.world.x[0], env.world.y[0]))
        return xs

    plain = run()
    assert run(perception_noise=0.0, erratic=0.0) == plain
    assert run(erratic=0.4) != plain and run(erratic=0.4) == run(erratic=0.4)
    assert run(perception_noise=0.05) != plain


# --------------------------------------------------------------------------- registration, tasks
def test_population_is_registered_in_both_tables_and_the_days_tasks():
    assert SCRIPTED_CATS["population"] is PopulationCat and BATCHED_CATS["population"] is BatchPopulationCat
    for name in ("playmeow_days-v0", "mouse_days-v0"):
        task = get_task(name)
        (cat, params), = task.scripted.values()
        (ecat, eparams), = task.eval_scripted.values()
        assert cat == ecat == "population" and params["cats"] == "train" and eparams["cats"] == "heldout"
        assert task.eval_episodes % eparams["sessions"] == 0
        assert (task.eval_episodes // eparams["sessions"]) % len(POPULATION_V0.heldout) == 0
        stepper = task.make_stepper(task.make_env(), {"mouse_0": ("still", {})})
        assert isinstance(stepper.policies["cat_0"], PopulationCat)
    assert all(not t.eval_scripted for n, t in TASKS.items() if "days" not in n)


def test_the_gymnasium_view_of_a_days_task_plays_sessions():
    import gymnasium as gym
    import catmouse  # noqa: F401  (registers the ids)
    env = gym.make("catmouse/mouse_days-v0", max_cycles=30)
    seen = []
    for s in range(3):
        env.reset(seed=s)
        done = False
        while not done:
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            done = term or trunc
        cat = env.unwrapped.driver.policies["cat_0"]
        seen.append((cat.day, cat.session))
    assert isinstance(cat, PopulationCat) and cat.names == POPULATION_V0.train
    assert seen == [(0, 0), (0, 1), (0, 2)]


def test_the_runner_help_shows_the_population_table():
    from benchmarks import run
    text = "\n".join(run._population_lines())  # run._epilog() adds these lines (it loads every learner: slow)
    assert "catmouse/behaviours/population.py" in text
    for cat in POPULATION_V0.cats:
        row = next(line for line in text.splitlines() if line.split()[:2] == [cat.name, cat.set])
        assert float(row.split()[2]) == pytest.approx(cat.params.walk_speed, abs=5e-4)
