"""The oracle toy: the ceiling of a dot (or toy mouse) task, a reference rather than a baseline.

:class:`OracleToy` reads the scripted cat's true internal state — its interest, habituation,
phase, where it saw the toy last, the predictions it is checking the toy against — and plans to
keep it engaged, by model-predictive control: at every step it rolls the *true* cat model (a
clone of the cat policy, :func:`clone_policy`) forward from the true state for a set of
candidate toy moves over a short horizon, scores each by the cat's engaged time, its interest
and tiredness at the horizon's end and the habituation the play costs (so that a day of
sessions is planned for, not only the next second), and plays the best move's first step.

A dot's rollouts replace the physics by a kinematic stand-in (:func:`kinematic_step`): each body
tracks its commanded velocity with its acceleration capped at ``a_max`` (what
:func:`catmouse.core.rules.control_force` asks of the physics), inside the walls, and a disc that
furniture stops (the cat) stays out of the furniture as its planner's occupancy grid says. A toy
mouse's rollouts (``mouse_physics``, the default) step the env's own physics instead: a scratch
:class:`catmouse.core.physics.World` of the room, set to the rollout's start and pushed by the
env's forces, so that the bodies move as in the env (the stand-in is a centimetre or two off a
step, which decides a catch). Heading, engagement and tiredness are the env's own rules
(:func:`catmouse.core.rules.cat_rules`).

A toy mouse (which a catch ends) is planned further ahead (``mouse_horizon``, 1.5 s: a pounce is
seen coming): each held move is continued by the run-away toy, the scripted toys' own next moves
are candidates too, a rollout counts a catch within a margin of the catch distance, and it plans
every other step unless the cat crouches, sprints or pounces. A dot's planning is unchanged.

It needs the cat it plays with: ``OracleToy(config, cat=policy)``, where `policy` is the cat's
policy in the same :class:`~catmouse.behaviours.driver.ScriptedDriver` (a
:class:`~catmouse.behaviours.stalking.StalkingCat`, or a policy exposing its current one as ``.cat``,
such as :class:`~catmouse.behaviours.population.PopulationCat`). The cat acts before the toy in
every step and is reset before it (the driver's order: cats first). The oracle is not one of
:data:`catmouse.behaviours.SCRIPTED_TOYS`: it cannot be built from a name alone.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from dataclasses import replace

import numpy as np

from catmouse.behaviours.base import velocity_to_action
from catmouse.behaviours.control import Planner
from catmouse.behaviours.stalking import Habituation
from catmouse.behaviours.toys import CircleToy, RandomWalkToy, RunAwayToy, _Toy
from catmouse.core import rules
from catmouse.core.params import Params
from catmouse.core.layouts import same_layout
from catmouse.core.physics import World
from catmouse.core.state import WorldState
from catmouse.core.validate import positive_number as _positive

__all__ = ["OracleToy", "clone_policy", "kinematic_step", "MOUSE_POLICIES"]

MOUSE_POLICIES = {"run_away": RunAwayToy, "circle": CircleToy, "random_walk": RandomWalkToy}
"""The scripted toys whose own moves are a toy mouse's candidates too (``mouse_policies``)."""
DANGER = ("crouch", "sprint", "pounce")
"""The cat's phases in which a toy mouse plans every step (a pounce may be coming)."""
SHADOW_SEED = 0
"""The seed of the private generator of the oracle's shadow toys (reset with each session)."""


def clone_policy(policy, rng: np.random.Generator | None = None):
    """A copy of a scripted policy whose state can be stepped without touching the original's.

    A shallow copy whose containers (deques, lists, dicts, arrays, a :class:`Habituation`) are copied one
    level deep, and whose random generator is a copy in the same state (`rng`, given, is set to
    that state and used, to save making one); what the policy only reads (its config, params,
    planner) is shared. About a hundred times cheaper than ``copy.deepcopy``, which copies the
    planner's grids too.
    """
    c = copy.copy(policy)
    d = c.__dict__
    for k, v in d.items():
        if isinstance(v, deque):
            d[k] = deque(v, v.maxlen)
        elif isinstance(v, list):
            d[k] = list(v)
        elif isinstance(v, dict):
            d[k] = dict(v)
        elif isinstance(v, np.ndarray):  # a stalking cat's path ring
            d[k] = v.copy()
        elif isinstance(v, Habituation):
            d[k] = replace(v, levels=dict(v.levels))
        elif isinstance(v, np.random.Generator):
            g = rng if rng is not None else np.random.Generator(type(v.bit_generator)())
            g.bit_generator.state = v.bit_generator.state
            d[k] = g
    return c


