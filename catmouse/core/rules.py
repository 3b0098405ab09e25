"""The rules of the game as plain functions of plain values (Python floats and bools).

Nothing here touches pymunk, the PettingZoo layer or an RNG: random reward terms take their
Gaussian samples (``mean + std · z``, z drawn by the env) as an argument. This module is the one
source of truth for actions to forces, heading, energy, engagement, rewards and episode ends; the
numbers it reads come from :class:`catmouse.core.params.Params`. The same rules on numpy arrays, for
many worlds at once, are in :mod:`catmouse.core.rules_numpy` (a test checks the two agree).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import NamedTuple

from catmouse.core.config import CATCH_TERM
from catmouse.core.params import Params
from catmouse.core.state import WorldState
from catmouse.core.polygons import in_polygon

# --------------------------------------------------------------------------- actions
DISCRETE_ACTIONS = tuple((i % 3 - 1, i // 3 - 1) for i in range(9))
"""Index -> (a_x, a_y), the change of the velocity level per axis: a_x = i % 3 - 1, a_y = i // 3 - 1.

0: (-1,-1)  1: (0,-1)  2: (1,-1)  3: (-1,0)  4: (0,0)  5: (1,0)  6: (-1,1)  7: (0,1)  8: (1,1)
"""
N_ACTIONS = len(DISCRETE_ACTIONS)
"""Size of the discrete action space."""
MAX_LEVEL = 2
"""Velocity levels are clamped to -2..2 per axis; one level is v_max / 2."""


def next_level(level: int, delta: int) -> int:
    """Velocity level after an action's change, clamped to [-2, 2]."""
    return min(max(level + delta, -MAX_LEVEL), MAX_LEVEL)


def clip_norm(x: float, y: float, limit: float) -> tuple[float, float]:
    """Scale (x, y) down to length `limit` (> 0) when it is longer (limit / limit is exactly 1)."""
    s = limit / max(math.hypot(x, y), limit)
    return x * s, y * s


def target_velocity_discrete(level_x: int, level_y: int, v_max: float) -> tuple[float, float]:
    """Commanded velocity of levels (lx, ly): v_max/2 per level, the vector capped at v_max."""
    h = v_max / MAX_LEVEL
    return clip_norm(level_x * h, level_y * h, v_max)


def target_velocity_continuous(ax: float, ay: float, v_max: float) -> tuple[float, float]:
    """Commanded velocity of a normalised action in [-1, 1]^2: scaled by v_max, capped at v_max."""
    return clip_norm(ax * v_max, ay * v_max, v_max)


def control_force(vx: float, vy: float, tx: float, ty: float, period: float, a_max: float,
                  mass: float) -> tuple[float, float]:
    """Force held over one control period to reach the target velocity.

    The acceleration (target - v) / period is capped at `a_max`, so with no contact the body
    ends the period at the target velocity, or as close as `a_max` allows.
    """
    ax, ay = clip_norm((tx - vx) / period, (ty - vy) / period, a_max)
    return ax * mass, ay * mass


@functools.lru_cache(maxsize=64)
def discrete_table(v_max: float) -> dict:
    """(level_x, level_y, index) -> (new level_x, new level_y, target vx, target vy): every
    discrete action from every level, tabulated once from :func:`next_level` and
    :func:`target_velocity_discrete`."""
    table = {}
    for lx in range(-MAX_LEVEL, MAX_LEVEL + 1):
        for ly in range(-MAX_LEVEL, MAX_LEVEL + 1):
            for k, (ax, ay) in enumerate(DISCRETE_ACTIONS):
                nx, ny = next_level(lx, ax), next_level(ly, ay)
                table[lx, ly, k] = (nx, ny) + target_velocity_discrete(nx, ny, v_max)
    return table


def commands(p: Params, st: WorldState, actions: list) -> list[tuple[float, float]]:
    """Every agent's validated action -> the force ``(fx, fy)`` it holds over the period.

    `actions` are in agent order: discrete indices or (ax, ay) pairs in [-1, 1] (validation is
    the caller's). Discrete actions update the velocity levels of `st` in place.
    """
    forces = []
    for i, act in enumerate(actions):
        if p.discrete:
            st.level_x[i], st.level_y[i], tx, ty = (
                discrete_table(p.v_max[i])[st.level_x[i], st.level_y[i], act])
        else:
            tx, ty = target_velocity_continuous(act[0], act[1], p.v_max[i])
        forces.append(control_force(st.vx[i], st.vy[i], tx, ty, p.dt, p.a_max[i], p.mass[i]))
    return forces


# --------------------------------------------------------------------------- one cat
TWO_PI = 2.0 * math.pi


def sedentary(speed: float, level_zero: bool, threshold: float) -> bool:
    """No movement: speed under `threshold`, or (discrete mode) velocity level (0, 0)."""
    return speed < threshold or level_zero


