"""The rules of :mod:`catmouse.core.rules` on numpy arrays: one call steps many worlds (or cats) at once.

Each function here is the array form of the function of the same name in :mod:`catmouse.core.rules`,
written out with numpy's element-wise operations: arguments are arrays of any one shape (or
scalars, which broadcast), and so are the results. The float rules stay the definition; a
property test checks that these agree with them element by element (numpy's ``hypot``, ``atan2``,
``cos`` and ``sin`` may differ from ``math``'s in the last bit, so floats agree to 1e-12 and
decisions agree away from their thresholds). What is here: actions to forces, one cat's rules,
the reward terms, the prohibited zones and :func:`advance`, the step after the physics for N
worlds (:func:`catmouse.core.rules.advance`'s array twin, under :class:`catmouse.envs.batched.BatchEnv`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from catmouse.core.config import CATCH_TERM
from catmouse.core.params import Params
from catmouse.core.polygons import in_polygon_many as in_polygon
from catmouse.core.rules import DISCRETE_ACTIONS, MAX_LEVEL, TWO_PI, CatStep

ACTION_DELTAS = np.array(DISCRETE_ACTIONS, dtype=np.int64)
"""(9, 2): the level change (a_x, a_y) of each discrete action index."""


def next_level(level: ArrayLike, delta: ArrayLike) -> np.ndarray:
    """Velocity levels after an action's change, clamped to [-2, 2]."""
    return np.minimum(np.maximum(level + delta, -MAX_LEVEL), MAX_LEVEL)