def _scratch_world(w: WorldState) -> WorldState:
    """A copy of `w` for a rollout (its per-agent lists copied; the furniture shared)."""
    return WorldState(x=list(w.x), y=list(w.y), vx=list(w.vx), vy=list(w.vy), level_x=list(w.level_x),
                      level_y=list(w.level_y), heading=list(w.heading), tiredness=list(w.tiredness),
                      interest=list(w.interest), engaged=list(w.engaged), since_engaged=list(w.since_engaged),
                      shapes=w.shapes, paw_on_toy=list(w.paw_on_toy), step=w.step, toy_contact=w.toy_contact)


def kinematic_step(x, y, vx, vy, tx, ty, dt, a_max, radius, width, height, planner=None):
    """One control period of a disc that tracks the commanded velocity (tx, ty).

    The velocity moves toward the command by at most ``a_max·dt``; the position by the mean of the
    old and new velocities; the disc stays inside the walls and, given a `planner` (its
    occupancy), out of the furniture, sliding along one axis when the other is blocked.

    Returns:
        (x, y, vx, vy) after the period.
    """
    ax, ay = (tx - vx) / dt, (ty - vy) / dt
    a = math.hypot(ax, ay)
    if a > a_max:
        ax, ay = ax * a_max / a, ay * a_max / a
    nvx, nvy = vx + ax * dt, vy + ay * dt
    nx, ny = x + 0.5 * (vx + nvx) * dt, y + 0.5 * (vy + nvy) * dt
    if nx < radius or nx > width - radius:
        nx, nvx = min(max(nx, radius), width - radius), 0.0
    if ny < radius or ny > height - radius:
        ny, nvy = min(max(ny, radius), height - radius), 0.0
    if planner is not None and planner.occupied(nx, ny):
        if not planner.occupied(nx, y):
            ny, nvy = y, 0.0
        elif not planner.occupied(x, ny):
            nx, nvx = x, 0.0
        else:
            nx, ny, nvx, nvy = x, y, 0.0, 0.0
    return nx, ny, nvx, nvy


