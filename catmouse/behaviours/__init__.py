"""Scripted behaviours: the cats and toys that learned agents train and are measured against.

Every policy follows one protocol (``catmouse.behaviours.base.ScriptedPolicy``)::

    policy = Policy(config, agent, **params)   # config: the env's EnvConfig; agent: "cat_0", "mouse_0"
    policy.reset(rng)                          # at each episode start; rng: np.random.Generator
    action = policy.act(world_or_obs)          # a valid action in config.action_mode

``act`` takes the env's live :class:`catmouse.core.state.WorldState` (``env.world``) or, in
``obs_mode="kinematic"``, the agent's own observation (a wrong shape raises ``ValueError``). A cat
with an interest model exposes ``policy.interest`` (0…1); :class:`ScriptedDriver` feeds it to the
env with ``env.set_interest`` before every step.

Cats (:data:`SCRIPTED_CATS`): ``chaser`` (:class:`ChaserCat`), ``stalker`` (:class:`StalkingCat`,
parameters :class:`StalkingParams`), ``playmeow`` (:class:`PlayMeowCat`), ``predicted``
(:class:`PredictedCat`: moved by a trained cat-motion predictor), ``population`` (:class:`PopulationCat`: days
of sessions with a cat of :data:`POPULATION_V0`, :mod:`catmouse.behaviours.population`); :class:`ReplayCat`
follows a recorded session. Toys (:data:`SCRIPTED_TOYS`): ``still``, ``random_walk``, ``circle``,
``figure8``, ``run_away``.
"""

from catmouse.behaviours.base import ScriptedPolicy
from catmouse.behaviours.cats import (ChaserCat, Habituation, PlayMeowCat, ReplayCat, StalkingCat,
                                      StalkingParams)
from catmouse.behaviours.driver import ScriptedDriver, make_policy, rollout
from catmouse.behaviours.external import ExternalPolicy
from catmouse.behaviours.population import POPULATION_V0, PopulationCat
from catmouse.behaviours.predicted import PredictedCat
from catmouse.behaviours.toys import CircleToy, Figure8Toy, RandomWalkToy, RunAwayToy, StillToy

SCRIPTED_CATS: dict = {"chaser": ChaserCat, "stalker": StalkingCat, "playmeow": PlayMeowCat,
                       "predicted": PredictedCat, "external": ExternalPolicy,
                       "population": PopulationCat}
"""Scripted cats by name (``ReplayCat`` needs a log, so it is not listed; ``predicted`` needs its
``model``, a trained predictor: ``{"model": "runs/predictor/predictor.pt"}``; ``external`` its
``policy``, a callable: :mod:`catmouse.behaviours.external`)."""

SCRIPTED_TOYS: dict = {"still": StillToy, "random_walk": RandomWalkToy, "circle": CircleToy,
                       "figure8": Figure8Toy, "run_away": RunAwayToy}
"""Scripted toys by name: the "programmed behaviours" both papers compare against."""

__all__ = ["ScriptedPolicy", "ChaserCat", "StalkingCat", "StalkingParams", "Habituation", "PlayMeowCat",
           "ReplayCat", "PredictedCat", "StillToy", "RandomWalkToy", "CircleToy", "Figure8Toy", "RunAwayToy",
           "ScriptedDriver", "make_policy", "rollout", "SCRIPTED_CATS", "SCRIPTED_TOYS", "PopulationCat",
           "POPULATION_V0"]
