"""The rules of the game as pure functions of plain values.

Nothing here touches pymunk, the PettingZoo layer or an RNG: random reward terms take their
Gaussian samples (``mean + std * z``, z drawn by the caller) as an argument. Each function works
on Python floats and bools (the single env) and, given ``ops=NUMPY``, on numpy arrays of any shape
(a batched stepper over many worlds): this module is the one source of truth for actions to
forces, heading, energy, engagement, rewards and episode ends. The single env steps with
:func:`scalar_twins` of the per-step rules: the same source, compiled once for floats.

Booleans are combined with ``&`` and ``|`` and turned into numbers by multiplication, which holds
for Python bools and numpy bool arrays alike.
"""

from __future__ import annotations

import ast
import functools
import inspect
import math
import textwrap
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Callable

import numpy as np

from catmouse.config import CAT_TERMS

PY = SimpleNamespace(
    minimum=min, maximum=max, sqrt=math.sqrt, atan2=math.atan2, cos=math.cos, sin=math.sin,
    hypot=math.hypot, where=lambda c, a, b: a if c else b,
)
"""Scalar operations (Python floats)."""

NUMPY = SimpleNamespace(
    minimum=np.minimum, maximum=np.maximum, sqrt=np.sqrt, atan2=np.arctan2, cos=np.cos, sin=np.sin,
    hypot=np.hypot, where=np.where,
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
    """Scale (x, y) down to length `limit` (> 0) when it is longer (limit / limit is exactly 1)."""
    s = limit / ops.maximum(ops.hypot(x, y), limit)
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


# --------------------------------------------------------------------------- one cat
TWO_PI = 2.0 * math.pi


def sedentary(speed, level_zero, threshold):
    """No movement: speed under `threshold`, or (discrete mode) velocity level (0, 0)."""
    return (speed < threshold) | level_zero


def cat_rules(p: "RuleParams", heading, tiredness, since_engaged, interest, x, y, vx, vy, level_zero,
              tx, ty, ops=PY):
    """One cat's rules over one control period, after the physics: the cat at (x, y) moving at
    (vx, vy), the toy at (tx, ty). One pass, written out so that the single env pays for one
    call per cat; on numpy arrays (``ops=NUMPY``) it steps a batch of cats.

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
    - Head hit (dot toy only, else 0): the dot within ``head_keep_out`` of the cat's head, a point
      ``cat_radius`` ahead of its centre along the new heading.

    Returns ``(heading, tiredness, since_engaged, engaged, near, sedentary, dist, caught, tired,
    abandoned, head_hit)``.
    """
    T = p.dt
    dx, dy = tx - x, ty - y
    dist = ops.hypot(dx, dy)
    speed = ops.hypot(vx, vy)
    want = ops.where(speed > p.sedentary_speed, ops.atan2(vy, vx), ops.atan2(dy, dx))
    delta = (want - heading + math.pi) % TWO_PI - math.pi  # wrapped to [-pi, pi)
    delta = ops.minimum(ops.maximum(delta, -p.max_turn), p.max_turn)
    h = (heading + delta + math.pi) % TWO_PI - math.pi
    near = ops.maximum(abs(dx), abs(dy)) <= p.proximity_cell
    sed = sedentary(speed, level_zero, p.sedentary_speed)
    rate = ops.where(near, p.near_toy_rate, ops.where(sed, p.still_rate, p.moving_rate))
    tired = ops.minimum(tiredness + rate * T, p.threshold)
    inv = 1.0 / ops.maximum(dist, 1e-9)
    ux, uy = dx * inv, dy * inv
    facing = (ops.cos(h) * ux + ops.sin(h) * uy) >= p.facing_cos
    closing = (vx * ux + vy * uy) > p.approach_speed
    eng = (facing & closing) | ((dist <= p.engaged_distance) & (interest > p.interested_above))
    since = ops.where(eng, 0.0, since_engaged + T)
    head_hit = 0
    if p.dot:
        hx = x + p.cat_radius * ops.cos(h)
        hy = y + p.cat_radius * ops.sin(h)
        head_hit = ops.hypot(tx - hx, ty - hy) <= p.head_keep_out
    return (h, tired, since, eng, near, sed, dist, dist <= p.catch_distance, tired >= p.threshold,
            interest < p.abandon_below, head_hit)


# --------------------------------------------------------------------------- scalar twins
class _Scalar(ast.NodeTransformer):
    """Rewrites a rule written against `ops` for floats: ``ops.where(c, a, b)`` -> ``a if c else
    b``; ``ops.minimum(a, b)`` -> ``b if b < a else a`` and ``ops.maximum(a, b)`` -> ``b if b > a
    else a`` (exactly Python's ``min`` and ``max`` of two, without the call); any other
    ``ops.name`` -> ``PY.name`` (bound as a global ``_py_name``)."""

    def __init__(self):
        self._temps = 0

    def _once(self, node):
        """(first use, later uses) of an operand: a name or a constant as is, else a temporary."""
        if isinstance(node, (ast.Name, ast.Constant)):
            return node, node
        self._temps += 1
        name = f"_t{self._temps}"
        return ast.NamedExpr(target=ast.Name(id=name, ctx=ast.Store()), value=node), ast.Name(id=name, ctx=ast.Load())

    def visit_Call(self, node):
        self.generic_visit(node)
        f = node.func
        if not (isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and f.value.id == "ops"):
            return node
        if f.attr == "where":
            test, body, orelse = node.args
            return ast.copy_location(ast.IfExp(test=test, body=body, orelse=orelse), node)
        if f.attr in ("minimum", "maximum"):
            (a1, a2), (b1, b2) = self._once(node.args[0]), self._once(node.args[1])
            cmp = ast.Compare(left=b1, ops=[ast.Lt() if f.attr == "minimum" else ast.Gt()], comparators=[a1])
            return ast.copy_location(ast.IfExp(test=cmp, body=b2, orelse=a2), node)
        return ast.copy_location(ast.Call(func=ast.Name(id=f"_py_{f.attr}", ctx=ast.Load()), args=node.args,
                                          keywords=node.keywords), node)


def scalar_twins(*fns) -> tuple:
    """Scalar twins of rule functions: each function's own source, compiled once with its `ops`
    operations rewritten for floats (see :class:`_Scalar`).

    A twin returns exactly what ``fn(..., ops=PY)`` returns (a test checks it bit for bit) without
    a namespace lookup per operation and a function call per ``where``, ``minimum`` and
    ``maximum``; the single env calls them every step. Calls from one twin to another function in
    `fns` go to its twin. So the rules keep one source, which also runs on numpy arrays. Where
    the source cannot be read (an install without .py files), the functions themselves are
    returned: the same results, slower.
    """
    ns = dict(globals())
    ns.update({f"_py_{k}": v for k, v in vars(PY).items()})
    try:
        sources = [textwrap.dedent(inspect.getsource(fn)) for fn in fns]
    except (OSError, TypeError):
        return fns
    for fn, source in zip(fns, sources):
        tree = _Scalar().visit(ast.parse(source))
        exec(compile(ast.fix_missing_locations(tree), f"<scalar twin of {fn.__qualname__}>", "exec"), ns)
    return tuple(ns[fn.__name__] for fn in fns)


_clip_norm, _target_velocity_continuous, _control_force, _cat_rules = scalar_twins(
    clip_norm, target_velocity_continuous, control_force, cat_rules)


# --------------------------------------------------------------------------- rewards
def gaussian_terms(keys: tuple, flags: tuple, samples) -> dict:
    """Reward terms ``{key: flag * sample + 0.0}``, in the order of `keys`.

    `flags` are 0/1 (or counts, or a scale such as seconds); `samples` are the terms' Gaussian
    draws ``mean + std * z`` (see :meth:`RuleParams.draw_scale`), as many as `keys`. A term that
    is not active is exactly 0.0 (never -0.0). Works on arrays as on floats.
    """
    return terms_builder(keys)(flags, samples)


@functools.lru_cache(maxsize=None)
def terms_builder(keys: tuple):
    """``f(flags, samples)`` that does :func:`gaussian_terms` for these `keys`, written out as one
    dict display (several times faster than a comprehension, and the env builds two a step)."""
    n = len(keys)
    fs, gs = ", ".join(f"f{i}" for i in range(n)), ", ".join(f"g{i}" for i in range(n))
    items = ", ".join(f"k{i}: f{i} * g{i} + 0.0" for i in range(n))
    namespace = {f"k{i}": k for i, k in enumerate(keys)}
    exec(f"def terms(flags, samples):\n    {fs}, = flags\n    {gs}, = samples\n    return {{{items}}}\n",
         namespace)
    return namespace["terms"]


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


def in_polygon(x, y, poly) -> bool:
    """Even-odd point-in-polygon test."""
    inside = False
    j = len(poly) - 1
    for i in range(len(poly)):
        xi, yi = poly[i]
        xj, yj = poly[j]
        if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
            inside = not inside
        j = i
    return inside


# --------------------------------------------------------------------------- one step


@dataclass(frozen=True)
class RuleParams:
    """The config flattened to the numbers the rules read (built once per env)."""

    n_cats: int
    dt: float
    discrete: bool
    dot: bool
    v_max: tuple
    a_max: tuple
    mass: tuple
    sedentary_speed: float
    proximity_cell: float
    still_rate: float
    moving_rate: float
    near_toy_rate: float
    threshold: float
    facing_cos: float
    approach_speed: float
    engaged_distance: float
    interested_above: float
    abandon_below: float
    catch_distance: float
    max_turn: float
    cat_radius: float
    head_keep_out: float
    end_on_bump: bool
    max_cycles: int
    keep_out: tuple
    cat_params: tuple     # (mean, std) per CAT_TERMS
    toy_keys: tuple
    toy_params: tuple     # (mean, std) per toy_keys
    playmeow: bool
    complete_interest: float
    session_target_steps: int
    appropriate: tuple
    tables: tuple         # per agent: the discrete table of its v_max (see _discrete_table), or None
    cat_terms: Callable = field(compare=False, repr=False)  # terms_builder(CAT_TERMS)
    toy_terms: Callable = field(compare=False, repr=False)  # terms_builder(toy_keys)

    @classmethod
    def from_config(cls, cfg) -> "RuleParams":
        rw, en, n = cfg.rewards, cfg.energy, cfg.n_cats
        bodies = [cfg.cat_body] * n + [cfg.toy_body]
        return cls(
            n_cats=n, dt=cfg.dt, discrete=cfg.action_mode == "discrete", dot=cfg.toy == "dot",
            v_max=tuple(b.v_max for b in bodies), a_max=tuple(b.a_max for b in bodies),
            mass=tuple(b.mass for b in bodies),
            sedentary_speed=rw.sedentary_speed, proximity_cell=rw.proximity_cell,
            still_rate=en.still_rate, moving_rate=en.moving_rate, near_toy_rate=en.near_toy_rate,
            threshold=en.threshold, facing_cos=math.cos(cfg.facing_angle), approach_speed=cfg.approach_speed,
            engaged_distance=rw.engaged_distance, interested_above=cfg.interested_above,
            abandon_below=cfg.abandon_below, catch_distance=cfg.catch_distance,
            max_turn=cfg.turn_rate * cfg.dt, cat_radius=cfg.cat_body.radius, head_keep_out=cfg.head_keep_out,
            end_on_bump=cfg.end_on_bump, max_cycles=cfg.max_cycles, keep_out=cfg.room.keep_out,
            cat_params=tuple((rw.cat[k].mean, rw.cat[k].std) for k in CAT_TERMS),
            toy_keys=rw.toy_terms, toy_params=tuple((rw.toy[k].mean, rw.toy[k].std) for k in rw.toy_terms),
            playmeow=rw.toy_preset == "playmeow", complete_interest=rw.complete_interest,
            session_target_steps=rw.session_target_steps, appropriate=tuple(rw.appropriate_distance),
            tables=tuple(_discrete_table(b.v_max) if cfg.action_mode == "discrete" else None for b in bodies),
            cat_terms=terms_builder(CAT_TERMS), toy_terms=terms_builder(rw.toy_terms))

    @property
    def n_draws(self) -> int:
        """Gaussian samples one step consumes (one per reward term)."""
        return 4 * self.n_cats + len(self.toy_keys)

    def draw_scale(self) -> tuple:
        """``(means, stds)`` of one step's samples in draw order (each cat's CAT_TERMS, then the
        toy's terms): a step's samples are ``means + stds * z`` for standard-normal draws z."""
        params = self.cat_params * self.n_cats + self.toy_params
        return tuple(m for m, _ in params), tuple(sd for _, sd in params)


def commands(p: RuleParams, st, actions) -> list:
    """Every agent's validated action -> the force ``(fx, fy)`` it holds over the period.

    `actions` are in agent order: discrete indices or pairs in [-1, 1] (validation is the
    caller's). Discrete actions update the velocity levels of `st` in place.
    """
    forces = []
    dt = p.dt
    lx, ly, vx, vy = st.level_x, st.level_y, st.vx, st.vy
    discrete, tables, v_max, a_max, mass = p.discrete, p.tables, p.v_max, p.a_max, p.mass
    for i, act in enumerate(actions):
        if discrete:
            lx[i], ly[i], tx, ty = tables[i][lx[i], ly[i], act]
        else:
            tx, ty = _target_velocity_continuous(act[0], act[1], v_max[i])
        forces.append(_control_force(vx[i], vy[i], tx, ty, dt, a_max[i], mass[i]))
    return forces


@functools.lru_cache(maxsize=64)
def _discrete_table(v_max: float) -> dict:
    """(level_x, level_y, index) -> (new level_x, new level_y, target vx, target vy), tabulated
    from :func:`next_level` and :func:`target_velocity_discrete`."""
    table = {}
    for lx in range(-MAX_LEVEL, MAX_LEVEL + 1):
        for ly in range(-MAX_LEVEL, MAX_LEVEL + 1):
            for k, (ax, ay) in enumerate(DISCRETE_ACTIONS):
                nx, ny = next_level(lx, ax), next_level(ly, ay)
                table[lx, ly, k] = (nx, ny) + target_velocity_discrete(nx, ny, v_max)
    return table


def advance(st, p: RuleParams, samples, boxes: tuple, circles: tuple):
    """Everything that follows the physics of one control period, on the plain state `st`.

    Updates headings, tiredness, engagement (:func:`cat_rules`, per cat), PlayMeow's session
    counters and the prohibited-zone count in place; `samples` holds the step's ``p.n_draws``
    Gaussian samples (each cat's CAT_TERMS, then the toy's terms; see :meth:`RuleParams.draw_scale`).
    Returns ``(cat_terms, toy_terms, reason, truncated)``: a reward-term dict per cat, the toy's, the
    termination reason (None if the episode goes on) and whether it is truncated.
    """
    n = p.n_cats
    xs, ys, vxs, vys = st.x, st.y, st.vx, st.vy
    lxs, lys = st.level_x, st.level_y
    tx, ty = xs[n], ys[n]
    discrete = p.discrete
    any_near = any_caught = any_tired = any_abandoned = any_engaged = False
    nearest = math.inf
    head_hit = 0
    cat_terms = []
    heading, tiredness, since_engaged = st.heading, st.tiredness, st.since_engaged
    interest, engaged = st.interest, st.engaged
    for c in range(n):
        (heading[c], tiredness[c], since_engaged[c], eng, near, sed, dist, caught, tired, abandoned,
         hit) = _cat_rules(p, heading[c], tiredness[c], since_engaged[c], interest[c], xs[c], ys[c],
                           vxs[c], vys[c], discrete and lxs[c] == 0 and lys[c] == 0, tx, ty)
        engaged[c] = eng
        if dist < nearest:
            nearest = dist
        any_engaged |= eng
        any_near |= near
        any_caught |= caught
        any_tired |= tired
        any_abandoned |= abandoned
        head_hit += hit
        cat_terms.append(p.cat_terms((1, near, sed, 0), samples[4 * c: 4 * c + 4]))
    st.prohibited = head_hit + (prohibited_count(tx, ty, p, boxes, circles) if p.dot or p.keep_out else 0)
    reason = end_reason(any_caught, p.end_on_bump and st.toy_contact, any_abandoned, any_tired)
    truncated = reason is None and st.step >= p.max_cycles
    if p.playmeow:
        T = p.dt
        if any_engaged and max(st.interest) > p.complete_interest:
            st.engaged_steps += 1
        completes = not st.session_complete and st.engaged_steps >= p.session_target_steps
        st.session_complete |= completes
        early = (reason == "cat_tired" or reason == "abandoned") and not st.session_complete
        flags = (any_engaged, not any_engaged, completes, early,
                 T * appropriate_distance(nearest, p.appropriate[0], p.appropriate[1]), st.prohibited)
    else:
        toy_sed = sedentary(math.hypot(vxs[n], vys[n]), discrete and lxs[n] == 0 and lys[n] == 0, p.sedentary_speed)
        flags = (1, any_near, toy_sed, st.toy_contact)
    toy_terms = p.toy_terms(flags, samples[4 * n:])
    return cat_terms, toy_terms, reason, truncated


def prohibited_count(x, y, p: RuleParams, boxes: tuple, circles: tuple) -> int:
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
