"""The cat-motion predictor (catmouse.learning.predictor), PredictedCat and python -m benchmarks.predict."""

import json
import math

import numpy as np
import pytest
import torch

from benchmarks import predict
from catmouse.behaviours import ScriptedDriver, StillToy
from catmouse.behaviours.predicted import PredictedCat
from catmouse.data import ProcessingConfig, Scaler, SessionLog, build_dataset
from catmouse.env import parallel_env
from catmouse.learning.predictor import (CatMotionPredictor, PredictorTraining, errors_m, guesses,
                                         load_predictor, save_predictor, train_predictor)

META = {"rates": {"physics_hz": 50, "control_hz": 10}, "room": {"width": 4.0, "height": 3.0, "furniture": []}}
CFG = ProcessingConfig(toy="mouse_0")
SMALL = PredictorTraining(hidden=(32, 32), max_epochs=40, patience=5, seed=3)


def circling(k, seconds=40.0):
    """A cat circling at its own speed and radius (curved paths: constant velocity overshoots),
    a still dot."""
    t = np.arange(int(seconds * 50)) / 50.0
    w, r = 0.6 + 0.15 * (k % 5), 0.5 + 0.1 * (k % 4)
    cols = {"t": t, "cat_0_x": 2.0 + r * np.cos(w * t + k), "cat_0_y": 1.5 + r * np.sin(w * t + k),
            "mouse_0_x": np.full(t.shape, 1.0 + 0.1 * k), "mouse_0_y": np.full(t.shape, 1.0)}
    return SessionLog(meta=dict(META), columns=cols)


@pytest.fixture(scope="module")
def trained():
    logs = [circling(k) for k in range(12)]
    ds = build_dataset(logs, train=list(range(8)), val=[8, 9], holdout=[10, 11], config=CFG)
    model, history = train_predictor(ds, SMALL)
    return logs, ds, model, history


def test_the_default_network_has_playmeows_layer_sizes():
    m = CatMotionPredictor(10, 12)
    assert [(l.in_features, l.out_features) for l in m.net if isinstance(l, torch.nn.Linear)] == \
        [(120, 128), (128, 256), (256, 128), (128, 2)]


def test_training_drives_the_loss_down_and_beats_both_guesses_on_held_out_sessions(trained):
    _, ds, model, history = trained
    assert history[-1]["train_loss"] < 0.2 * history[0]["train_loss"]
    X, y = ds.holdout
    with torch.no_grad():
        pred = ds.scaler.inverse_transform(model(X).double().numpy(), ds.target_names)
    y_m = ds.scaler.inverse_transform(y.double().numpy(), ds.target_names)
    err = errors_m(pred, y_m).mean()
    g = {n: errors_m(p, y_m).mean() for n, p in guesses(X.numpy(), ds.scaler, CFG).items()}
    assert err < 0.5 * g["constant_velocity"] and err < 0.5 * g["last_position"]


def test_guesses_are_the_last_position_and_the_last_velocity_kept():
    cfg = ProcessingConfig()
    logs = [circling(0)]
    ds = build_dataset(logs, train=[0], config=cfg)
    X = ds.train[0].numpy()
    raw = ds.scaler.inverse_transform(X.astype(np.float64))
    g = guesses(X, ds.scaler, cfg)
    np.testing.assert_allclose(g["last_position"], raw[:, -1, :2])
    np.testing.assert_allclose(g["constant_velocity"], raw[:, -1, :2] + raw[:, -1, 2:4] * 1.0)


def test_training_is_deterministic_for_a_seed_and_leaves_the_global_rng_alone(trained):
    logs, ds, model, _ = trained
    torch.manual_seed(123)
    before = torch.rand(3)
    torch.manual_seed(123)
    again, _ = train_predictor(ds, SMALL)
    assert torch.equal(torch.rand(3), before)  # the global RNG went on as if nothing had run
    for a, b in zip(model.state_dict().values(), again.state_dict().values()):
        assert torch.equal(a, b)


