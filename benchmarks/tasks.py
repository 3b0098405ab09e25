"""Named, versioned benchmark tasks: a fixed env config, who learns, and who is scripted.

A task never changes once published: a different config is a new version (``-v1``). The runner
records the task's full env config in every run's ``config.json``.

| task | env | learners | scripted | what it reproduces |
|---|---|---|---|---|
| ``cat_and_mouse-v0`` | discrete actions, toy ``mouse``, kinematic observations, ``cat_and_mouse`` rewards, ``random`` furniture, ``end_on_bump=True`` | ``cat_0``, ``mouse_0`` | – | Game of Cat and Mouse §3–4: both agents learn at once |
| ``toy_vs_stalker-v0`` | as above but ``end_on_bump=False`` (a bump costs reward but the session goes on) and the toy's rewards :data:`TOY_VS_STALKER_TOY` | ``mouse_0`` | ``cat_0``: ``stalker`` | a toy that keeps a stalking cat playing |
| ``playmeow_dot-v0`` | continuous actions, toy ``dot``, ``playmeow`` observations (window 10) and rewards, ``living_room`` | ``mouse_0`` | ``cat_0``: ``stalker`` | PlayMeow's laser dot against a simulated cat |

All three keep the env's defaults otherwise: a 4 × 3 m room, 10 Hz decisions on 50 Hz physics,
``max_cycles=1000`` (100 s). Episode ``k`` of a training run with seed ``s`` resets the env with
:func:`train_env_seed` ``(s, k)``; the final evaluation uses :func:`eval_env_seeds` ``(s, n)``,
a disjoint range (held out: no training episode ever sees those layouts and spawn points).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from catmouse.config import CAT_AND_MOUSE_MOUSE, EnvConfig, Gaussian, RewardConfig, make_config

TRAIN_SEED_STRIDE = 1_000_000
"""Training episode k of seed s uses env seed s * TRAIN_SEED_STRIDE + k (k < TRAIN_SEED_STRIDE)."""
EVAL_SEED_BASE = 2_000_000_000
"""Evaluation episode i of seed s uses env seed EVAL_SEED_BASE + s * 1000 + i: never a training seed."""


def train_env_seed(seed: int, episode: int) -> int:
    if episode >= TRAIN_SEED_STRIDE:
        raise ValueError(f"episode={episode}: at most {TRAIN_SEED_STRIDE} training episodes per run")
    return seed * TRAIN_SEED_STRIDE + episode


def eval_env_seeds(seed: int, n: int) -> list:
    if n > 1000:
        raise ValueError(f"eval episodes={n}: at most 1000")
    return [EVAL_SEED_BASE + seed * 1000 + i for i in range(n)]


@dataclass(frozen=True)
class Task:
    """A benchmark task. `env` holds ``catmouse.env.parallel_env`` overrides."""

    name: str
    """``<name>-v<version>``."""
    description: str
    env: dict
    """Overrides of ``catmouse.env.parallel_env``: the whole env config, fixed."""
    learners: tuple
    """Agents the algorithm controls and trains."""
    scripted: dict = field(default_factory=dict)
    """Agent -> (behaviour name in ``catmouse.behaviours``, params) for agents that follow a script."""
    steps: int = 1_000_000
    """Default training budget in env steps (the runner's ``--steps``)."""
    eval_episodes: int = 30
    """Episodes of the final evaluation, on held-out env seeds."""

    @property
    def config(self) -> EnvConfig:
        return make_config(**self.env)

    def make_env(self):
        from catmouse.env import parallel_env
        return parallel_env(**self.env)

    def make_stepper(self, env, extra_scripted: dict | None = None):
        """What the learner steps: the env itself, or a ``ScriptedDriver`` that fills in the
        scripted agents' actions (the task's and `extra_scripted`, agent -> (name, params))."""
        scripted = dict(self.scripted)
        scripted.update(extra_scripted or {})
        if not scripted:
            return env
        try:
            from catmouse.behaviours import SCRIPTED_CATS, SCRIPTED_TOYS, ScriptedDriver
        except ImportError as e:
            raise RuntimeError(f"task {self.name} needs catmouse.behaviours (scripted agents "
                               f"{sorted(scripted)}): {e}") from None
        policies = {}
        for agent, (name, params) in scripted.items():
            table = SCRIPTED_TOYS if agent.startswith("mouse") else SCRIPTED_CATS
            if name not in table:
                raise ValueError(f"task {self.name}: scripted {agent}={name!r} is not one of {sorted(table)}")
            policies[agent] = table[name](env.config, agent, **params)
        return ScriptedDriver(env, policies)

    def describe(self) -> dict:
        """What defines the task's results, as recorded in ``config.json`` (the full env config
        is added by the runner)."""
        return {"name": self.name, "env_overrides": self.env, "learners": list(self.learners),
                "scripted": {a: {"behaviour": n, "params": p} for a, (n, p) in self.scripted.items()}}


TOY_VS_STALKER_TOY = dict(CAT_AND_MOUSE_MOUSE, alive=Gaussian(5.0, 1.0), proximity=Gaussian(0.0, 0.0))
"""The toy's rewards on ``toy_vs_stalker-v0``: Game of Cat and Mouse's mouse terms (sedentary
N(−10, 5), bump N(−5, 1)) with two changes. No proximity reward: the paper pays the mouse N(5, 2)
for staying within 0.4 m of the cat, but a stalking cat pounces from 0.6 m, so that term pays the
toy for being caught. And the cat's alive reward, N(5, 1) a step, instead of the mouse's N(1, 0.5):
with the mouse's, a toy that still bumps and stops now and then earns less than nothing per step,
and both tabular learners then learn to end the session early (get caught). With N(5, 1) every
step the session lasts is worth more than those penalties, so the return tracks the duration."""

_GAME = dict(action_mode="discrete", toy="mouse", obs_mode="kinematic", rewards="cat_and_mouse",
             layout="random")

TASKS = {t.name: t for t in (
    Task("cat_and_mouse-v0",
         "Game of Cat and Mouse: cat and toy mouse both learn, discrete velocity-level actions, Gaussian "
         "rewards, random furniture, a bump ends the session.",
         env=dict(_GAME, end_on_bump=True), learners=("cat_0", "mouse_0"), steps=2_000_000),
    Task("toy_vs_stalker-v0",
         "The toy mouse learns to keep a scripted stalking cat playing (its interest model decides when "
         "it walks away): +N(5, 1) a step, no proximity reward, bumps and standing still cost reward, a "
         "bump does not end the session.",
         env=dict(_GAME, end_on_bump=False, rewards=RewardConfig(name="toy_vs_stalker", toy=TOY_VS_STALKER_TOY)),
         learners=("mouse_0",), scripted={"cat_0": ("stalker", {})}, steps=600_000, eval_episodes=50),
    Task("playmeow_dot-v0",
         "PlayMeow: a laser dot with continuous actions, PlayMeow observations (window 10) and rewards, "
         "in the living room, against a scripted stalking cat.",
         env=dict(action_mode="continuous", toy="dot", obs_mode="playmeow", rewards="playmeow", window=10,
                  layout="living_room"),
         learners=("mouse_0",), scripted={"cat_0": ("stalker", {})}, steps=1_000_000),
)}


def get_task(name: str) -> Task:
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; known tasks: {', '.join(TASKS)}")
    return TASKS[name]
