"""Named, versioned tasks: a fixed env config, who learns, and who follows a script.

This is the one registry of tasks. The benchmark runner trains on them (``python -m
benchmarks.run --task NAME``), and every task with a single learner is also a Gymnasium
single-agent env under the same name, ``gymnasium.make("catmouse/<name>")`` (registered by
``import catmouse``; :class:`catmouse.wrappers.SingleAgentEnv` with the task's scripted
opponents): the same game, seed for seed.

A task never changes once published: a different config is a new version (``-v1``), as
Gymnasium versions its envs.

| task | env | learners | scripted | what it reproduces |
|---|---|---|---|---|
| ``cat_and_mouse-v0`` | discrete actions, toy ``mouse``, kinematic observations, ``cat_and_mouse`` rewards, ``random`` furniture, ``end_on_bump=True`` | ``cat_0``, ``mouse_0`` | – | Game of Cat and Mouse §3–4: both agents learn at once, moving simultaneously |
| ``cat_and_mouse-v1`` | as v0, with ``turn_taking=True`` | ``cat_0``, ``mouse_0`` | – | Game of Cat and Mouse's turns: each step the cat moves, then the toy |
| ``toy_vs_stalker-v0`` | as ``cat_and_mouse-v0`` but ``end_on_bump=False`` (a bump costs reward but the session goes on) and the toy's rewards :data:`TOY_VS_STALKER_TOY` | ``mouse_0`` | ``cat_0``: ``stalker`` | a toy that keeps a stalking cat playing |
| ``playmeow_dot-v1`` | continuous actions, toy ``dot``, ``playmeow`` observations (window 10) and rewards, ``living_room`` | ``mouse_0`` | ``cat_0``: ``stalker`` | PlayMeow's laser dot against a simulated cat; a catch is an event, not the end |
| ``toy_vs_chaser-v0`` | the env's defaults (discrete, toy mouse, kinematic, ``cat_and_mouse`` rewards, random furniture) | ``mouse_0`` | ``cat_0``: ``chaser`` | a toy against a greedy chaser |
| ``cat_vs_random_toy-v0`` | the env's defaults | ``cat_0`` | ``mouse_0``: ``random_walk`` | a cat learning to hunt a Cheerble-like toy |
| ``dot_vs_predicted_cat-v0`` | as ``playmeow_dot-v1`` | ``mouse_0`` | ``cat_0``: ``predicted`` (:data:`PREDICTOR`) | PlayMeow's phase 2: a toy trained against a cat model learned from recordings |
| ``dot_vs_playmeow_cat-v0`` | continuous, toy ``dot``, ``playmeow`` observations (window 10) and rewards, 5 Hz decisions, random furniture | ``mouse_0`` | ``cat_0``: ``playmeow`` | PlayMeow's training setup: its own simulated cat, at its 5 Hz |
| ``playmeow_days-v0`` | as ``playmeow_dot-v1`` | ``mouse_0`` | ``cat_0``: ``population`` (train cats; evaluated on the held-out cats) | issue 24: the dot against a population of cats over days of 5 sessions (5-minute rests), habituation per motion motif carried from session to session |
| ``mouse_days-v0`` | as ``toy_vs_stalker-v0`` | ``mouse_0`` | ``cat_0``: ``population`` (train cats; evaluated on the held-out cats) | issue 24: the rolling toy likewise |

The days tasks (:data:`DAYS`): every episode is one session of a day; the cat
(:class:`catmouse.behaviours.population.PopulationCat`, batched
:class:`~catmouse.behaviours.batched.BatchPopulationCat`) draws one of the 12 train cats of
:data:`catmouse.behaviours.population.POPULATION_V0` at each day's start, and its habituation
fades a repeated trick over the day's sessions. :attr:`Task.eval_scripted` swaps in the 4
held-out cats for the final evaluation (each in turn, ``draw="cycle"``), whose
``eval_episodes`` are a whole number of days (8 days: each held-out cat twice); the primary score
is the engaged time per day (``engagement_s`` summed over a day's sessions).

All keep the env's defaults otherwise: a 4 × 3 m room, 10 Hz decisions on 50 Hz physics,
``max_cycles=1000`` (100 s). Retired: ``playmeow_dot-v0``, whose dot ended the session when caught
(env v0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from catmouse.core.config import CAT_AND_MOUSE_MOUSE, EnvConfig, Gaussian, RewardConfig, make_config


@dataclass(frozen=True)
class Task:
    """A task. `env` holds ``catmouse.env.parallel_env`` overrides."""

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
    eval_scripted: dict = field(default_factory=dict)
    """Agent -> (behaviour, params) that replace :attr:`scripted` in the final evaluation (the
    held-out cats of a days task); empty: evaluated against the training opponents."""

    @property
    def config(self) -> EnvConfig:
        return make_config(**self.env)

    @property
    def gym_id(self) -> str | None:
        """``catmouse/<name>``, the Gymnasium id of a task with one learner (None otherwise)."""
        return f"catmouse/{self.name}" if len(self.learners) == 1 else None

    def make_env(self, **overrides):
        """The task's parallel env (`overrides`, e.g. ``render_mode``, on top of the task's)."""
        from catmouse.envs.single import parallel_env
        return parallel_env(**{**self.env, **overrides})

    def make_stepper(self, env, extra_scripted: dict | None = None):
        """What a learner steps: the env itself, or a ``ScriptedDriver`` that fills in the
        scripted agents' actions (the task's and `extra_scripted`, agent -> (name, params))."""
        from catmouse.behaviours.driver import ScriptedDriver, make_policy
        scripted = dict(self.scripted)
        scripted.update(extra_scripted or {})
        if not scripted:
            return env
        return ScriptedDriver(env, {agent: make_policy(env.config, agent, name, params,
                                                       what=f"task {self.name}: scripted")
                                    for agent, (name, params) in scripted.items()})

    def gym_kwargs(self) -> dict:
        """The keyword arguments of :class:`catmouse.wrappers.SingleAgentEnv` for this task."""
        (agent,) = self.learners
        return dict(self.env, agent=agent, opponents={a: n for a, (n, _) in self.scripted.items()},
                    opponent_params={a: dict(p) for a, (_, p) in self.scripted.items()})

    def describe(self) -> dict:
        """What defines the task's results, as recorded in a run's ``config.json`` (the full env
        config is added by the runner)."""
        out = {"name": self.name, "env_overrides": self.env, "learners": list(self.learners),
               "scripted": {a: {"behaviour": n, "params": p} for a, (n, p) in self.scripted.items()}}
        if self.eval_scripted:
            out["eval_scripted"] = {a: {"behaviour": n, "params": p}
                                    for a, (n, p) in self.eval_scripted.items()}
        return out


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
PREDICTOR = "results/predictor/predictor.pt"
"""The cat model of ``dot_vs_predicted_cat-v0``: ``python -m benchmarks.predict --out results/predictor
--reference`` made it; the path is relative to the repository's folder (run from there)."""
PREDICTOR_SHA256 = "534484a517b68232752d6cb856c56ac7a04fd9e886548647de909ac5f634132d"

