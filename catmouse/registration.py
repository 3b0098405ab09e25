"""Gymnasium ids of the single-agent views (:class:`catmouse.wrappers.SingleAgentEnv`).

``import catmouse`` registers them; ``gymnasium.make("catmouse/ToyVsStalker-v0")`` then builds
one (keyword arguments override the env's, e.g. ``render_mode="rgb_array"``).

| id | controlled | opponent | env |
|---|---|---|---|
| ``catmouse/ToyVsStalker-v0`` | ``mouse_0`` | :class:`~catmouse.behaviours.StalkingCat` | defaults (toy mouse, discrete, kinematic, random layout) |
| ``catmouse/ToyVsChaser-v0`` | ``mouse_0`` | :class:`~catmouse.behaviours.ChaserCat` | defaults |
| ``catmouse/DotVsPlayMeow-v0`` | ``mouse_0`` | :class:`~catmouse.behaviours.PlayMeowCat` | PlayMeow: laser dot, continuous, ``obs_mode="playmeow"``, window 10, ``rewards="playmeow"``, 5 Hz decisions |
| ``catmouse/CatVsRandomToy-v0`` | ``cat_0`` | :class:`~catmouse.behaviours.RandomWalkToy` | defaults |

Episodes end through the env (``max_cycles`` truncation), so no ``TimeLimit`` is added.
"""

from __future__ import annotations

import gymnasium as gym

ENTRY_POINT = "catmouse.wrappers.single_agent:SingleAgentEnv"

ENV_IDS = {
    "catmouse/ToyVsStalker-v0": dict(agent="mouse_0", opponents={"cat_0": "stalker"}),
    "catmouse/ToyVsChaser-v0": dict(agent="mouse_0", opponents={"cat_0": "chaser"}),
    "catmouse/DotVsPlayMeow-v0": dict(agent="mouse_0", opponents={"cat_0": "playmeow"}, toy="dot",
                                      action_mode="continuous", obs_mode="playmeow", window=10,
                                      rewards="playmeow", control_hz=5),
    "catmouse/CatVsRandomToy-v0": dict(agent="cat_0", opponents={"mouse_0": "random_walk"}),
}
"""id -> the keyword arguments of :class:`~catmouse.wrappers.SingleAgentEnv`."""


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium (once; later calls do nothing)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=ENTRY_POINT, kwargs=kwargs, disable_env_checker=False)


register_envs()
