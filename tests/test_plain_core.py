"""The core reads and debugs like plain Python: no code generated at runtime, pymunk through its
public API, tracebacks and profilers that land on the rules' own lines, and the numpy rules that
agree with the float rules."""

from __future__ import annotations

import ast
import math
import re
import sys
import traceback
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from catmouse.core import rules as R
from catmouse.core import rules_numpy as RN
from catmouse.env import parallel_env

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("catmouse", "agents", "benchmarks")
SHIM = ROOT / "catmouse" / "core" / "pymunk_shim.py"
PRIVATE = ("_space", "_locked", "_body", "_bodies", "_shapes", "_handlers", "_bodies_to_check",
           "_removed_shapes", "_add_later", "_remove_later", "_post_step_callbacks")
"""Private attributes of pymunk's Space and Body (read as ``obj._name`` of another object)."""


def _sources():
    for pkg in PACKAGES:
        yield from sorted((ROOT / pkg).rglob("*.py"))


def _code_lines(path):
    """The file's lines with comments and string literals blanked out (a docstring may name exec)."""
    import io
    import tokenize
    text = path.read_text()
    out = []
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type in (tokenize.NAME, tokenize.OP):
            out.append((tok.start[0], tok.string))
    return out


def _findings(path) -> list:
    """exec, eval or compile calls, ``import ast``, and pymunk's private internals in one file."""
    found = []
    toks = _code_lines(path)
    for k, (line, word) in enumerate(toks):
        nxt = toks[k + 1][1] if k + 1 < len(toks) else ""
        prev = toks[k - 1][1] if k else ""
        if word in ("exec", "eval", "compile") and nxt == "(" and prev != ".":
            found.append(f"{line}: {word}(")
        if word == "ast" and prev == "import":
            found.append(f"{line}: import ast")
        if word == "_chipmunk" or (word in PRIVATE and prev == "." and toks[k - 2][1] != "self"):
            found.append(f"{line}: {word}")
    return found


@pytest.mark.parametrize("pkg", PACKAGES)
def test_no_code_generated_at_runtime_and_no_private_pymunk(pkg):
    """Anywhere but the one documented shim, catmouse/core/pymunk_shim.py."""
    found = [f"{path.relative_to(ROOT)}:{f}" for path in sorted((ROOT / pkg).rglob("*.py"))
             for f in _findings(path)
             if path != SHIM]
    assert found == []


def test_the_shim_is_small_and_uses_only_what_it_documents():
    text = SHIM.read_text()
    assert len(text.splitlines()) < 100
    used = {f.split(": ")[1] for f in _findings(SHIM)}
    assert used == {"_chipmunk", "_body", "_space", "_locked", "_bodies_to_check", "_removed_shapes",
                    "_add_later", "_remove_later", "_post_step_callbacks"}


def _twin_spaces():
    """Two identical spaces, a disc pushed into a wall of each, stepped once by pymunk."""
    import pymunk
    out = []
    for _ in range(2):
        space = pymunk.Space()
        wall = pymunk.Segment(space.static_body, (1, -1), (1, 1), 0.05)
        body = pymunk.Body(1.0, float("inf"))
        body.position = (0.7, 0.0)
        disc = pymunk.Circle(body, 0.2)
        space.add(wall, body, disc)
        space.step(0.01)
        out.append((space, body))
    return out


def test_the_shim_step_is_pymunks_step_even_when_a_callback_changes_the_space():
    """A collision callback removes the wall and adds a ball during a tick: pymunk defers both
    to the end of its step, and so does the shim's step (through Space.step(0.0), which chipmunk
    does not step); before and after, both spaces move bit for bit alike."""
    import pymunk
    from catmouse.core import pymunk_shim as shim
    states = []
    for stepper, (space, body) in zip((shim.step, pymunk.Space.step), _twin_spaces()):
        wall = next(s for s in space.shapes if isinstance(s, pymunk.Segment))
        added = []

        def begin(arbiter, sp, data):
            if wall in sp.shapes:
                sp.remove(wall)
                ball = pymunk.Circle(sp.static_body, 0.1, (-2.0, 0.0))
                sp.add(ball)
                added.append(ball)

        space.on_collision(None, None, begin=begin)
        trace = []
        for _ in range(40):
            body.force = (30.0, 0.0)
            stepper(space, 0.01)
            trace.append((*body.position, *body.velocity, len(space.shapes)))
        assert added and wall not in space.shapes and added[0] in space.shapes
        states.append(trace)
    assert states[0] == states[1]