class CatStep(NamedTuple):
    """What :func:`cat_rules` decides for one cat in one step."""

    heading: float
    tiredness: float
    since_engaged: float
    engaged: bool
    near: bool
    """The toy within one cell (proximity)."""
    sedentary: bool
    distance: float
    """Centre distance to the toy, m."""
    caught: bool
    """The cat's paw reaches the toy."""
    tired: bool
    abandoned: bool
    head_hit: bool
    """A dot within the head keep-out (always False for a toy mouse)."""


def cat_rules(p: Params, heading: float, tiredness: float, since_engaged: float, interest: float,
              x: float, y: float, vx: float, vy: float, level_zero: bool, tx: float, ty: float) -> CatStep:
    """One cat's rules over one control period, after the physics: the cat at (x, y) moving at
    (vx, vy), the toy at (tx, ty).

    Args:
        p: the env's derived values.
        heading: where the cat's head points before the step, rad.
        tiredness: 0 … ``threshold`` before the step.
        since_engaged: seconds since the cat was last engaged, before the step.
        interest: 0 … 1 (1 unless a cat model sets it).
        x, y, vx, vy: the cat's position (m) and velocity (m/s) after the physics.
        level_zero: discrete mode and the cat's velocity level is (0, 0).
        tx, ty: the toy's position after the physics, m.

    Returns:
        The cat's new heading, tiredness and time since engaged, and the step's events
        (:class:`CatStep`).

    - Heading: the cat looks where it runs (speed > ``sedentary_speed``) and watches the toy
      when still, turning at most ``max_turn`` radians (turn rate x period).
    - Proximity: the toy within one cell, Chebyshev distance max(|dx|, |dy|) <= ``proximity_cell``.
    - Sedentary: speed under ``sedentary_speed``, or (discrete mode, `level_zero`) velocity level (0, 0).
    - Tiredness grows per second by ``near_toy_rate`` next to the toy (playing) < ``moving_rate``
      < ``still_rate`` (the authors' code order), capped at ``threshold``; the cat is tired at it.
    - Engaged (SPEC §5): facing the toy (within the facing angle) and closing on it faster than
      ``approach_speed``, or within ``engaged_distance`` of it while interest > ``interested_above``.
      ``since_engaged`` restarts at 0 when engaged and grows by the period otherwise.
    - Caught: centre distance <= ``catch_distance``. Abandoned: interest < ``abandon_below``.
    - Head hit (dot toy only): the dot within ``head_keep_out`` of the cat's head, a point
      ``cat_radius`` ahead of its centre along the new heading.
    """
    dx, dy = tx - x, ty - y
    dist = math.hypot(dx, dy)
    speed = math.hypot(vx, vy)
    want = math.atan2(vy, vx) if speed > p.sedentary_speed else math.atan2(dy, dx)
    delta = (want - heading + math.pi) % TWO_PI - math.pi  # wrapped to [-pi, pi)
    delta = min(max(delta, -p.max_turn), p.max_turn)
    h = (heading + delta + math.pi) % TWO_PI - math.pi
    near = max(abs(dx), abs(dy)) <= p.proximity_cell
    sed = sedentary(speed, level_zero, p.sedentary_speed)
    if near:
        rate = p.near_toy_rate
    elif sed:
        rate = p.still_rate
    else:
        rate = p.moving_rate
    tired = min(tiredness + rate * p.dt, p.threshold)
    inv = 1.0 / max(dist, 1e-9)
    ux, uy = dx * inv, dy * inv
    facing = (math.cos(h) * ux + math.sin(h) * uy) >= p.facing_cos
    closing = (vx * ux + vy * uy) > p.approach_speed
    engaged = (facing and closing) or (dist <= p.engaged_distance and interest > p.interested_above)
    since = 0.0 if engaged else since_engaged + p.dt
    head_hit = False
    if p.dot:
        hx = x + p.cat_radius * math.cos(h)
        hy = y + p.cat_radius * math.sin(h)
        head_hit = math.hypot(tx - hx, ty - hy) <= p.head_keep_out
    return CatStep(h, tired, since, engaged, near, sed, dist, dist <= p.catch_distance, tired >= p.threshold,
                   interest < p.abandon_below, head_hit)


# --------------------------------------------------------------------------- rewards and ends
def gaussian_terms(keys: tuple[str, ...], flags: dict, samples: Sequence[float]) -> dict[str, float]:
    """Reward terms ``{key: flags[key] * sample + 0.0}``, in the order of `keys`.

    `flags` hold, per term name, 0/1 (a bool), a count or a scale such as seconds; `samples` are
    the terms' Gaussian draws ``mean + std * z``, one per key in the order of `keys`. A term that
    is not active is exactly 0.0 (never -0.0).
    """
    return {k: flags[k] * g + 0.0 for k, g in zip(keys, samples)}


def appropriate_distance(dist: float, lo: float, hi: float) -> bool:
    return lo <= dist <= hi


END_REASONS = (None, "caught", "bump", "abandoned", "cat_tired", "time_limit")
"""Every ``end_reason``, in :func:`end_reason`'s order of precedence (then the truncation); its
index is the reason's integer code where one is needed (0: the episode goes on)."""