class OracleToy(_Toy):
    """Model-predictive control against the true cat model: the ceiling the suite normalises by.

    Every step it clones the cat as it was before this step's decision, replays that decision on
    the world (so the clone is the true cat, bit for bit), and for each candidate move — stop, or
    a constant velocity in one of `directions` headings at each of `speeds` (a slow, a brisk and a
    fast one: a cat that habituates per motion motif tires of one speed) — rolls clone and
    bodies forward `horizon` seconds (:func:`kinematic_step`, the env's cat rules). A rollout scores

        engaged seconds + interest_weight·interest − tiredness_weight·tiredness/threshold
        − habituation_weight·H − distance_weight·max(0, distance − engaged_distance)
        − end_penalty·[the session ends: abandoned, tired, a toy mouse caught]

    (interest, tiredness, habituation H and the cat-toy distance at the horizon's end, or when the
    session ends in it; the distance term draws a toy that the short horizon finds no engagement
    for toward the cat, where engagement is);
    the best candidate's first step is played. Deterministic: the rollouts draw from copies of the
    cat's generator, and the oracle itself draws nothing.

    Args:
        cat: the cat policy to plan against (a :class:`StalkingCat`, or a policy whose ``.cat``
            is one).
        horizon: seconds each candidate is rolled forward.
        speeds: toy speeds of the moving candidates of a dot, m/s (capped at the toy's v_max).
        mouse_speeds: those of a toy mouse (default its top speed: the rest of the horizon, the
            tail toy's, adjusts the speed).
        directions: headings of the moving candidates, evenly spaced.
        interest_weight, tiredness_weight, habituation_weight: seconds of engagement that a unit
            of interest, of relative tiredness and of habituation at the horizon's end are worth.
        distance_weight: seconds a metre of cat-toy distance (beyond the env's engaged distance)
            at the horizon's end costs.
        end_penalty: seconds lost when the session ends in a rollout (the cat walks away or tires, or
            catches a toy mouse).
        keep_away, near_weight: a toy mouse (which a catch ends) pays `near_weight` seconds a
            metre closer to the cat than `keep_away` m at the horizon's end (out of pounce range),
            and its distance term counts from ``keep_away + 0.5`` m; a dot (never caught) neither.
        stagger: turn the candidates' headings by half their spacing every other step (twice the
            headings over two steps at the cost of one set).
        mouse_horizon: a toy mouse's rollouts run this many seconds (at least `horizon`): a
            candidate move is held for `horizon`, then the `mouse_tail` toy plays on, so that a
            pounce (crouch 0.3-1 s, launch, a 0.4 s leap) is seen coming. A dot's rollouts run
            `horizon` (the dot is never caught).
        mouse_policies: names of :data:`MOUSE_POLICIES` whose own moves are a toy mouse's candidates
            too, each stepped on a copy of a shadow toy (one per name, stepped with the session
            from a private generator seeded :data:`SHADOW_SEED`) for the whole mouse horizon: the
            planner is at least as good as each of them over the horizon where its model is right.
        catch_margin: a toy mouse's rollout counts a catch within the env's catch distance plus this
            many metres (default 0.05 with ``mouse_physics``, 0.15 without: the kinematic stand-in is
            a centimetre or two off the physics a step).
        mouse_physics: a toy mouse's rollouts step the env's physics (a scratch world of the room)
            rather than the kinematic stand-in (see the module docstring).
        mouse_tail: the name in :data:`MOUSE_POLICIES` that plays on after a held move (None:
            the move is held to the horizon's end).

        mouse_replan: a toy mouse plans every this many steps while the cat is in none of the
            :data:`DANGER` phases (every step in them), and between its plans plays on the move it
            chose (held, or its toy's next ones): the longer rollouts within the cost budget.

    A toy mouse in discrete action mode is rolled out on the velocity levels its moves command
    (:func:`~catmouse.behaviours.base.velocity_to_action`, one level a step), as the env moves it.
    """

    def __init__(self, config, agent="mouse_0", *, cat, horizon=0.4, speeds=(0.3, 0.75, 1.2), directions=4,
                 interest_weight=10.0, tiredness_weight=10.0, habituation_weight=20.0, distance_weight=1.0,
                 end_penalty=100.0, stagger=True, keep_away=0.9, near_weight=20.0, mouse_horizon=1.5,
                 mouse_policies=("run_away", "circle"), mouse_tail="run_away", catch_margin=None,
                 mouse_speeds=None, mouse_replan=2, mouse_physics=True):
        super().__init__(config, agent)
        o = type(self).__name__
        if config.n_cats != 1:
            raise ValueError(f"{o}: config.n_cats={config.n_cats}: the oracle plans against one cat")
        self.horizon = _positive(o, "horizon", horizon)
        self.horizon_steps = max(1, int(round(self.horizon / self.dt)))
        try:
            self.speeds = tuple(min(_positive(o, "speeds", s), self.v_max) for s in speeds)
        except TypeError:
            raise ValueError(f"{o}.speeds={speeds!r}: must be a sequence of positive speeds") from None
        if not isinstance(directions, int) or isinstance(directions, bool) or directions < 1:
            raise ValueError(f"{o}.directions={directions!r}: must be a positive integer")
        self.directions = directions
        self.interest_weight = _positive(o, "interest_weight", interest_weight, allow_zero=True)
        self.tiredness_weight = _positive(o, "tiredness_weight", tiredness_weight, allow_zero=True)
        self.habituation_weight = _positive(o, "habituation_weight", habituation_weight, allow_zero=True)
        self.distance_weight = _positive(o, "distance_weight", distance_weight, allow_zero=True)
        self.keep_away = _positive(o, "keep_away", keep_away, allow_zero=True)
        self.near_weight = _positive(o, "near_weight", near_weight, allow_zero=True)
        self.end_penalty = _positive(o, "end_penalty", end_penalty, allow_zero=True)
        if not (hasattr(cat, "cat") or _is_cat_model(cat)):
            raise ValueError(f"{o}.cat={cat!r}: must be a scripted cat with an interest model "
                             "(a StalkingCat, or a policy whose .cat is one)")
        if getattr(cat, "config", config) != config:
            raise ValueError(f"{o}.cat: built for another env config than the toy's")
        self._p = Params.of(config)
        self._cat_policy = cat
        self._before = None
        self._cat_planner = None
        self._scratch_rng = None
        self.plans = 0
        """Decisions planned this episode."""
        self.resyncs = 0
        """Steps this episode at which the replayed cat differed from the true one (0 when the cat
        acts before the toy, as in the driver)."""
        if not isinstance(stagger, bool):
            raise ValueError(f"{o}.stagger={stagger!r}: must be True or False")
        self.stagger = stagger
        self.mouse = config.toy != "dot"
        """A toy mouse (which a catch ends), planned with the mouse options; a dot without them."""
        if self.mouse:
            mouse_speeds = (self.v_max,) if mouse_speeds is None else mouse_speeds
            try:
                self.speeds = tuple(min(_positive(o, "mouse_speeds", s), self.v_max) for s in mouse_speeds)
            except TypeError:
                raise ValueError(f"{o}.mouse_speeds={mouse_speeds!r}: must be a sequence of positive "
                                 "speeds") from None
        sets = []
        for half in (0.0, 0.5):
            moves = [(0.0, 0.0)]
            for s in self.speeds:
                for j in range(directions):
                    th = 2 * math.pi * (j + half) / directions
                    moves.append((s * math.cos(th), s * math.sin(th)))
            sets.append(tuple(moves))
        self.moves = tuple(sets)
        self.mouse_horizon = _positive(o, "mouse_horizon", mouse_horizon)
        if self.mouse_horizon < self.horizon:
            raise ValueError(f"{o}.mouse_horizon={mouse_horizon!r}: must be at least horizon={horizon!r}")
        self.mouse_steps = max(1, int(round(self.mouse_horizon / self.dt)))
        if isinstance(mouse_policies, str) or not all(isinstance(n, str) for n in mouse_policies):
            raise ValueError(f"{o}.mouse_policies={mouse_policies!r}: must be a sequence of names of "
                             f"{sorted(MOUSE_POLICIES)}")
        for n in (*mouse_policies, *(() if mouse_tail is None else (mouse_tail,))):
            if n not in MOUSE_POLICIES:
                field = "mouse_tail" if n == mouse_tail else "mouse_policies"
                raise ValueError(f"{o}.{field}: {n!r} is not one of {sorted(MOUSE_POLICIES)}")
        self.mouse_policies = tuple(dict.fromkeys(mouse_policies))
        self.mouse_tail = mouse_tail
        self._shadows = {}
        if not isinstance(mouse_physics, bool):
            raise ValueError(f"{o}.mouse_physics={mouse_physics!r}: must be True or False")
        self.mouse_physics = mouse_physics
        self._world = None  # the scratch physics of the last room planned in (_scratch_physics)
        if catch_margin is None:
            catch_margin = 0.05 if mouse_physics else 0.15
        self.catch_margin = _positive(o, "catch_margin", catch_margin, allow_zero=True)
        if not isinstance(mouse_replan, int) or isinstance(mouse_replan, bool) or mouse_replan < 1:
            raise ValueError(f"{o}.mouse_replan={mouse_replan!r}: must be a positive integer")
        self.mouse_replan = mouse_replan
        self._held, self._since_plan = None, 0
        """The candidate toy velocities (m/s): stop, then every speed × heading; two sets, the
        second's headings turned by half their spacing (played on odd steps with `stagger`)."""

    # ------------------------------------------------------------------ the cat
    @property
    def cat(self):
        """The cat model planned against (``cat_policy.cat`` where the policy wraps one)."""
        return _inner_cat(self._cat_policy)

    def _reset(self):
        if not _is_cat_model(self.cat):
            raise ValueError(f"OracleToy: the cat policy's current cat {self.cat!r} is not a scripted cat "
                             "with an interest model (reset the cat before the toy)")
        self._before = clone_policy(self.cat)  # the cat is reset before the toy (the driver's order)
        self.plans = 0
        self._shadows = {}
        self._held, self._since_plan = None, 0
        if self.mouse:
            tail = () if self.mouse_tail is None else (self.mouse_tail,)
            names = dict.fromkeys((*self.mouse_policies, *tail))
            for n in names:
                toy = MOUSE_POLICIES[n](self.config, self.agent)
                toy.reset(np.random.default_rng(SHADOW_SEED))
                self._shadows[n] = toy

    # ------------------------------------------------------------------ planning
    def _clone(self, cat):
        """A rollout's copy of `cat`, on the memoising planner and the scratch generator."""
        c = clone_policy(cat, self._scratch_rng)
        c._planner = self._cat_planner
        return c

    def desired_velocity(self, world):
        cat = self.cat
        memo = self._cat_planner
        if memo is None or not same_layout(memo.shapes, world.shapes):
            # the candidates' rollouts ask the cat's planner for many nearby goals: 512 trees kept
            self._cat_planner = Planner(world.shapes, self.config.room.width, self.config.room.height,
                                        cat.radius, trees=512)
        kind = None if cat.rng is None else type(cat.rng.bit_generator)
        scratch = self._scratch_rng
        if kind is not None and (scratch is None or type(scratch.bit_generator) is not kind):
            self._scratch_rng = np.random.Generator(kind())
        if (self.mouse and self._held is not None and self._since_plan < self.mouse_replan
                and cat.phase not in DANGER):
            self._since_plan += 1  # a toy mouse between its plans: the held move, or its toy's next
            self._before = clone_policy(cat)
            outs = {name: shadow.desired_velocity(world) for name, shadow in self._shadows.items()}
            kind, move = self._held
            return outs[move] if kind == "toy" else move
        w = _scratch_world(world)
        base = self._before
        replayed = False
        if base is not None and base.rng is not None:
            base._planner = self._cat_planner
            cvx, cvy = base.desired_velocity(w)  # this step's decision of the true cat, replayed
            replayed = base.interest == cat.interest and base.phase == cat.phase
        if not replayed:  # no state from before the cat's decision (or out of step): start from now
            self.resyncs += base is not None
            base = clone_policy(cat)
            cvx, cvy = world.vx[0], world.vy[0]
        self._before = clone_policy(cat)
        best, best_score = (0.0, 0.0), -math.inf
        held = None
        for move in self.moves[self.plans % 2 if self.stagger else 0]:
            score = self._rollout(self._clone(base), _scratch_world(w), cvx, cvy, move)
            if score > best_score + 1e-12:
                best, best_score, held = move, score, ("move", move)
        for name in self.mouse_policies if self.mouse else ():  # a mouse's toys, from their shadows' state
            toy = clone_policy(self._shadows[name])
            score = self._rollout(self._clone(base), _scratch_world(w), cvx, cvy, None, toy)
            if score > best_score + 1e-12:
                best, best_score, held = toy.first_move, score, ("toy", name)
        for shadow in self._shadows.values():  # the shadows step with the session
            shadow.desired_velocity(world)
        self.plans += 1
        self._held, self._since_plan = held, 1
        return best

    def _cat_command(self, cat, vx, vy):
        """The velocity the cat's desired (vx, vy) commands (its action mode's)."""
        a = cat.to_action(vx, vy)
        if cat.discrete:
            return rules.target_velocity_discrete(cat._level[0], cat._level[1], cat.v_max)
        return rules.target_velocity_continuous(float(a[0]), float(a[1]), cat.v_max)

    def _scratch_physics(self, w: WorldState) -> World:
        """The scratch physics of `w`'s room (built once per room), set to `w`'s bodies."""
        p = self._p
        world = self._world
        if world is None or not same_layout(world.shapes, w.shapes):
            self._world = World(p.width, p.height, w.shapes, p.radius, p.mass, list(zip(w.x, w.y)),
                                toy_passes_furniture=p.dot)
        self._world.set_state(w.x, w.y, w.vx, w.vy)
        return self._world

    def _rollout(self, cat, w, cvx, cvy, move, toy=None) -> float:
        """The score of holding `move` (then the tail toy, for a mouse) or of playing `toy` (a
        copy of a shadow toy, whose first desired velocity is left in ``toy.first_move``)."""
        p = self._p
        n, t = 0, 1
        dt = self.dt
        physics = self._scratch_physics(w) if self.mouse and self.mouse_physics else None
        toy_planner = self.planner(w) if not p.dot and physics is None else None
        cat_planner = cat.planner(w) if physics is None else None
        if cat_planner is not None and cat_planner.occupied(w.x[n], w.y[n]):
            cat_planner = None
        engaged = 0.0
        ended = False
        steps = self.horizon_steps
        if self.mouse:
            steps = self.mouse_steps
            level, residual = self._level, self._residual
        if move is not None:
            tvx, tvy = move
        for k in range(steps):
            if k > 0:
                cvx, cvy = cat.desired_velocity(w)
            cx, cy = self._cat_command(cat, cvx, cvy)
            if self.mouse:
                if toy is None and k == self.horizon_steps and self.mouse_tail is not None:
                    toy = clone_policy(self._shadows[self.mouse_tail])
                if toy is not None:
                    tvx, tvy = toy.desired_velocity(w)
                    if k == 0:
                        toy.first_move = (tvx, tvy)
                if self.discrete:  # the levels the move commands, one level a step
                    _, level, residual = velocity_to_action(True, self.v_max, level, tvx, tvy, residual)
                    mx, my = rules.target_velocity_discrete(level[0], level[1], self.v_max)
                else:
                    mx, my = rules.clip_norm(tvx, tvy, self.v_max)
            else:
                mx, my = tvx, tvy
            interest = min(max(float(cat.interest), 0.0), 1.0)
            if physics is not None:  # the env's forces and physics
                physics.step([rules.control_force(w.vx[n], w.vy[n], cx, cy, dt, p.a_max[n], p.mass[n]),
                              rules.control_force(w.vx[t], w.vy[t], mx, my, dt, p.a_max[t], p.mass[t])],
                             p.dt_physics, p.substeps)
                physics.read_into(w.x, w.y, w.vx, w.vy)
            else:
                w.x[n], w.y[n], w.vx[n], w.vy[n] = kinematic_step(
                    w.x[n], w.y[n], w.vx[n], w.vy[n], cx, cy, dt, p.a_max[n], p.radius[n], p.width,
                    p.height, cat_planner)
                w.x[t], w.y[t], w.vx[t], w.vy[t] = kinematic_step(
                    w.x[t], w.y[t], w.vx[t], w.vy[t], mx, my, dt, p.a_max[t], p.radius[t], p.width,
                    p.height, toy_planner)
            r = rules.cat_rules(p, w.heading[n], w.tiredness[n], w.since_engaged[n], interest, w.x[n], w.y[n],
                                w.vx[n], w.vy[n], False, w.x[t], w.y[t])
            w.heading[n], w.tiredness[n], w.since_engaged[n], w.engaged[n] = (r.heading, r.tiredness,
                                                                              r.since_engaged, r.engaged)
            w.interest[n] = interest
            engaged += dt * r.engaged
            caught = self.mouse and r.distance <= p.catch_distance + self.catch_margin
            if r.abandoned or r.tired or caught:  # a toy mouse caught ends it too
                ended = True
                break
        h = cat.habituation.level if cat.habituation is not None else 0.0
        d = math.hypot(w.x[t] - w.x[n], w.y[t] - w.y[n])
        keep = 0.0 if p.dot else self.keep_away
        far = max(0.0, d - (p.engaged_distance if p.dot else max(p.engaged_distance, keep + 0.5)))
        near = max(0.0, keep - d)
        return (engaged + self.interest_weight * min(max(float(cat.interest), 0.0), 1.0)
                - self.tiredness_weight * w.tiredness[n] / p.threshold - self.habituation_weight * h
                - self.distance_weight * far - self.near_weight * near - self.end_penalty * ended)


def _is_cat_model(policy) -> bool:
    return hasattr(policy, "interest") and hasattr(policy, "phase") and getattr(policy, "role", None) == "cat"


def _inner_cat(policy):
    """The cat model of a policy: ``policy.cat`` where it wraps one (a population's current cat)."""
    return getattr(policy, "cat", policy)
