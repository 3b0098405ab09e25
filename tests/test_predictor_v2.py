"""The predictor's options of results/predictor_v2 (issue 24): the shrink factor, folds by cat, kept
sessions; and predictor_v1 still loads and gives its numbers."""

import json
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from benchmarks import predict
from catmouse.data import ProcessingConfig, build_dataset
from catmouse.learning.predictor import (SHRINK_GRID, CatMotionPredictor, PredictorTraining, errors_m,
                                         fit_shrink, load_predictor, save_predictor, train_predictor,
                                         with_shrink)
from tests.test_predictor import CFG, circling, still, stalker_sets

TINY = PredictorTraining(hidden=(16, 16), max_epochs=15, patience=5, seed=3, inputs="relative")


@pytest.fixture(scope="module")
def circling_model():
    logs = [circling(k, 20.0) for k in range(6)] + [still(k, 20.0) for k in range(3)]
    ds = build_dataset(logs, train=[0, 1, 2, 3], val=[4, 5], holdout=[6, 7, 8], config=CFG)
    model, _ = train_predictor(ds, TINY)
    return logs, ds, model


def half(ds):
    return ds.scaler._centre_half(ds.target_names)[1]


def test_the_shrink_factor_is_the_grid_point_of_least_mean_distance(circling_model):
    logs, ds, model = circling_model
    Xc, yc = ds.val  # circling cats the network has learned to follow: its moves help
    s = fit_shrink(model, Xc, yc, half(ds))
    assert 0.5 < s <= 1 and s in SHRINK_GRID
    with torch.no_grad():
        move = model(Xc) - Xc[:, -1, :2]
        cost = [float(torch.hypot(*((Xc[:, -1, :2] + float(g) * move - yc) * torch.as_tensor(half(ds))).T)
                      .mean()) for g in SHRINK_GRID]
    assert cost[int(np.where(SHRINK_GRID == s)[0][0])] == pytest.approx(min(cost))  # the least
    Xs, ys = ds.holdout  # sitting cats (and the network moves them a little): every move hurts
    assert fit_shrink(model, Xs, ys, half(ds)) == 0.0
    shrunk = with_shrink(model, 0.0)
    with torch.no_grad():
        np.testing.assert_array_equal(shrunk(Xs).numpy(), Xs[:, -1, :2].numpy())  # the last position
        np.testing.assert_allclose(with_shrink(model, 1.0)(Xc).numpy(), model(Xc).numpy(), atol=1e-6)
    with pytest.raises(ValueError, match="already"):
        fit_shrink(shrunk, Xs, ys, half(ds))
    with pytest.raises(ValueError, match=r"CatMotionPredictor.shrink=1.5"):
        CatMotionPredictor(CFG.window, 12, shrink=1.5)
    with pytest.raises(ValueError, match=r"PredictorTraining.shrink=1"):
        PredictorTraining(shrink=1)


def test_training_with_shrink_fits_it_on_the_validation_windows_and_the_file_carries_it(tmp_path,
                                                                                        circling_model):
    logs, ds, model = circling_model
    trained, hist = train_predictor(ds, PredictorTraining(**{**TINY.__dict__, "shrink": True}))
    s = hist[-1]["shrink"]
    assert float(trained.shrink) == s == fit_shrink(model, *ds.val, half(ds))  # same network, then fit
    save_predictor(tmp_path / "s.pt", trained, ds)
    blob = torch.load(tmp_path / "s.pt", weights_only=True)
    assert blob["version"] == 3 and blob["shrink"] == s
    loaded = load_predictor(tmp_path / "s.pt")
    X = ds.scaler.inverse_transform(ds.holdout[0].double().numpy())
    with torch.no_grad():
        want = ds.scaler.inverse_transform(trained(ds.holdout[0]).double().numpy(), ds.target_names)
    np.testing.assert_allclose(loaded.predict_m(X), want, atol=1e-5)
    save_predictor(tmp_path / "p.pt", model, ds)  # without a factor: the version-2 file of before
    blob = torch.load(tmp_path / "p.pt", weights_only=True)
    assert blob["version"] == 2 and "shrink" not in blob and "shrink" not in blob["state_dict"]


def test_predictor_v1_still_gives_its_per_session_numbers():
    m = json.loads(open("results/predictor_v1/metrics.json").read())
    p = load_predictor("results/predictor_v1/predictor.pt")
    assert not p.model.has_shrink
    want = next(r for r in m["per_session"] if r["session"] == "Miso_still_seed10000.csv")
    _, held = predict.population_sets()
    with tempfile.TemporaryDirectory() as tmp:  # the same session, recorded again
        (log,) = predict.record_sessions("playmeow_dot-v1", ["still"], 1, Path(tmp), {"Miso": held["Miso"]},
                                         predict.HOLDOUT_SEED)
    cfg = ProcessingConfig(toy="mouse_0")
    windows = predict.session_windows([log], [0], cfg)
    ds = SimpleNamespace(scaler=p.scaler, target_names=cfg.feature_names[:2])
    got = predict.per_session_errors(p.model, ds, windows, cfg)
    assert len(windows[0][0]) == want["windows"]
    for name in ("predictor", "last_position", "constant_velocity"):
        assert got[name][0] == pytest.approx(want[name], abs=1e-9)