def clip_norm(x: ArrayLike, y: ArrayLike, limit: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Scale each (x, y) down to length `limit` (> 0) where it is longer."""
    s = limit / np.maximum(np.hypot(x, y), limit)
    return x * s, y * s


def target_velocity_discrete(level_x: ArrayLike, level_y: ArrayLike,
                             v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Commanded velocities of levels (lx, ly): v_max/2 per level, each vector capped at v_max."""
    h = v_max / MAX_LEVEL
    return clip_norm(level_x * h, level_y * h, v_max)


def target_velocity_continuous(ax: ArrayLike, ay: ArrayLike,
                               v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Commanded velocities of normalised actions in [-1, 1]^2: scaled by v_max, capped at v_max."""
    return clip_norm(ax * v_max, ay * v_max, v_max)


def control_force(vx: ArrayLike, vy: ArrayLike, tx: ArrayLike, ty: ArrayLike, period: float, a_max: float,
                  mass: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Forces held over one control period to reach the target velocities (acceleration capped
    at `a_max`)."""
    ax, ay = clip_norm((tx - vx) / period, (ty - vy) / period, a_max)
    return ax * mass, ay * mass


def sedentary(speed: ArrayLike, level_zero: ArrayLike, threshold: float) -> np.ndarray:
    """No movement: speed under `threshold`, or (discrete mode) velocity level (0, 0)."""
    return (speed < threshold) | level_zero


def cat_rules(p: Params, heading: ArrayLike, tiredness: ArrayLike, since_engaged: ArrayLike,
              interest: ArrayLike, x: ArrayLike, y: ArrayLike, vx: ArrayLike, vy: ArrayLike,
              level_zero: ArrayLike, tx: ArrayLike, ty: ArrayLike) -> CatStep:
    """:func:`catmouse.core.rules.cat_rules` for arrays of cats (see there for the rules)."""
    dx, dy = tx - x, ty - y
    dist = np.hypot(dx, dy)
    speed = np.hypot(vx, vy)
    want = np.where(speed > p.sedentary_speed, np.arctan2(vy, vx), np.arctan2(dy, dx))
    delta = (want - heading + math.pi) % TWO_PI - math.pi
    delta = np.minimum(np.maximum(delta, -p.max_turn), p.max_turn)
    h = (heading + delta + math.pi) % TWO_PI - math.pi
    near = np.maximum(np.abs(dx), np.abs(dy)) <= p.proximity_cell
    sed = sedentary(speed, level_zero, p.sedentary_speed)
    rate = np.where(near, p.near_toy_rate, np.where(sed, p.still_rate, p.moving_rate))
    tired = np.minimum(tiredness + rate * p.dt, p.threshold)
    inv = 1.0 / np.maximum(dist, 1e-9)
    ux, uy = dx * inv, dy * inv
    facing = (np.cos(h) * ux + np.sin(h) * uy) >= p.facing_cos
    closing = (vx * ux + vy * uy) > p.approach_speed
    engaged = (facing & closing) | ((dist <= p.engaged_distance) & (interest > p.interested_above))
    since = np.where(engaged, 0.0, since_engaged + p.dt)
    if p.dot:
        hx = x + p.cat_radius * np.cos(h)
        hy = y + p.cat_radius * np.sin(h)
        head_hit = np.hypot(tx - hx, ty - hy) <= p.head_keep_out
    else:
        head_hit = np.zeros(np.shape(dist), dtype=bool)
    return CatStep(h, tired, since, engaged, near, sed, dist, dist <= p.catch_distance, tired >= p.threshold,
                   interest < p.abandon_below, head_hit)


def gaussian_terms(keys: tuple[str, ...], flags: dict, samples: ArrayLike) -> dict[str, np.ndarray]:
    """Reward terms ``{key: flags[key] * samples[..., i] + 0.0}`` for arrays: `samples` has one
    last axis entry per key, in the order of `keys`."""
    samples = np.asarray(samples)
    return {k: flags[k] * samples[..., i] + 0.0 for i, k in enumerate(keys)}


def appropriate_distance(dist: ArrayLike, lo: float, hi: float) -> np.ndarray:
    return (dist >= lo) & (dist <= hi)


def prohibited_count(x: np.ndarray, y: np.ndarray, p: Params, boxes: np.ndarray,
                     circles: np.ndarray) -> np.ndarray:
    """:func:`catmouse.core.rules.prohibited_count` for N toys at (x, y) (N,), each in its own room:
    `boxes` (N, B, 4) bounds and `circles` (N, C, 3), padded with NaN rows."""
    count = np.zeros(np.shape(x), dtype=np.int64)
    for poly in p.keep_out:
        count += in_polygon(x, y, poly)
    if p.dot:
        xb, yb = x[:, None], y[:, None]
        count += ((boxes[..., 0] <= xb) & (xb <= boxes[..., 2])
                  & (boxes[..., 1] <= yb) & (yb <= boxes[..., 3])).sum(1)
        count += ((xb - circles[..., 0]) ** 2 + (yb - circles[..., 1]) ** 2 <= circles[..., 2] ** 2).sum(1)
    return count


class BatchStep(NamedTuple):
    """What :func:`advance` decides for N worlds in one step."""

    cat_terms: dict
    """Term name -> (N, n) reward terms of the cats."""
    toy_terms: dict
    """Term name -> (N,) reward terms of the toy."""
    reason: np.ndarray
    """(N,) int: the index in :data:`catmouse.core.rules.END_REASONS` of the termination reason, 0
    while the episode goes on (``time_limit`` is the truncation, not set here)."""
    truncated: np.ndarray
    """(N,) bool."""


def advance(st, p: Params, samples: np.ndarray, boxes: np.ndarray, circles: np.ndarray) -> BatchStep:
    """:func:`catmouse.core.rules.advance` for N worlds: everything that follows the physics of one
    control period, on the arrays of a :class:`catmouse.envs.batched.BatchState`, updated in place.
    `samples` is (N, ``p.n_draws``) Gaussian samples in draw order; `boxes` and `circles` each
    world's furniture (see :func:`prohibited_count`)."""
    n = p.n_cats
    tx, ty = st.x[:, n:], st.y[:, n:]
    level_zero = ((st.level_x[:, :n] == 0) & (st.level_y[:, :n] == 0) if p.discrete
                  else np.zeros(st.heading.shape, bool))
    r = cat_rules(p, st.heading, st.tiredness, st.since_engaged, st.interest, st.x[:, :n], st.y[:, :n],
                  st.vx[:, :n], st.vy[:, :n], level_zero, tx, ty)
    st.heading, st.tiredness, st.since_engaged, st.engaged = (r.heading, r.tiredness, r.since_engaged,
                                                              r.engaged)
    catches = (r.caught & ~st.paw_on_toy).sum(1)
    st.paw_on_toy = r.caught
    k = len(p.cat_terms)
    cat_samples = samples[:, :k * n].reshape(len(samples), n, k)
    flags = {"alive": 1, "proximity": r.near, "sedentary": r.sedentary, "bump": 0}
    cat_terms = gaussian_terms(p.cat_terms, flags, cat_samples)
    zones = prohibited_count(st.x[:, n], st.y[:, n], p, boxes, circles) if p.dot or p.keep_out else 0
    st.prohibited = r.head_hit.sum(1) + zones
    st.catches = catches
    caught = r.caught.any(1) & (not p.dot)
    bump = st.toy_contact & p.end_on_bump
    abandoned, tired = r.abandoned.any(1), r.tired.any(1)
    reason = np.select([caught, bump, abandoned, tired], [1, 2, 3, 4], 0)
    truncated = (reason == 0) & (st.step >= p.max_cycles)
    any_engaged = r.engaged.any(1)
    if p.playmeow_rewards:
        st.engaged_steps = st.engaged_steps + (any_engaged & (st.interest.max(1) > p.complete_interest))
        completes = ~st.session_complete & (st.engaged_steps >= p.session_target_steps)
        st.session_complete = st.session_complete | completes
        early = ((reason == 3) | (reason == 4)) & ~st.session_complete
        flags = {"engaged": any_engaged, "disengaged": ~any_engaged, "session_complete": completes,
                 "early_end": early,
                 "distance": p.dt * appropriate_distance(r.distance.min(1), *p.appropriate),
                 "prohibited": st.prohibited}
    else:
        speed = np.hypot(st.vx[:, n], st.vy[:, n])
        toy_zero = (st.level_x[:, n] == 0) & (st.level_y[:, n] == 0) if p.discrete else False
        flags = {"alive": 1, "proximity": r.near.any(1),
                 "sedentary": sedentary(speed, toy_zero, p.sedentary_speed), "bump": st.toy_contact}
    flags[CATCH_TERM] = catches
    toy_terms = gaussian_terms(p.toy_terms, flags, samples[:, k * n:])
    return BatchStep(cat_terms, toy_terms, reason, truncated)
