"""Without the 'rl' extra (no torch, torchrl, tensordict) the env, the tasks, the single-learner
Gymnasium ids and the tabular runner work, and the torch-only modules say which extra they need.

Each check runs in a subprocess whose ``sys.meta_path`` refuses torch, torchrl and tensordict, as
an install without the extra would."""

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import catmouse  # noqa: F401  registers the catmouse/<task> ids
from catmouse.core.extras import install_hint
from catmouse.wrappers.registration import MULTI_LEARNER_IDS, MultiLearnerTaskError

ROOT = Path(__file__).resolve().parents[1]

BLOCK = '''
import sys
class _NoTorch:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in ("torch", "torchrl", "tensordict"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, _NoTorch())
for m in [m for m in sys.modules if m.partition(".")[0] in ("torch", "torchrl", "tensordict")]:
    del sys.modules[m]
'''


def _run(code: str, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", BLOCK + code, *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def test_the_env_tasks_and_gym_ids_need_no_torch():
    r = _run('''
import numpy as np
import catmouse.env, catmouse.tasks, gymnasium as gym
env = catmouse.env.parallel_env()
obs, infos = env.reset(seed=0)
rng = np.random.default_rng(0)
steps = 0
while env.agents and steps < 200:
    obs, *_ = env.step({a: int(rng.integers(env.action_space(a).n)) for a in env.agents})
    steps += 1
g = gym.make("catmouse/toy_vs_stalker-v0")
g.reset(seed=0)
g.step(g.action_space.sample())
try:
    import catmouse.torchrl
except ImportError as e:
    print("IMPORTERROR", e)
assert "torch" not in sys.modules
print("OK", steps)
''')
    assert r.returncode == 0, r.stderr[-2000:]
    assert "OK" in r.stdout
    assert (f"IMPORTERROR catmouse.wrappers.torchrl needs torch, which the 'rl' extra installs: "
            f"{install_hint('rl')}" in r.stdout), r.stdout


@pytest.mark.parametrize("module", ["catmouse.learning.predictor", "agents.ppo", "agents.dqn", "agents.bc"])
def test_a_torch_module_names_the_rl_extra(module):
    r = _run(f"import {module}")
    assert r.returncode != 0
    assert "ModuleNotFoundError" in r.stderr and "the 'rl' extra installs" in r.stderr, r.stderr[-2000:]


def test_the_tabular_quick_start_needs_no_torch(tmp_path):
    r = _run('''
import runpy
sys.argv = ["benchmarks.run", *sys.argv[1:]]
runpy.run_module("benchmarks.run", run_name="__main__")
''', "--algo", "qlearning", "--task", "cat_and_mouse-v0", "--steps", "2000", "--eval-episodes", "2",
             "--out", str(tmp_path / "qs"))
    assert r.returncode == 0, r.stderr[-2000:]
    assert "eval duration" in r.stdout, r.stdout[-2000:]


@pytest.mark.filterwarnings("ignore:.*is out of date:DeprecationWarning")  # gymnasium: v0 beside a v1 id
@pytest.mark.parametrize("env_id", sorted(MULTI_LEARNER_IDS))
def test_gym_make_of_a_two_learner_task_says_where_it_lives(env_id):
    task = MULTI_LEARNER_IDS[env_id]
    with pytest.raises(MultiLearnerTaskError) as e:
        gym.make(env_id)
    msg = str(e.value)
    assert "2 learners" in msg and "PettingZoo/TorchRL" in msg
    assert (f"catmouse.tasks.get_task({task!r}).make_env()" in msg
            and f"catmouse.torchrl.make_env({task!r}" in msg)
    assert "catmouse/toy_vs_stalker-v0" in msg


def test_the_calls_the_two_learner_error_names_exist():
    from catmouse.tasks import get_task
    env = get_task("cat_and_mouse-v0").make_env()
    assert sorted(env.possible_agents) == ["cat_0", "mouse_0"]


def test_the_install_hint_works_from_the_registry_and_a_clone():
    assert install_hint("turret") == ("pip install 'catmouse-bench[turret]' "
                                      "(from a clone: pip install -e '.[turret]')")


def test_a_deep_learner_without_torch_is_a_usage_error_naming_the_extra(tmp_path):
    r = _run("import sys\nfrom benchmarks.run import main\nraise SystemExit(main(sys.argv[1:]))",
             "--algo", "ppo", "--task", "playmeow_dot-v1", "--steps", "100", "--out", str(tmp_path))
    assert r.returncode == 2, r.stderr[-2000:]
    assert "error: --algo ppo: agents.ppo needs torch, which the 'rl' extra installs" in r.stderr
    assert "Traceback" not in r.stderr and not any(tmp_path.iterdir())
