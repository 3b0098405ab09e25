"""The golden rollout hash: seeded rollouts over many configs, hashed, against committed digests.

Refactors of the env, the rules, the physics and the scripted behaviours must leave every
episode exactly as it was, so that the committed reference results (trained and evaluated on the
older code) still stand. Each group below plays a few thousand steps with seeded resets and
seeded random actions (and scripted drivers), and hashes everything the env returns:
observations (bytes), rewards (``repr``), terminations, truncations, ``state()``, and the info
values of the keys listed in :data:`INFO_KEYS`. Info keys added later do not enter the hash, so
new infos can be added without changing it; a changed value of a listed key does.

``mouse`` holds every toy-mouse config and must never change. ``dot`` holds laser-dot configs:
its digest changed once, deliberately, with the env's v1 (a dot cannot be caught, one head
keep-out distance); see the env's Version History.

To print the digests of the current code: ``python tests/test_golden.py``.
"""

from __future__ import annotations

import hashlib
import sys

import numpy as np
import pytest

from catmouse.behaviours import PlayMeowCat, RandomWalkToy, RunAwayToy, ScriptedDriver, StalkingCat
from catmouse.env import parallel_env

STEPS = 2500

INFO_KEYS = {
    "cat": ("end_reason", "tiredness", "engaged", "interest"),
    "mouse": ("end_reason", "bumps", "contact", "prohibited"),
}
REWARD_TERMS_V0 = ("alive", "proximity", "sedentary", "bump", "engaged", "disengaged", "session_complete",
                   "early_end", "distance", "prohibited")
"""The reward-term names of env v0; only these enter the hash."""

BOX = [("box", 2.0, 1.5, 0.6, 0.4), ("circle", 0.8, 0.8, 0.2)]

GROUPS = {
    "mouse": [
        ("random", dict()),
        ("random", dict(action_mode="continuous", layout="living_room")),
        ("random", dict(obs_mode="playmeow", rewards="playmeow", window=10, action_mode="continuous",
                        layout="living_room")),
        ("random", dict(n_cats=3, layout="living_room", end_on_bump=True, rewards="cat_and_mouse_code")),
        ("random", dict(turn_taking=True, end_on_bump=True, layout=BOX)),
        ("random", dict(control_hz=5, physics_hz=50, action_mode="continuous", window=3, layout="empty",
                        n_cats=2)),
        ("hook", dict(layout="living_room", max_cycles=300)),
        ("stalker", dict(end_on_bump=False)),
        ("stalker", dict(action_mode="continuous", layout="living_room", max_cycles=400)),
        ("playmeow_cat", dict(action_mode="continuous", toy="mouse", layout="living_room",
                              obs_mode="playmeow", rewards="playmeow", window=10, control_hz=5)),
    ],
    "dot": [
        ("random", dict(action_mode="continuous", toy="dot", obs_mode="playmeow", rewards="playmeow",
                        window=10, layout="living_room")),
        ("random", dict(toy="dot", n_cats=2, layout="random", room="keep_out")),
        ("stalker", dict(action_mode="continuous", toy="dot", obs_mode="playmeow", rewards="playmeow",
                         window=10, layout="living_room")),
        ("playmeow_cat", dict(action_mode="continuous", toy="dot", layout="living_room", obs_mode="playmeow",
                              rewards="playmeow", window=10, control_hz=5)),
    ],
}

DIGESTS = {
    "mouse": "c9045571aee177fc49fa72274cdc981c464aed75a221d60a9885e7825cf5b183",
    "dot": "bd3104b5717f5b126db91da97586008143427b4666712e3ab77c63f7cea249a4",
}


def _config(kw):
    kw = dict(kw)
    if "room" in kw:  # a keep-out polygon in the room
        from catmouse.core.config import RoomConfig
        kw["room"] = RoomConfig(keep_out=(((1.0, 1.0), (2.0, 1.0), (1.5, 2.0)),))
    return kw


def _random_action(space, rng):
    if hasattr(space, "n"):
        return int(rng.integers(space.n))
    return rng.uniform(-1, 1, space.shape).astype(np.float32)


def _feed(h, env, out):
    obs, rewards, terms, truncs, infos = out
    for a in env.possible_agents:
        if a in obs:
            h.update(a.encode())
            h.update(np.asarray(obs[a]).tobytes())
        if a in rewards:
            h.update(repr((float(rewards[a]), bool(terms[a]), bool(truncs[a]))).encode())
        if a in infos:
            info = infos[a]
            keys = INFO_KEYS["cat" if a.startswith("cat") else "mouse"]
            terms_v0 = {k: v for k, v in info["reward_terms"].items() if k in REWARD_TERMS_V0}
            h.update(repr(sorted(terms_v0.items())).encode())
            h.update(repr([info[k] for k in keys]).encode())
    h.update(env.state().tobytes())


def _play(h, kind, kw, seed):
    env = parallel_env(**_config(kw))
    rng = np.random.default_rng(seed)
    hooked = []
    if kind == "hook":
        env.on_substep = lambda e, bodies: hooked.append(bodies)
    driver = None
    if kind == "stalker":
        toy = RunAwayToy(env.config) if seed % 2 else RandomWalkToy(env.config)
        driver = ScriptedDriver(env, {"cat_0": StalkingCat(env.config)}
                                if kw.get("action_mode") == "continuous"
                                else {"cat_0": StalkingCat(env.config), "mouse_0": toy})
    elif kind == "playmeow_cat":
        driver = ScriptedDriver(env, {"cat_0": PlayMeowCat(env.config)})
    stepper = driver or env
    steps = episode = 0
    while steps < STEPS:
        # every third episode continues the RNG instead of reseeding it
        s = None if episode % 3 == 2 else seed * 1000 + episode
        out = stepper.reset(seed=s)
        h.update(repr(s).encode())
        for a in env.possible_agents:
            h.update(np.asarray(out[0][a]).tobytes())
        h.update(env.state().tobytes())
        while env.agents and steps < STEPS:
            free = driver.free_agents if driver is not None else env.agents
            acts = {a: _random_action(env.action_space(a), rng) for a in free if a in env.agents}
            out = stepper.step(acts)
            _feed(h, env, out)
            steps += 1
        episode += 1
    if hooked:
        h.update(repr(hooked).encode())
    env.close()


def digest(group: str) -> str:
    h = hashlib.sha256()
    for i, (kind, kw) in enumerate(GROUPS[group]):
        _play(h, kind, kw, seed=17 + i)
    return h.hexdigest()


@pytest.mark.parametrize("group", list(GROUPS))
def test_seeded_rollouts_match_the_golden_digest(group):
    assert digest(group) == DIGESTS[group]


if __name__ == "__main__":
    for g in (sys.argv[1:] or GROUPS):
        print(g, digest(g))