_PLAYMEOW_DOT = dict(action_mode="continuous", toy="dot", obs_mode="playmeow", rewards="playmeow", window=10)

DAYS = dict(sessions=5, rest_s=300.0, per_motif=True, population="v0")
"""A day of the days tasks: 5 sessions with 5-minute rests (Hall, Bradshaw & Robinson 2002;
owners' bouts, Strickler & Shull 2014), habituation per motion motif, the cats of POPULATION_V0."""
_TRAIN_CATS = ("population", dict(DAYS, cats="train", draw="random"))
_HELDOUT_CATS = ("population", dict(DAYS, cats="heldout", draw="cycle"))

TASKS = {t.name: t for t in (
    Task("cat_and_mouse-v0",
         "Game of Cat and Mouse: cat and toy mouse both learn, discrete velocity-level actions, Gaussian "
         "rewards, random furniture, a bump ends the session; both move at once.",
         env=dict(_GAME, end_on_bump=True), learners=("cat_0", "mouse_0"), steps=2_000_000),
    Task("cat_and_mouse-v1",
         "Game of Cat and Mouse with its turns: as cat_and_mouse-v0, but each step the cat moves first "
         "(the toy held still), then the toy (the cat held).",
         env=dict(_GAME, end_on_bump=True, turn_taking=True), learners=("cat_0", "mouse_0"), steps=2_000_000),
    Task("toy_vs_stalker-v0",
         "The toy mouse learns to keep a scripted stalking cat playing (its interest model decides when "
         "it walks away): +N(5, 1) a step, no proximity reward, bumps and standing still cost reward, a "
         "bump does not end the session.",
         env=dict(_GAME, end_on_bump=False, rewards=RewardConfig(name="toy_vs_stalker",
                                                                 toy=TOY_VS_STALKER_TOY)),
         learners=("mouse_0",), scripted={"cat_0": ("stalker", {})}, steps=600_000, eval_episodes=50),
    Task("playmeow_dot-v1",
         "PlayMeow: a laser dot with continuous actions, PlayMeow observations (window 10) and rewards, "
         "in the living room, against a scripted stalking cat. The dot cannot be caught: a catch is an "
         "event, and the session ends on time, when the cat tires, or when it walks away.",
         env=dict(_PLAYMEOW_DOT, layout="living_room"),
         learners=("mouse_0",), scripted={"cat_0": ("stalker", {})}, steps=1_000_000),
    Task("toy_vs_chaser-v0",
         "The toy mouse learns to keep away from a greedy chasing cat, with the env's defaults.",
         env=dict(_GAME), learners=("mouse_0",), scripted={"cat_0": ("chaser", {})}, steps=600_000),
    Task("cat_vs_random_toy-v0",
         "The cat learns to hunt a random-walk toy (the Cheerble kind), with the env's defaults.",
         env=dict(_GAME), learners=("cat_0",), scripted={"mouse_0": ("random_walk", {})}, steps=600_000),
    Task("dot_vs_predicted_cat-v0",
         "PlayMeow's phase 2: playmeow_dot-v1 with the stalking cat replaced by a cat model learned from "
         "its recordings (PredictedCat, the predictor of results/predictor, pinned by its SHA-256): a toy "
         "trained here is then evaluated against the stalking cat (benchmarks.evaluate --task).",
         env=dict(_PLAYMEOW_DOT, layout="living_room"), learners=("mouse_0",),
         scripted={"cat_0": ("predicted", {"model": PREDICTOR, "sha256": PREDICTOR_SHA256})}),
    Task("dot_vs_playmeow_cat-v0",
         "PlayMeow's training setup: a laser dot with PlayMeow's observations (window 10) and rewards "
         "against PlayMeow's own simulated cat, decisions at 5 Hz, random furniture.",
         env=dict(_PLAYMEOW_DOT, control_hz=5), learners=("mouse_0",), scripted={"cat_0": ("playmeow", {})}),
    Task("playmeow_days-v0",
         "Issue 24: playmeow_dot-v1's laser dot against a population of stalking cats over days: each "
         "episode is one session of a day of 5 (5-minute rests); a day's cat is one of the 12 train cats "
         "and tires of a repeated trick (habituation per motion motif) over the day. Evaluated on the 4 "
         "held-out cats, a whole number of days.",
         env=dict(_PLAYMEOW_DOT, layout="living_room"), learners=("mouse_0",),
         scripted={"cat_0": _TRAIN_CATS}, eval_scripted={"cat_0": _HELDOUT_CATS}, steps=1_000_000,
         eval_episodes=40),
    Task("mouse_days-v0",
         "Issue 24: toy_vs_stalker-v0's rolling toy against the population of cats over days, as "
         "playmeow_days-v0: trained on the train cats, evaluated on the held-out ones.",
         env=dict(_GAME, end_on_bump=False, rewards=RewardConfig(name="toy_vs_stalker",
                                                                 toy=TOY_VS_STALKER_TOY)),
         learners=("mouse_0",), scripted={"cat_0": _TRAIN_CATS}, eval_scripted={"cat_0": _HELDOUT_CATS},
         steps=600_000, eval_episodes=40),
)}


def get_task(name: str) -> Task:
    """The registered task `name` (a key of :data:`TASKS`); ValueError naming the known ones.

    >>> task = get_task("toy_vs_stalker-v0")
    >>> task.learners, task.scripted, task.env["toy"]
    (('mouse_0',), {'cat_0': ('stalker', {})}, 'mouse')
    """
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; known tasks: {', '.join(TASKS)}")
    return TASKS[name]