def test_the_shim_step_leaves_pymunk_its_own_bookkeeping():
    """A body added since the last step is pymunk's to check: the shim calls Space.step."""
    import pymunk
    from catmouse.core import pymunk_shim as shim
    space = pymunk.Space()
    bad = pymunk.Body(0.0, 1.0)  # a dynamic body without mass: pymunk's step refuses it
    space.add(bad, pymunk.Circle(bad, 0.1))
    with pytest.raises(AssertionError, match="mass"):
        shim.step(space, 0.01)


def test_the_check_finds_what_it_looks_for(tmp_path):
    """The check above is not vacuous: it flags each pattern, and not the same words in strings,
    comments, method names or an object's own attributes."""
    bad = tmp_path / "bad.py"
    bad.write_text('"exec( in a string"  # eval( in a comment\nx = eval("1")\n'
                   'from pymunk._chipmunk import lib\nimport ast\nc = space._space\nself._space = 1\n'
                   're.compile("x")\nexec(src)\n')
    assert _findings(bad) == ["2: eval(", "3: _chipmunk", "4: import ast", "5: _space", "8: exec("]


@pytest.mark.parametrize("pkg,forbidden", [("catmouse", ("agents", "benchmarks")),
                                           ("agents", ("benchmarks",))])
def test_packages_depend_one_way(pkg, forbidden):
    """catmouse <- agents <- benchmarks: no import back up, not even inside a function."""
    pattern = re.compile(rf"^\s*(from|import)\s+({'|'.join(forbidden)})\b", re.M)
    hits = [f"{p.relative_to(ROOT)}: {m.group(0).strip()}" for p in sorted((ROOT / pkg).rglob("*.py"))
            for m in pattern.finditer(p.read_text())]
    assert hits == []


# --------------------------------------------------------------------------- layers (ARCHITECTURE.md)
LAYERS = {
    "catmouse.data": 0,
    "catmouse.core": 1, "catmouse.render": 1,
    "catmouse.learning": 2,
    "catmouse.behaviours": 3,
    "catmouse.envs": 4,
    "catmouse.tasks": 5,
    "catmouse.wrappers": 6, "catmouse.record": 6, "catmouse.demo": 6, "catmouse.env": 6,
    "catmouse.torchrl": 6, "catmouse.turret": 7,
    "catmouse": 8, "catmouse._moved": 8,
}
"""Each top-level module or folder of catmouse -> its layer, bottom (0) to top, as ARCHITECTURE.md
draws them. An import goes down or sideways (same layer), never up. ``catmouse`` is the package's
``__init__`` (it registers the Gymnasium ids through the wrappers); ``catmouse._moved`` maps the
old paths to the new (by string, for one release)."""
LAZY_ONLY = {("catmouse.turret", "catmouse.envs"): "catmouse.turret.sim_source"}
"""Downward imports allowed only inside a function, and only from the one module named."""


def _module_name(path, root=ROOT):
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path, root=ROOT):
    """(imported catmouse module, line, lazy) for every import in one file, at module level or in a
    function (``from catmouse.core import rules`` imports catmouse.core.rules)."""
    def is_module(name):
        base = root.joinpath(*name.split("."))
        return base.with_suffix(".py").exists() or (base / "__init__.py").exists()

    tree = ast.parse(path.read_text())
    top = set(map(id, tree.body))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names = [f"{node.module}.{a.name}" if is_module(f"{node.module}.{a.name}") else node.module
                     for a in node.names]
        else:
            continue
        for name in names:
            if name == "catmouse" or name.startswith("catmouse."):
                yield name, node.lineno, id(node) not in top


def _layer_of(name):
    """The LAYERS key that holds module `name` (the longest prefix), or None."""
    keys = [k for k in LAYERS if name == k or name.startswith(k + ".")]
    return max(keys, key=len) if keys else None