def test_a_saved_predictor_loads_and_predicts_the_same(tmp_path, trained):
    _, ds, model, _ = trained
    save_predictor(tmp_path / "p.pt", model, ds, {"note": "test"})
    p = load_predictor(tmp_path / "p.pt")
    assert p.config == CFG and p.info == {"note": "test"}
    X = ds.holdout[0][:5]
    with torch.no_grad():
        want = ds.scaler.inverse_transform(model(X).double().numpy(), ds.target_names)
    np.testing.assert_allclose(p.predict_m(ds.scaler.inverse_transform(X.double().numpy())), want, atol=1e-5)
    (tmp_path / "bad.pt").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="bad.pt: not a cat-motion predictor file"):
        load_predictor(tmp_path / "bad.pt")


def test_predicted_cat_watches_then_moves_by_the_predictor(tmp_path, trained):
    _, ds, model, _ = trained
    save_predictor(tmp_path / "p.pt", model, ds)
    env = parallel_env(action_mode="continuous", layout="empty", max_cycles=80)

    def run():
        d = ScriptedDriver(env, {"cat_0": PredictedCat(env.config, model=tmp_path / "p.pt"),
                                 "mouse_0": StillToy(env.config)})
        d.reset(seed=4)
        path = []
        while env.agents:
            d.step()
            path.append((env.world.x[0], env.world.y[0]))
        return np.array(path)

    a = run()
    need = (CFG.window + 2) * 2  # control steps of history before the first prediction
    assert np.abs(a[:need - 1] - a[0]).max() < 1e-6  # standing still, watching
    assert np.hypot(*(a[-1] - a[need])) > 0.1  # then it moves
    np.testing.assert_array_equal(run(), a)  # deterministic
    with pytest.raises(ValueError, match="whole multiple"):
        PredictedCat(parallel_env(control_hz=7).config, model=tmp_path / "p.pt")