def test_folds_by_cat_validate_on_cats_never_trained_on():
    infos = [{"cat": c} for c in "aabbccddee"]
    folds = predict.cross_folds(list(range(10)), infos, 3, seed=0, by="cat")
    assert len(folds) == 3 and sorted(i for _, va in folds for i in va) == list(range(10))
    for tr, va in folds:
        assert not {infos[i]["cat"] for i in tr} & {infos[i]["cat"] for i in va}
        assert sorted(tr + va) == list(range(10))
    by_session = predict.cross_folds(list(range(10)), infos, 3, 0)
    assert by_session == predict.kfold_by_session(list(range(10)), 3, 0)  # the default, as before
    with pytest.raises(ValueError, match="--folds 6 by cat: needs 2 to 5"):
        predict.cross_folds(list(range(10)), infos, 6, 0, by="cat")


def test_kept_sessions_read_back_and_the_shrunk_model_by_cat_folds(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(predict, "population_sets", stalker_sets)
    argv = ["--cats", "population", "--toys", "circle", "still", "--per-toy", "2", "--holdout-per-toy", "1",
            "--folds", "2", "--max-epochs", "2", "--inputs", "relative", "--loss", "distance", "--shrink",
            "--fold-by", "cat", "--threads", "1"]
    kept = tmp_path / "sessions"
    monkeypatch.setattr(torch, "set_num_threads", lambda n: asked.append(n))  # leave this process alone
    asked = []
    assert predict.main([*argv, "--keep-sessions", str(kept), "--out", str(tmp_path / "a")]) == 0
    assert sorted(p.name for p in kept.glob("*.csv")) == sorted(
        f"{c}_{t}_seed{s}.csv" for c, seeds in (("slow", (0, 1)), ("quick", (0, 1)), ("calm", (10000,)))
        for t in ("circle", "still") for s in seeds)
    a = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert asked == [1]
    assert a["training"]["shrink"] and a["training"]["fold_by"] == "cat"
    assert [f["train_sessions"] for f in a["folds"]] == [4, 4]  # one cat's sessions each
    assert all(0 <= f["shrink"] <= 1 for f in a["folds"])
    assert "the displacement shrunk by" in (tmp_path / "a" / "NOTES.md").read_text()
    assert load_predictor(tmp_path / "a" / "predictor.pt").model.has_shrink
    assert predict.main([*argv, "--sessions", str(kept), "--out", str(tmp_path / "b")]) == 0
    b = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert sorted(b["holdout_sessions"]) == sorted(a["holdout_sessions"])
    by_name = {r["session"]: r for r in a["per_session"]}
    for r in b["per_session"]:  # the same sessions, read back: the guesses' errors are the same
        assert r["last_position"] == by_name[r["session"]]["last_position"]
        assert r["constant_velocity"] == by_name[r["session"]]["constant_velocity"]
    for bad in (["--keep-sessions", str(kept)], ["--threads", "0"],
                ["--keep-sessions", str(tmp_path / "k"), "--sessions", str(kept)]):
        with pytest.raises(SystemExit):
            predict.main([*argv, *bad, "--out", str(tmp_path / "c")])
        assert bad[0] in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_the_report_reads_the_newest_predictor_folder(tmp_path):
    from benchmarks.report import newest_predictor
    assert newest_predictor(tmp_path) == "predictor_v1"  # none yet: the first
    for name in ("predictor_v1", "predictor_v2", "predictor_v10", "predictor_vx", "predictor_v11"):
        (tmp_path / name).mkdir()
    for name in ("predictor_v1", "predictor_v2", "predictor_v10", "predictor_vx"):
        (tmp_path / name / "metrics.json").write_text("{}")
    assert newest_predictor(tmp_path) == "predictor_v10"  # by number, not by name; v11 has no metrics


def test_predictor_v2_is_the_shrunk_model_of_its_best_fold():
    m = json.loads(open("results/predictor_v2/metrics.json").read())
    p = load_predictor("results/predictor_v2/predictor.pt")
    best = m["folds"][m["best_fold"]]
    assert p.model.shrink == best["shrink"] and p.model.gate and p.model.inputs == "relative"
    assert p.info["fold"] == m["best_fold"] and p.info["command"] == m["command"]
    assert m["best_fold"] == min(m["folds"], key=lambda f: f["val_loss"])["fold"]