def _wrong_way(root=ROOT):
    """Every import under root/catmouse that goes up LAYERS, or breaks a LAZY_ONLY rule."""
    bad = []
    for path in sorted((root / "catmouse").rglob("*.py")):
        module = _module_name(path, root)
        here = _layer_of(module)
        for name, line, lazy in _imports(path, root):
            there = _layer_of(name)
            where = f"{path.relative_to(root)}:{line}: {name}"
            if there is None:
                bad.append(f"{where} (not a module LAYERS places)")
            elif LAYERS[there] > LAYERS[here]:
                bad.append(f"{where} ({here} is layer {LAYERS[here]}, {there} layer {LAYERS[there]})")
            elif (here, there) in LAZY_ONLY and not (lazy and module == LAZY_ONLY[here, there]):
                bad.append(f"{where} (only {LAZY_ONLY[here, there]} may import {there}, inside a function)")
    return bad


def test_every_top_level_module_and_folder_of_catmouse_has_a_layer():
    """A new module or folder of catmouse must be placed in LAYERS (and in ARCHITECTURE.md)."""
    found = {f"catmouse.{p.stem}" for p in (ROOT / "catmouse").glob("*.py") if p.stem != "__init__"}
    found |= {f"catmouse.{p.name}" for p in (ROOT / "catmouse").iterdir() if (p / "__init__.py").exists()}
    assert sorted(found - set(LAYERS)) == []
    assert sorted(set(LAYERS) - found - {"catmouse"}) == []


def test_imports_go_down_the_layers():
    """Every import inside catmouse, module-level or lazy, goes down or sideways in LAYERS."""
    assert _wrong_way() == []


def test_the_layer_check_finds_what_it_looks_for(tmp_path):
    """Not vacuous: the core importing an env lazily, the turret importing the env at module level,
    and a module no layer holds are each found; a lazy import of the env from sim_source is not."""
    for rel, text in (("catmouse/core/x.py", "def f():\n    from catmouse.envs import single\n"),
                      ("catmouse/turret/y.py", "import catmouse.envs.single\n"),
                      ("catmouse/turret/sim_source.py", "def f():\n    import catmouse.envs.single\n"),
                      ("catmouse/tasks.py", "from catmouse import nowhere\n"),
                      ("catmouse/envs/__init__.py", ""), ("catmouse/envs/single.py", "")):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    assert [b.split(" (")[0] for b in _wrong_way(tmp_path)] == [
        "catmouse/core/x.py:2: catmouse.envs.single", "catmouse/tasks.py:1: catmouse",
        "catmouse/turret/y.py:1: catmouse.envs.single"]


def test_architecture_md_names_every_layer():
    text = (ROOT / "ARCHITECTURE.md").read_text()
    for key in LAYERS:
        if key not in ("catmouse", "catmouse._moved"):
            shown = key.replace(".", "/") + ("/" if (ROOT.joinpath(*key.split(".")) / "__init__.py").exists()
                                             else ".py")
            assert shown in text, shown


def test_a_traceback_from_a_rule_inside_step_names_rules_py():
    env = parallel_env()
    env.reset(seed=0)
    env.world.heading[0] = "north"  # a bad value that only the rule trips over
    with pytest.raises(TypeError) as info:
        env.step({a: 4 for a in env.agents})
    frames = traceback.extract_tb(info.value.__traceback__)
    last = frames[-1]
    assert Path(last.filename) == ROOT / "catmouse" / "core" / "rules.py" and last.name == "cat_rules"
    assert "heading" in last.line  # the source line is shown, not "<generated>"
    assert [f.name for f in frames[-3:]] == ["step", "advance", "cat_rules"]


def test_a_profiler_sees_the_rules_run_from_step():
    """What a breakpoint or coverage relies on: the rules' own code objects run inside env.step."""
    env = parallel_env(action_mode="continuous", toy="dot", obs_mode="playmeow", rewards="playmeow")
    env.reset(seed=1)
    seen = set()

    def prof(frame, event, arg):
        if event == "call":
            seen.add(frame.f_code)

    sys.setprofile(prof)
    try:
        env.step({a: np.zeros(2, np.float32) for a in env.agents})
    finally:
        sys.setprofile(None)
    for fn in (R.cat_rules, R.advance, R.commands, R.control_force,
               R.target_velocity_continuous, R.clip_norm):
        assert fn.__code__ in seen, fn.__name__


