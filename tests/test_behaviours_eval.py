"""benchmarks.eval_scripted end to end on a tiny budget."""

import json

from benchmarks.eval_scripted import main


def test_eval_scripted_writes_the_table(tmp_path):
    res = main(["--episodes", "3", "--workers", "1", "--cats", "chaser", "stalker", "--toys", "still",
                "run_away", "--out", str(tmp_path)])
    data = json.loads((tmp_path / "scripted_mouse_discrete.json").read_text())
    md = (tmp_path / "scripted_mouse_discrete.md").read_text()
    assert data["command"].startswith("python -m benchmarks.eval_scripted --episodes 3")
    assert data["command"] in md
    assert [(p["cat"], p["toy"]) for p in data["pairs"]] == [("chaser", "still"), ("chaser", "run_away"),
                                                            ("stalker", "still"), ("stalker", "run_away")]
    by = {(p["cat"], p["toy"]): p["summary"] for p in data["pairs"]}
    assert by["chaser", "still"]["catch_rate"] >= 2 / 3
    assert by["stalker", "still"]["end_reasons"]["abandoned"] == 3
    s = by["stalker", "still"]
    assert s["duration_ci95"][0] <= s["duration_s"] <= s["duration_ci95"][1]
    assert all(len(p["episodes"]) == 3 for p in data["pairs"])
    assert [e["seed"] for e in data["pairs"][0]["episodes"]] == [0, 1, 2]
    assert res["pairs"][0]["summary"] == data["pairs"][0]["summary"]
    assert "| chaser | still |" in md


def test_eval_scripted_refuses_the_reference_folder_unasked(capsys):
    import pytest
    from benchmarks.io import REFERENCE
    with pytest.raises(SystemExit):
        main(["--episodes", "1", "--out", str(REFERENCE / "scripted")])
    assert "--reference" in capsys.readouterr().err


def test_the_default_cats_are_every_scripted_cat_that_builds_from_its_name():
    from benchmarks.eval_scripted import DEFAULT_CATS, NEEDS_PARAMETERS
    from catmouse.behaviours import SCRIPTED_CATS
    from catmouse.core.config import make_config
    assert sorted(DEFAULT_CATS + NEEDS_PARAMETERS) == sorted(SCRIPTED_CATS)
    cfg = make_config()
    for name in DEFAULT_CATS:
        SCRIPTED_CATS[name](cfg, "cat_0")
    for name in NEEDS_PARAMETERS:
        try:
            SCRIPTED_CATS[name](cfg, "cat_0")
        except ValueError:
            continue
        raise AssertionError(f"{name} builds without parameters: it belongs in DEFAULT_CATS")
