"""The cat-motion predictor (catmouse.learning.predictor), PredictedCat and python -m benchmarks.predict."""

import json
import math

import numpy as np
import pytest
import torch

from benchmarks import predict
from catmouse.behaviours import ScriptedDriver, StillToy
from catmouse.behaviours.predicted import PredictedCat
from catmouse.data import ProcessingConfig, SessionLog, build_dataset
from catmouse.env import parallel_env
from catmouse.learning.predictor import (CatMotionPredictor, PredictorTraining, errors_m, guesses, load_predictor,
                                save_predictor, train_predictor)

META = {"rates": {"physics_hz": 50, "control_hz": 10}, "room": {"width": 4.0, "height": 3.0, "furniture": []}}
CFG = ProcessingConfig(toy="mouse_0")
SMALL = PredictorTraining(hidden=(32, 32), max_epochs=40, patience=5, seed=3)


def circling(k, seconds=40.0):
    """A cat circling at its own speed and radius (curved paths: constant velocity overshoots), a still dot."""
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
    assert predict.main(["--toys", "circle", "run_away", "--per-toy", "3", "--folds", "2", "--max-epochs", "2",
                         "--out", str(out)]) == 0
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
    record_demonstrations(tmp_path / "short", expert="circle", seeds=[0, 1, 2, 3], max_seconds=1.0, realtime=False)
    assert predict.main(["--sessions", str(tmp_path / "short"), "--folds", "2", "--out", str(tmp_path / "o")]) == 2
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