def test_monkeypatching_a_rule_changes_what_step_does(monkeypatch):
    env = parallel_env(layout="empty", max_cycles=10)
    env.reset(seed=2)
    calls = []
    original = R.cat_rules

    def spy(*args):
        out = original(*args)
        calls.append(out)
        return out._replace(tired=True)

    monkeypatch.setattr(R, "cat_rules", spy)
    _, _, term, _, info = env.step({a: 4 for a in env.agents})
    assert len(calls) == 1 and term["cat_0"] and info["cat_0"]["end_reason"] == "cat_tired"


# --------------------------------------------------------------------------- numpy rules
FLOATS = st.floats(-4.0, 4.0, allow_nan=False)


def _params(dot):
    kw = dict(toy="dot", action_mode="continuous") if dot else {}
    return parallel_env(**kw).params


PARAMS = {False: _params(False), True: _params(True)}

def _margins(p, a, one):
    """How far each continuous quantity that a decision of cat_rules compares is from its
    threshold (with the float rules' own heading)."""
    dx, dy = a["tx"] - a["x"], a["ty"] - a["y"]
    d = math.hypot(dx, dy)
    speed = math.hypot(a["vx"], a["vy"])
    inv = 1.0 / max(d, 1e-9)
    h = one.heading
    out = [max(abs(dx), abs(dy)) - p.proximity_cell, d - p.catch_distance, d - p.engaged_distance,
           speed - p.sedentary_speed, one.tiredness - p.threshold, a["interest"] - p.abandon_below,
           a["interest"] - p.interested_above, d - 1e-9,
           (math.cos(h) * dx + math.sin(h) * dy) * inv - p.facing_cos,
           (a["vx"] * dx + a["vy"] * dy) * inv - p.approach_speed]
    if p.dot:
        out.append(math.hypot(a["tx"] - a["x"] - p.cat_radius * math.cos(h),
                              a["ty"] - a["y"] - p.cat_radius * math.sin(h)) - p.head_keep_out)
    return out


@settings(max_examples=300, deadline=None)
@given(h=FLOATS, x=FLOATS, y=FLOATS, tx=FLOATS, ty=FLOATS, vx=FLOATS, vy=FLOATS,
       tiredness=st.floats(0, 60), since=st.floats(0, 10), interest=st.floats(0, 1),
       level_zero=st.booleans(), dot=st.booleans(), n=st.integers(1, 4))
def test_numpy_cat_rules_agree_with_the_float_rules(h, x, y, tx, ty, vx, vy, tiredness, since, interest,
                                                    level_zero, dot, n):
    p = PARAMS[dot]
    args = dict(heading=h, tiredness=tiredness, since_engaged=since, interest=interest, x=x, y=y, vx=vx,
                vy=vy, level_zero=level_zero, tx=tx, ty=ty)
    one = R.cat_rules(p, **args)
    # on a threshold itself the last bit of numpy's hypot or cos may decide either way
    assume(all(abs(m) > 1e-9 for m in _margins(p, args, one)))
    many = RN.cat_rules(p, **{k: np.full(n, v) for k, v in args.items()})
    for name, want in one._asdict().items():
        got = np.asarray(getattr(many, name))
        assert got.shape == (n,)
        if name == "heading":  # an angle: compare on the circle
            assert np.allclose(np.cos(got), math.cos(want), atol=1e-9)
            assert np.allclose(np.sin(got), math.sin(want), atol=1e-9)
        elif isinstance(want, float):
            assert np.allclose(got, want, rtol=1e-12, atol=1e-12), name
        else:
            assert np.all(got == want), name