def end_reason(any_caught: bool, bump_end: bool, any_abandoned: bool, any_tired: bool) -> str | None:
    """The termination reason of a step, or None. Order of precedence: caught, bump, abandoned,
    cat_tired. (`time_limit` is a truncation, decided by the caller.)"""
    if any_caught:
        return "caught"
    if bump_end:
        return "bump"
    if any_abandoned:
        return "abandoned"
    if any_tired:
        return "cat_tired"
    return None


def prohibited_count(x, y, p: Params, boxes: tuple, circles: tuple) -> int:
    """Prohibited-zone events of a toy at (x, y): inside a keep-out polygon, or — a dot — over a
    piece of furniture (`boxes` as bounds, `circles` as (cx, cy, r))."""
    count = 0
    for poly in p.keep_out:
        count += in_polygon(x, y, poly)
    if p.dot:
        for x0, y0, x1, y1 in boxes:
            count += x0 <= x <= x1 and y0 <= y <= y1
        for cx, cy, r in circles:
            count += (x - cx) ** 2 + (y - cy) ** 2 <= r * r
    return count


class StepResult(NamedTuple):
    """What :func:`advance` decides for one step."""

    cat_terms: list
    """One reward-term dict per cat."""
    toy_terms: dict
    reason: str | None
    """The termination reason, None while the episode goes on."""
    truncated: bool


def _level_zero(p: Params, st, i: int) -> bool:
    """Discrete mode: agent i's velocity level is (0, 0)."""
    return p.discrete and st.level_x[i] == 0 and st.level_y[i] == 0


def advance(st: WorldState, p: Params, samples: Sequence[float], boxes: tuple, circles: tuple) -> StepResult:
    """Everything that follows the physics of one control period, on the plain state `st`.

    Updates headings, tiredness, engagement (:func:`cat_rules`, per cat), the catch events,
    PlayMeow's session counters and the prohibited-zone count in place; `samples` holds the
    step's ``p.n_draws`` Gaussian samples (each cat's terms, then the toy's; see
    :attr:`Params.draw_mean`).

    Args:
        st: the plain state after the physics, updated in place.
        p: the env's derived values.
        samples: (p.n_draws,) float64 array, the Gaussian samples ``mean + std * z``.
        boxes: the furniture's boxes as (x0, y0, x1, y1) bounds, m.
        circles: the furniture's circles as (cx, cy, r), m.

    Returns:
        Every cat's reward terms, the toy's, the termination reason and the truncation.
    """
    n = p.n_cats
    tx, ty = st.x[n], st.y[n]
    any_near = any_caught = any_tired = any_abandoned = any_engaged = False
    catches = 0
    nearest = math.inf
    head_hits = 0
    cat_terms = []
    k = len(p.cat_terms)
    for c in range(n):
        r = cat_rules(p, st.heading[c], st.tiredness[c], st.since_engaged[c], st.interest[c], st.x[c],
                      st.y[c], st.vx[c], st.vy[c], _level_zero(p, st, c), tx, ty)
        st.heading[c], st.tiredness[c], st.since_engaged[c], st.engaged[c] = (r.heading, r.tiredness,
                                                                              r.since_engaged, r.engaged)
        nearest = min(nearest, r.distance)
        any_engaged |= r.engaged
        any_near |= r.near
        any_caught |= r.caught
        any_tired |= r.tired
        any_abandoned |= r.abandoned
        head_hits += r.head_hit
        catches += r.caught and not st.paw_on_toy[c]  # a paw newly on the toy
        st.paw_on_toy[c] = r.caught
        flags = {"alive": 1, "proximity": r.near, "sedentary": r.sedentary, "bump": 0}
        cat_terms.append(gaussian_terms(p.cat_terms, flags, samples[k * c: k * c + k]))
    zones = prohibited_count(tx, ty, p, boxes, circles) if p.dot or p.keep_out else 0
    st.prohibited = head_hits + zones
    st.catches = catches
    # a laser dot cannot be caught: for it a catch is an event, and the session goes on
    reason = end_reason(any_caught and not p.dot, p.end_on_bump and st.toy_contact, any_abandoned, any_tired)
    truncated = reason is None and st.step >= p.max_cycles
    if p.playmeow_rewards:
        if any_engaged and max(st.interest) > p.complete_interest:
            st.engaged_steps += 1
        completes = not st.session_complete and st.engaged_steps >= p.session_target_steps
        st.session_complete |= completes
        early = reason in ("cat_tired", "abandoned") and not st.session_complete
        flags = {"engaged": any_engaged, "disengaged": not any_engaged, "session_complete": completes,
                 "early_end": early, "distance": p.dt * appropriate_distance(nearest, *p.appropriate),
                 "prohibited": st.prohibited}
    else:
        toy_sed = sedentary(math.hypot(st.vx[n], st.vy[n]), _level_zero(p, st, n), p.sedentary_speed)
        flags = {"alive": 1, "proximity": any_near, "sedentary": toy_sed, "bump": st.toy_contact}
    flags[CATCH_TERM] = catches
    toy_terms = gaussian_terms(p.toy_terms, flags, samples[k * n:])
    return StepResult(cat_terms, toy_terms, reason, truncated)