def test_benchmark_writes_its_files_and_guards_results(tmp_path, capsys):
    out = tmp_path / "pred"
    assert predict.main(["--toys", "circle", "run_away", "--per-toy", "3", "--folds", "2",
                         "--max-epochs", "2", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["sessions"] == 6 and len(m["holdout_sessions"]) == 1 and len(m["folds"]) == 2
    assert m["horizon_s"] == 1.0 and m["provenance"]["git_commit"]
    for name in ("predictor", "constant_velocity", "last_position"):
        assert math.isfinite(m["holdout_error_m"][name]["mean"])
    assert (out / "predictor.png").stat().st_size > 10_000
    assert load_predictor(out / "predictor.pt").info["command"][:3] == ["python", "-m", "benchmarks.predict"]
    assert "held-out error 1 s ahead" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        predict.main(["--out", "results/predictor"])
    assert "pass --reference" in capsys.readouterr().err


def test_the_batched_predicted_cat_moves_as_the_single_one(tmp_path, trained):
    from types import SimpleNamespace

    from catmouse.envs.batched import BatchEnv
    from catmouse.behaviours.batched import BatchPredictedCat
    _, ds, model, _ = trained
    save_predictor(tmp_path / "p.pt", model, ds)
    cfg = parallel_env(action_mode="continuous", layout="empty").config
    N, K = 6, 40
    rng = np.random.default_rng(5)
    t = np.arange(K)[:, None] * cfg.dt
    cx, cy = 2 + 0.8 * np.cos(0.7 * t + np.arange(N)), 1.5 + 0.6 * np.sin(0.9 * t + np.arange(N))
    tx, ty = 2 + rng.uniform(-1, 1, N) + 0.1 * t, 1.5 + rng.uniform(-1, 1, N) + 0 * t
    batched = BatchPredictedCat(cfg, N, ((),), model=tmp_path / "p.pt")
    batched.reset(np.ones(N, dtype=bool), np.random.default_rng(0))
    singles = [PredictedCat(cfg, model=tmp_path / "p.pt") for _ in range(N)]
    for c in singles:
        c.reset(np.random.default_rng(0))
    moved = 0
    for k in range(K):
        if k == 30:  # world 2 starts a new episode: it watches again
            batched.reset(np.arange(N) == 2, np.random.default_rng(0))
            singles[2].reset(np.random.default_rng(0))
        st = SimpleNamespace(x=np.column_stack([cx[k], tx[k]]), y=np.column_stack([cy[k], ty[k]]))
        vx, vy = batched.desired_velocity(st, None)
        for w, c in enumerate(singles):
            want = c.desired_velocity(SimpleNamespace(x=[cx[k, w], tx[k, w]], y=[cy[k, w], ty[k, w]]))
            np.testing.assert_allclose((vx[w], vy[w]), want, atol=1e-5)
        moved += int(np.hypot(vx, vy).max() > 0)
    assert moved == K - 23  # from the 24th step on (a window of 10 samples and 2 more, 2 steps each)
    env = BatchEnv(8, seed=0, scripted={"cat_0": ("predicted", {"model": str(tmp_path / "p.pt")})},
                   layout="empty", action_mode="continuous", toy="dot")
    env.reset()
    for _ in range(30):
        env.step({"mouse_0": np.zeros((8, 2))})
    assert np.isfinite(env.state()).all()


def test_benchmark_names_a_session_too_short_for_a_window(tmp_path, capsys):
    from catmouse.demo import record_demonstrations
    record_demonstrations(tmp_path / "short", expert="circle", seeds=[0, 1, 2, 3],
                          max_seconds=1.0, realtime=False)
    assert predict.main(["--sessions", str(tmp_path / "short"), "--folds", "2",
                         "--out", str(tmp_path / "o")]) == 2
    assert "demo_seed" in capsys.readouterr().err  # the file, its length and what a window needs
    assert predict.main(["--sessions", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")]) == 2
    assert "no session logs" in capsys.readouterr().err


def test_a_pinned_predictor_file_is_checked(tmp_path, trained):
    import hashlib
    _, ds, model, _ = trained
    save_predictor(tmp_path / "p.pt", model, ds)
    digest = hashlib.sha256((tmp_path / "p.pt").read_bytes()).hexdigest()
    cfg = parallel_env(action_mode="continuous").config
    assert PredictedCat(cfg, model=tmp_path / "p.pt", sha256=digest).predictor.config == CFG
    with pytest.raises(ValueError, match="has SHA-256 .* not the 0{64} asked for"):
        PredictedCat(cfg, model=tmp_path / "p.pt", sha256="0" * 64)
    with pytest.raises(ValueError, match="no predictor file"):
        PredictedCat(cfg, model=tmp_path / "none.pt", sha256=digest)


def still(k, seconds=30.0):
    """A cat sitting still at its own spot, watching a still dot: the last position is right."""
    t = np.arange(int(seconds * 50)) / 50.0
    cx, cy = 0.6 + 0.27 * k, 0.5 + 0.19 * (k % 7)
    cols = {"t": t, "cat_0_x": np.full(t.shape, cx), "cat_0_y": np.full(t.shape, cy),
            "mouse_0_x": np.full(t.shape, 3.4 - 0.2 * k), "mouse_0_y": np.full(t.shape, 2.5 - 0.1 * k)}
    return SessionLog(meta=dict(META), columns=cols)


def test_relative_inputs_see_the_same_window_wherever_the_cat_is(trained):
    _, ds, _, _ = trained
    from catmouse.learning.predictor import _scaler_xy
    m = CatMotionPredictor(CFG.window, 12, (16,), seed=1, inputs="relative", scaler_xy=_scaler_xy(ds))
    X = ds.scaler.inverse_transform(ds.train[0][:8].double().numpy())
    shifted = X.copy()
    shifted[..., [0, 6]] += 0.3  # the cat and the dot 0.3 m further right, 0.2 m further up
    shifted[..., [1, 7]] += 0.2
    with torch.no_grad():
        a, b = (ds.scaler.inverse_transform(m(torch.as_tensor(ds.scaler.transform(w), dtype=torch.float32))
                                            .double().numpy(), ds.target_names) for w in (X, shifted))
    np.testing.assert_allclose(b - a, np.tile([0.3, 0.2], (8, 1)), atol=1e-5)  # the same move from there
    with pytest.raises(ValueError, match="inputs='polar'"):
        CatMotionPredictor(CFG.window, 12, inputs="polar")
    with pytest.raises(ValueError, match="PredictorTraining.loss='l1'"):
        PredictorTraining(loss="l1")


def test_a_gated_relative_predictor_keeps_a_still_cat_exactly_where_it_is(tmp_path):
    logs = [circling(k, 20.0) for k in range(4)] + [still(k, 20.0) for k in range(6)]
    ds = build_dataset(logs, train=[0, 1, 2, 4, 5, 6, 7], val=[3, 8], holdout=[9], config=CFG)
    model, _ = train_predictor(ds, PredictorTraining(hidden=(16, 16), max_epochs=20, patience=5, seed=3,
                                                     inputs="relative", gate_m=0.05))
    X, y = predict.session_windows(logs, [9], CFG)[0]  # a still cat at a spot no training cat sat on
    with torch.no_grad():
        z = torch.as_tensor(ds.scaler.transform(X), dtype=torch.float32)
        stays = model.heads(z)[1]
        pred = ds.scaler.inverse_transform(model(z).double().numpy(), ds.target_names)
    assert (stays > 0).all()  # the gate says: it stays
    np.testing.assert_allclose(pred, X[:, -1, :2], atol=1e-5)  # so the prediction is its last position
    assert errors_m(pred, y).max() < 1e-5
    Xc, yc = predict.session_windows(logs, [3], CFG)[0]  # a circling cat: the gate lets it move
    with torch.no_grad():
        zc = torch.as_tensor(ds.scaler.transform(Xc), dtype=torch.float32)
        assert (model.heads(zc)[1] <= 0).float().mean() > 0.9
    save_predictor(tmp_path / "g.pt", model, ds)
    loaded = load_predictor(tmp_path / "g.pt")  # the gate and the offsets' scale travel in the file
    assert loaded.model.gate and loaded.model.inputs == "relative"
    with torch.no_grad():
        circling_pred = ds.scaler.inverse_transform(model(zc).double().numpy(), ds.target_names)
    np.testing.assert_allclose(loaded.predict_m(np.concatenate([X, Xc])),
                               np.concatenate([pred, circling_pred]), atol=1e-5)


def test_a_version_1_predictor_file_still_loads():
    p = load_predictor("results/predictor/predictor.pt")  # pinned by dot_vs_predicted_cat-v0
    assert p.model.inputs == "absolute" and p.info["fold"] == 0


def rows(diffs_last, diffs_cv, kinds, cats):
    return [{"session": f"s{i}", "cat": c, "toy": "still" if k == "still" else "circle", "kind": k,
             "predictor": 0.5, "last_position": 0.5 - d, "constant_velocity": 0.5 - e}
            for i, (d, e, k, c) in enumerate(zip(diffs_last, diffs_cv, kinds, cats))]


def test_the_paired_table_is_the_mean_of_per_session_differences_with_a_bootstrap_interval():
    r = rows([-0.1, -0.1, -0.1, 0.2, -0.2], [-0.3, -0.1, -0.2, -0.2, -0.2],
             ["moving", "moving", "moving", "still", "still"], ["a", "a", "b", "b", "c"])
    t = predict.paired_table(r, seed=0)
    lp, cv = t["last_position"], t["constant_velocity"]
    assert list(lp) == ["overall", "still", "moving", "cat a", "cat b", "cat c"]
    assert [lp[g]["n"] for g in lp] == [5, 2, 3, 2, 2, 1]
    assert lp["overall"]["diff_m"] == pytest.approx(-0.06) and lp["overall"]["predictor_m"] == 0.5
    assert lp["overall"]["guess_m"] == pytest.approx(0.56) and lp["overall"]["verdict"] == "not shown"
    assert lp["moving"]["ci95"] == pytest.approx([-0.1, -0.1]) and lp["moving"]["verdict"] == "beats"
    assert lp["still"]["diff_m"] == pytest.approx(0.0) and lp["still"]["ci95"] == pytest.approx([-0.2, 0.2])
    assert lp["cat c"] == {"n": 1, "verdict": "too few sessions"}
    assert cv["overall"]["diff_m"] == pytest.approx(-0.2) and cv["overall"]["verdict"] == "beats"
    lo, hi = cv["overall"]["ci95"]
    assert -0.3 <= lo < -0.2 < hi <= -0.1  # the resampled means of {-0.3, -0.1, -0.2, -0.2, -0.2}
    assert lp["overall"]["claim"].startswith("not shown: the predictor beats the last-position guess")
    assert predict.paired_table(r, seed=0) == t and predict.paired_table(r, seed=1) != t  # seeded
    worse = predict.paired_table(rows([0.1, 0.2, 0.15], [0.1, 0.1, 0.1], ["moving"] * 3, "aaa"))
    assert worse["last_position"]["overall"]["verdict"] == "loses"
    claim = worse["last_position"]["overall"]["claim"]
    assert claim.startswith("the last-position guess beats the predictor (")


def stalker_sets():
    """Two stalking cats to train on and one held out (the population's stand-in)."""
    from catmouse.behaviours.stalking import StalkingCat

    def cat(**kw):
        return lambda config, agent: StalkingCat(config, agent, **kw)
    return {"slow": cat(walk_speed=0.5), "quick": cat(walk_speed=0.9)}, {"calm": cat(crouch_time=1.0)}


def test_the_benchmark_by_cat_writes_the_paired_table_and_is_deterministic(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(predict, "population_sets", stalker_sets)
    argv = ["--cats", "population", "--toys", "circle", "still", "--per-toy", "2", "--holdout-per-toy", "2",
            "--folds", "2", "--max-epochs", "2", "--inputs", "relative", "--loss", "distance"]
    assert predict.main([*argv, "--out", str(tmp_path / "a")]) == 0
    m = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert m["cats"] == {"train": ["slow", "quick"], "holdout": ["calm"]} and m["sessions"] == 12
    assert m["holdout_sessions"] == [f"calm_{t}_seed{s}.csv" for t in ("circle", "still")
                                     for s in (10000, 10001)]
    assert m["training"]["inputs"] == "relative" and m["training"]["loss"] == "distance"
    assert [r["kind"] for r in m["per_session"]] == ["moving", "moving", "still", "still"]
    lp = m["paired"]["last_position"]
    assert set(lp) == {"overall", "still", "moving", "cat calm"} and lp["overall"]["n"] == 4  # (keys sorted)
    diffs = [r["predictor"] - r["last_position"] for r in m["per_session"]]
    assert lp["overall"]["diff_m"] == pytest.approx(np.mean(diffs))
    assert lp["overall"]["verdict"] in ("beats", "loses", "not shown")
    notes = (tmp_path / "a" / "NOTES.md").read_text()
    assert "| overall | 4 |" in notes and "held-out cats: calm" in notes and " ".join(m["command"]) in notes
    assert (tmp_path / "a" / "predictor.png").stat().st_size > 10_000
    assert load_predictor(tmp_path / "a" / "predictor.pt").model.inputs == "relative"
    assert predict.main([*argv, "--out", str(tmp_path / "b")]) == 0
    again = json.loads((tmp_path / "b" / "metrics.json").read_text())
    for key in ("per_session", "paired", "folds", "holdout_error_m"):
        assert again[key] == m[key]
    a, b = (torch.load(tmp_path / d / "predictor.pt", weights_only=True)["state_dict"] for d in "ab")
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_the_benchmark_names_a_bad_training_option_before_recording(tmp_path, capsys):
    with pytest.raises(SystemExit):
        predict.main(["--gate-m", "2", "--out", str(tmp_path / "o")])
    assert "PredictorTraining.gate_m=2.0: must be a number of metres in [0, 1)" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    with pytest.raises(ValueError, match=r"weights must be \(3,\) and \(2,\) positive numbers"):
        train_predictor(SimpleDataset(), weights=(np.ones(3), np.zeros(2)))


class SimpleDataset:
    """Just what train_predictor reads before it checks its weights."""
    train = (torch.zeros(3, CFG.window, 12), torch.zeros(3, 2))
    val = (torch.zeros(2, CFG.window, 12), torch.zeros(2, 2))
    feature_names = CFG.feature_names
    target_names = CFG.feature_names[:2]
    scaler = Scaler(CFG.feature_names).fit(np.stack([np.zeros(12), np.ones(12)]))
