"""The rules of the game as pure functions of plain values.

Nothing here touches pymunk, the PettingZoo layer or an RNG: random reward terms take the
standard-normal draw ``z`` as an argument. Each function works on Python floats and bools (the
single env) and, given ``ops=NUMPY``, on numpy arrays of any shape (a batched stepper over many
worlds): this module is the one source of truth for actions to forces, heading, energy,
engagement, rewards and episode ends.

Booleans are combined with ``&`` and ``|`` and turned into numbers by multiplication, which holds
for Python bools and numpy bool arrays alike.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

PY = SimpleNamespace(
    minimum=min, maximum=max, sqrt=math.sqrt, atan2=math.atan2, cos=math.cos, sin=math.sin,
    hypot=math.hypot, where=lambda c, a, b: a if c else b, logical_not=lambda a: not a,
)
"""Scalar operations (Python floats)."""

NUMPY = SimpleNamespace(
    minimum=np.minimum, maximum=np.maximum, sqrt=np.sqrt, atan2=np.arctan2, cos=np.cos, sin=np.sin,
    hypot=np.hypot, where=np.where, logical_not=np.logical_not,
)
"""Array operations (numpy), for batched worlds."""

# --------------------------------------------------------------------------- actions
DISCRETE_ACTIONS = tuple((i % 3 - 1, i // 3 - 1) for i in range(9))
"""Index -> (a_x, a_y), the change of the velocity level per axis: a_x = i % 3 - 1, a_y = i // 3 - 1.

0: (-1,-1)  1: (0,-1)  2: (1,-1)  3: (-1,0)  4: (0,0)  5: (1,0)  6: (-1,1)  7: (0,1)  8: (1,1)
"""
MAX_LEVEL = 2
"""Velocity levels are clamped to -2..2 per axis; one level is v_max / 2."""


def next_level(level, delta, ops=PY):
    """Velocity level after an action's change, clamped to [-2, 2]."""
    return ops.minimum(ops.maximum(level + delta, -MAX_LEVEL), MAX_LEVEL)


def clip_norm(x, y, limit, ops=PY):
    """Scale (x, y) down to length `limit` when it is longer."""
    n = ops.hypot(x, y)
    s = ops.where(n > limit, limit / ops.maximum(n, 1e-12), 1.0)
    return x * s, y * s


def target_velocity_discrete(level_x, level_y, v_max, ops=PY):
    """Commanded velocity of levels (lx, ly): v_max/2 per level, the vector capped at v_max."""
    h = v_max / MAX_LEVEL
    return clip_norm(level_x * h, level_y * h, v_max, ops)


def target_velocity_continuous(ax, ay, v_max, ops=PY):
    """Commanded velocity of a normalised action in [-1, 1]^2: scaled by v_max, capped at v_max."""
    return clip_norm(ax * v_max, ay * v_max, v_max, ops)


def control_force(vx, vy, tx, ty, period, a_max, mass, ops=PY):
    """Force held over one control period to reach the target velocity.

    The acceleration (target - v) / period is capped at `a_max`, so with no contact the body
    ends the period at the target velocity, or as close as `a_max` allows.
    """
    ax, ay = clip_norm((tx - vx) / period, (ty - vy) / period, a_max, ops)
    return ax * mass, ay * mass


# --------------------------------------------------------------------------- heading
def wrap_angle(a, ops=PY):
    """Angle wrapped to (-pi, pi]."""
    return ops.atan2(ops.sin(a), ops.cos(a))


def turn_heading(heading, vx, vy, dx, dy, moving_speed, max_turn, ops=PY):
    """The cat's new heading: it looks where it runs, and watches the toy (dx, dy) when still.

    The turn is limited to `max_turn` radians (turn rate x period).
    """
    speed = ops.hypot(vx, vy)
    want = ops.where(speed > moving_speed, ops.atan2(vy, vx), ops.atan2(dy, dx))
    delta = wrap_angle(want - heading, ops)
    delta = ops.minimum(ops.maximum(delta, -max_turn), max_turn)
    return wrap_angle(heading + delta, ops)


# --------------------------------------------------------------------------- relations
def proximity(dx, dy, cell, ops=PY):
    """The other agent within one cell: Chebyshev distance max(|dx|, |dy|) <= cell."""
    return ops.maximum(abs(dx), abs(dy)) <= cell


def caught(dist, catch_distance):
    """The cat's paw reaches the toy: centre distance <= catch distance."""
    return dist <= catch_distance


def sedentary(speed, level_zero, threshold):
    """No movement: speed under `threshold`, or (discrete mode) velocity level (0, 0)."""
    return (speed < threshold) | level_zero


def engaged(heading, vx, vy, dx, dy, dist, interest, facing_cos, approach_speed, engaged_distance,
            interested_above, ops=PY):
    """SPEC §5: the cat faces the toy (within the facing angle) and closes on it faster than
    `approach_speed`, or is within `engaged_distance` of it while interested."""
    inv = 1.0 / ops.maximum(dist, 1e-9)
    ux, uy = dx * inv, dy * inv
    facing = (ops.cos(heading) * ux + ops.sin(heading) * uy) >= facing_cos
    closing = (vx * ux + vy * uy) > approach_speed
    close = (dist <= engaged_distance) & (interest > interested_above)
    return (facing & closing) | close


def tiredness_rate(is_sedentary, near_toy, still_rate, moving_rate, near_toy_rate, ops=PY):
    """Per-second tiredness: next to the toy (playing) < moving < still (authors' code order)."""
    return ops.where(near_toy, near_toy_rate, ops.where(is_sedentary, still_rate, moving_rate))


# --------------------------------------------------------------------------- rewards
def gaussian_terms(flags: dict, params: dict, z: dict) -> dict:
    """Reward terms: ``flags[k] * (mean_k + std_k * z_k)`` for each term k.

    `flags` are 0/1 (or counts, or a scale such as seconds); `z` are standard-normal draws. A term
    that is not active is exactly 0.0 (never -0.0).
    """
    return {k: flags[k] * (params[k].mean + params[k].std * z[k]) + 0.0 for k in params}


def appropriate_distance(dist, lo, hi):
    return (dist >= lo) & (dist <= hi)


def end_reason(any_caught, bump_end, any_abandoned, any_tired):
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