def test_numpy_rules_agree_with_the_float_rules_on_many_random_cats():
    """A batch of 20,000 cats in one call against 20,000 calls of the float rules."""
    rng = np.random.default_rng(0)
    n = 20_000
    for dot in (False, True):
        p = PARAMS[dot]
        a = dict(heading=rng.uniform(-4, 4, n), tiredness=rng.uniform(0, 60, n),
                 since_engaged=rng.uniform(0, 5, n), interest=rng.uniform(0, 1, n), x=rng.uniform(0, 4, n),
                 y=rng.uniform(0, 3, n), vx=rng.choice([0.0, 0.01, 1.0], n) * rng.uniform(-3, 3, n),
                 vy=rng.choice([0.0, 0.01, 1.0], n) * rng.uniform(-3, 3, n), level_zero=rng.random(n) < 0.3)
        a["tx"] = a["x"] + rng.choice([0.1, 0.5, 2.0], n) * rng.uniform(-1, 1, n)
        a["ty"] = a["y"] + rng.choice([0.1, 0.5, 2.0], n) * rng.uniform(-1, 1, n)
        many = RN.cat_rules(p, **a)
        mismatches = 0
        for k in range(n):
            one = R.cat_rules(p, **{key: (bool(v[k]) if key == "level_zero" else float(v[k]))
                                    for key, v in a.items()})
            for name, want in one._asdict().items():
                got = getattr(many, name)[k]
                if isinstance(want, float):
                    assert got == pytest.approx(want, rel=1e-12, abs=1e-12), (name, k)
                else:
                    mismatches += bool(got) != want
        assert mismatches == 0
        assert many.caught.any() and many.near.any() and many.engaged.any() and many.sedentary.any()
        assert many.head_hit.any() == dot


@settings(max_examples=200, deadline=None)
@given(vx=FLOATS, vy=FLOATS, tx=FLOATS, ty=FLOATS, ax=st.floats(-1, 1), ay=st.floats(-1, 1),
       lx=st.integers(-2, 2), ly=st.integers(-2, 2), k=st.integers(0, 8))
def test_numpy_actions_to_forces_agree_with_the_float_rules(vx, vy, tx, ty, ax, ay, lx, ly, k):
    dx, dy = RN.ACTION_DELTAS[k]
    assert (int(RN.next_level(np.array(lx), dx)), int(RN.next_level(np.array(ly), dy))) == (
        R.next_level(lx, R.DISCRETE_ACTIONS[k][0]), R.next_level(ly, R.DISCRETE_ACTIONS[k][1]))
    for got, want in ((RN.target_velocity_discrete(np.array([lx]), np.array([ly]), 1.5),
                       R.target_velocity_discrete(lx, ly, 1.5)),
                      (RN.target_velocity_continuous(np.array([ax]), np.array([ay]), 4.0),
                       R.target_velocity_continuous(ax, ay, 4.0)),
                      (RN.control_force(np.array([vx]), np.array([vy]), tx, ty, 0.1, 12.0, 4.0),
                       R.control_force(vx, vy, tx, ty, 0.1, 12.0, 4.0))):
        assert np.allclose(np.ravel(got), want, rtol=1e-12, atol=1e-12)


def test_numpy_terms_and_sedentary_agree_with_the_float_rules():
    keys = ("alive", "proximity", "sedentary", "bump")
    flags = {"alive": 1, "proximity": np.array([True, False]),
             "sedentary": np.array([False, True]), "bump": 0}
    samples = np.array([[5.0, -8.0, -5.0, -0.0], [4.0, 7.0, -6.0, 1.0]])
    got = RN.gaussian_terms(keys, flags, samples)
    for row in range(2):
        want = R.gaussian_terms(keys, {k: (v[row] if isinstance(v, np.ndarray) else v)
                                       for k, v in flags.items()},
                                samples[row].tolist())
        assert {k: float(v[row]) for k, v in got.items()} == want
    assert str(got["bump"][0]) == "0.0"  # never -0.0
    speeds = np.array([0.0, 0.04, 0.06, 1.0])
    zero = np.array([False, False, True, False])
    assert RN.sedentary(speeds, zero, 0.05).tolist() == [R.sedentary(s, z, 0.05)
                                                         for s, z in zip(speeds, zero)]
    assert RN.appropriate_distance(np.array([0.1, 0.5, 1.5]), 0.2, 1.0).tolist() == [False, True, False]
