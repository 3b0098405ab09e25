"""The rules of :mod:`catmouse.rules` on numpy arrays: one call steps many worlds (or cats) at once.

Each function here is the array form of the function of the same name in :mod:`catmouse.rules`,
written out with numpy's element-wise operations: arguments are arrays of any one shape (or
scalars, which broadcast), and so are the results. The float rules stay the definition; a
property test checks that these agree with them element by element (numpy's ``hypot``, ``atan2``,
``cos`` and ``sin`` may differ from ``math``'s in the last bit, so floats agree to 1e-12 and
decisions agree away from their thresholds). What is here: actions to forces, one cat's rules
and the reward terms — the per-world pieces a batched stepper needs; the step's orchestration
(:func:`catmouse.rules.advance`) and its episode ends come with that stepper.
"""

from __future__ import annotations

import math

import numpy as np

from catmouse.params import Params
from catmouse.rules import DISCRETE_ACTIONS, MAX_LEVEL, TWO_PI, CatStep

ACTION_DELTAS = np.array(DISCRETE_ACTIONS, dtype=np.int64)
"""(9, 2): the level change (a_x, a_y) of each discrete action index."""


def next_level(level, delta):
    """Velocity levels after an action's change, clamped to [-2, 2]."""
    return np.minimum(np.maximum(level + delta, -MAX_LEVEL), MAX_LEVEL)


def clip_norm(x, y, limit):
    """Scale each (x, y) down to length `limit` (> 0) where it is longer."""
    s = limit / np.maximum(np.hypot(x, y), limit)
    return x * s, y * s


def target_velocity_discrete(level_x, level_y, v_max):
    """Commanded velocities of levels (lx, ly): v_max/2 per level, each vector capped at v_max."""
    h = v_max / MAX_LEVEL
    return clip_norm(level_x * h, level_y * h, v_max)


def target_velocity_continuous(ax, ay, v_max):
    """Commanded velocities of normalised actions in [-1, 1]^2: scaled by v_max, capped at v_max."""
    return clip_norm(ax * v_max, ay * v_max, v_max)


def control_force(vx, vy, tx, ty, period, a_max, mass):
    """Forces held over one control period to reach the target velocities (acceleration capped
    at `a_max`)."""
    ax, ay = clip_norm((tx - vx) / period, (ty - vy) / period, a_max)
    return ax * mass, ay * mass


def sedentary(speed, level_zero, threshold):
    """No movement: speed under `threshold`, or (discrete mode) velocity level (0, 0)."""
    return (speed < threshold) | level_zero


def cat_rules(p: Params, heading, tiredness, since_engaged, interest, x, y, vx, vy, level_zero, tx, ty) -> CatStep:
    """:func:`catmouse.rules.cat_rules` for arrays of cats (see there for the rules)."""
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


def gaussian_terms(keys: tuple, flags: dict, samples) -> dict:
    """Reward terms ``{key: flags[key] * samples[..., i] + 0.0}`` for arrays: `samples` has one
    last axis entry per key, in the order of `keys`."""
    samples = np.asarray(samples)
    return {k: flags[k] * samples[..., i] + 0.0 for i, k in enumerate(keys)}


def appropriate_distance(dist, lo, hi):
    return (dist >= lo) & (dist <= hi)
