"""catmouse: a cat and a toy among furniture — a PettingZoo parallel environment on pymunk.

Users import it as ``catmouse.env`` (the public face of this module). Use
``catmouse.env.parallel_env(**overrides)`` (native ``ParallelEnv``) or ``catmouse.env.env()``
(AEC, through PettingZoo's converter). The class docstring of :class:`CatMouseEnv` is the
documentation page.
"""

from __future__ import annotations

import math
import operator
from collections import deque

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec, parallel_to_aec_wrapper

from catmouse.core import observations
from catmouse.core import rules
from catmouse.core.config import EnvConfig, make_config
from catmouse.core.layouts import Box, Circle, check_inside, living_room, random_layout, spawn_points
from catmouse.core.params import Params
from catmouse.core.physics import World
from catmouse.core.sensors import ray_distances
from catmouse.core.state import WorldState

__all__ = ["CatMouseEnv", "parallel_env", "env", "raw_env"]

Z_BLOCK = 512  # rows of standard-normal draws taken from the RNG at a time


class CatMouseEnv(ParallelEnv):
    """A learned (or scripted) cat chases a toy — a rolling toy mouse or a laser dot — in a room
    with furniture, on pymunk 2D physics. Game of Cat and Mouse (Falk & Bulusu) and PlayMeow.

    Agents: ``cat_0 … cat_{n-1}`` and ``mouse_0`` (the toy, whatever its embodiment). All agents
    act once per ``step``; one step is one control period (``1/control_hz`` s) of
    ``physics_hz/control_hz`` physics ticks. The world: a ``4 × 3`` m room (origin at the
    lower-left corner) with walls and furniture (axis-aligned boxes and circles).

    ## Action Space
    ``action_mode="discrete"`` (Game of Cat and Mouse): ``Discrete(9)``. Index i changes the
    agent's velocity level on each axis by ``(a_x, a_y) = (i % 3 − 1, i // 3 − 1)``; levels are
    clamped to −2…2, and one level is ``v_max/2`` of speed (the commanded vector is capped at
    ``v_max``).

    | index | 0 | 1 | 2 | 3 | 4 | 5 | 6 | 7 | 8 |
    |---|---|---|---|---|---|---|---|---|---|
    | (a_x, a_y) | (−1,−1) | (0,−1) | (1,−1) | (−1,0) | (0,0) | (1,0) | (−1,1) | (0,1) | (1,1) |

    ``action_mode="continuous"`` (PlayMeow): ``Box(−1, 1, (2,), float32)``, a normalised movement
    vector scaled by ``v_max`` (and capped at ``v_max``).

    Either way the body tracks the commanded velocity with its acceleration capped at ``a_max``
    (a force held over the control period); collisions are pymunk's. Defaults: cat radius 0.12 m,
    v_max 3 m/s, a_max 12 m/s²; toy mouse 0.04 m, 1.5 m/s, 6 m/s²; laser dot 0.01 m, 4 m/s,
    40 m/s². A mouse collides with walls and furniture; a dot only with walls (it passes over
    furniture, which the cat cannot). An action outside the space, NaN or infinite, or one for an
    agent that is not alive, raises ``ValueError`` naming the agent, before anything changes.

    The cat has a heading (where its head points) that turns at most ``turn_rate`` (2π rad/s)
    toward its direction of motion, or toward the toy while it is still.

    ## Observation Space
    ``Box(−1, 1, (window · d,), float32)``, the last ``window`` vectors, oldest first.

    ``obs_mode="kinematic"``, for agent i (``n`` = number of cats):

    | feature | size | scaling |
    |---|---|---|
    | own x, y | 2 | 2x/W − 1, 2y/H − 1 |
    | own vx, vy | 2 | / own v_max, clipped |
    | cats: cos, sin of heading | 2 | — |
    | cats: tiredness | 1 | 2·t/threshold − 1 |
    | each other agent (agent order): x, y, vx, vy | 4 each | as above, by that agent's v_max |
    | range sensors E, NE, N, NW, W, SW, S, SE to walls and furniture | 8 | 2·d/diagonal − 1 |

    so d = 4n + 15 for a cat and 4n + 12 for the toy.

    ``obs_mode="playmeow"`` (PlayMeow §IV-C): the toy sees, per cat, the cat's position relative
    to the toy (Δx/W, Δy/H), the cat's velocity (/ v_max), the engagement indicator (0/1) and the
    time since that cat's last engagement (2·min(s, 10)/10 − 1), then its own distances to the
    nearest x and y bounds (4·d/W − 1, 4·d/H − 1): d = 6n + 2. A cat sees the toy relative to
    itself, its own velocity, engagement, time since engagement, distances to the bounds and
    tiredness: d = 9.

    ``catmouse.core.observations.features(env.params, i)`` names every feature of agent i's vector in
    order (``"x"``, ``"mouse_0.vx"``, ``"ray_NE"``, ``"toy_dx"``, …); the spaces are computed from it.
    ``state()`` is the global state for centralised critics (its features:
    ``catmouse.core.observations.state_features``).

    ## Rewards
    Each term is drawn from a Gaussian N(mean, std) with the env's RNG, and every step's terms are
    in ``infos[agent]["reward_terms"]``; the reward is their sum. ``rewards="cat_and_mouse"``
    (default, Game of Cat and Mouse), per step:

    | term | cat | mouse |
    |---|---|---|
    | ``alive``, each step | N(5, 1) | N(1, 0.5) |
    | ``proximity``: the other agent within one cell (Chebyshev distance ≤ 0.4 m) | N(8, 3) | N(5, 2) |
    | ``sedentary``: speed < 0.05 m/s, or velocity level (0, 0) in discrete mode | N(−5, 1) | N(−10, 5) |
    | ``bump``: the toy touched furniture or a wall during the step | 0 | N(−5, 1) |

    The toy's proximity counts any cat. ``rewards="playmeow"`` keeps the cat's terms and gives the
    toy PlayMeow's (§IV-D; thresholds from its public simulator): ``engaged`` +0.1 a step while a
    cat is engaged, ``disengaged`` −0.2 a step while none is, ``session_complete`` +0.4 once after
    100 steps of engaged play with interest above 0.6, ``early_end`` −0.3 when the session ends
    (cat tired or gone) before that, ``distance`` +0.01 a second with the nearest cat 0.2–1.0 m
    away, ``prohibited`` −0.1 per prohibited-zone event. ``rewards`` may also be a
    ``RewardConfig``; the preset ``"cat_and_mouse_code"`` has the authors' code's means.

    Engagement (SPEC §5): the cat faces the toy within 45° and closes on it faster than 0.2 m/s,
    or is within 0.3 m of it while interested (interest > 0.3). Interest is 1 unless a cat model
    sets it with :meth:`set_interest`. A prohibited-zone event: the toy inside a keep-out polygon
    (``RoomConfig.keep_out``), or — a dot — over furniture or within 0.20 m of a cat's head
    (0.12 m ahead of its centre; ``catmouse.core.config.HEAD_KEEP_OUT``, the turret's keep-out too).
    A catch event: a cat's paw newly reaches the toy (centre distance within 0.2 m, not so at the
    step before). The toy's reward may have a ``catch`` term per event (``RewardConfig``); no
    preset has one.

    Tiredness grows every step by a rate per second: 5/3 while the cat is sedentary, 1/3 while
    it moves, 1/6 while the toy is within one cell (the authors' +5 / +1 / +0.5 a turn, scaled so
    an idle cat tires in 30 s; threshold 50). It is in ``infos["cat_i"]["tiredness"]``.

    ## Episode End
    Termination, for all agents together: ``caught`` (a toy mouse only: a cat's centre within
    0.2 m of it, cat radius + toy radius + reach; a laser dot cannot be caught, so for it a catch
    is an event and the session goes on, as PlayMeow's sessions end on time or when the cat
    disengages), ``bump`` (with ``end_on_bump=True``, the toy touched a wall
    or furniture), ``abandoned`` (a cat's interest fell below 0.2: it walked away), ``cat_tired``
    (a cat's tiredness reached the threshold). Truncation: ``time_limit`` after ``max_cycles``
    steps. When several hold, the first in that order is the reason, in
    ``infos[agent]["end_reason"]`` (``None`` while the episode runs). After the last step
    ``agents`` is empty.

    ## Infos
    Every agent: ``reward_terms`` (its terms, whose sum is its reward) and ``end_reason``. A cat:
    ``tiredness``, ``engaged`` (the engagement indicator) and ``interest``. The toy: ``bumps``
    (new contacts with walls or furniture this step), ``contact`` (it touched one this step),
    ``prohibited`` (prohibited-zone events this step) and ``catches`` (catch events this step).

    ## Arguments
    ``parallel_env(action_mode="discrete", toy="mouse", obs_mode="kinematic", window=1,
    rewards="cat_and_mouse", layout="random", n_cats=1, max_cycles=1000, control_hz=10,
    physics_hz=50, render_mode=None, end_on_bump=False, turn_taking=False)``; any other
    :class:`catmouse.core.config.EnvConfig` field may be overridden by name, or a whole ``config``
    passed. ``layout`` is ``"empty"``, ``"living_room"``, ``"random"`` (redrawn from the env's RNG
    at every reset: 3–6 pieces of 0.3–1.0 m, away from the spawn points, the free floor connected
    for the cat, ≤ 30 % covered) or a list of ``Box(x, y, w, h)`` / ``Circle(x, y, r)`` (or
    ``("box", x, y, w, h)`` / ``("circle", x, y, r)``). ``turn_taking=True`` moves the cats for a
    whole control period with the toy held still, then the toy with the cats held (Game of Cat and
    Mouse's turns); the rules (catches, rewards, ends) are applied once both have moved, as in the
    authors' code (its ``Environment.run``: the cat's turn, the mouse's turn, then the checks). A bad value
    raises ``ValueError`` naming the field and the value.

    ``reset(seed=None, options=None)``: ``options={"positions": {agent: (x, y)}, "headings":
    {cat: radians}}`` places agents (checked against the room and the furniture; a random layout
    is then drawn around them); other keys are ignored. Hooks: :meth:`set_interest` (a cat
    model's interest), ``env.on_substep = f(env, [(x, y, vx, vy)])`` (called after every physics
    tick, for 50 Hz session logs), ``env.world`` (the live :class:`catmouse.core.state.WorldState`),
    ``env.physics`` (the episode's :class:`catmouse.core.physics.World`; its ``space`` is a real
    ``pymunk.Space`` whose queries work) and ``env.params`` (the values derived from the config,
    :class:`catmouse.core.params.Params`).

    Determinism: one RNG, seeded by ``reset(seed=...)``; the same seed and actions give
    bit-identical observations, rewards and infos, in two fresh envs and across resets of one.

    ## Version History
    * v1: a laser dot cannot be caught: a catch is an event (``infos["mouse_0"]["catches"]``,
      an optional ``catch`` reward term) and the session goes on; the head keep-out of a dot is
      0.20 m (was 0.05 m), the turret's. Toy-mouse episodes are unchanged, bit for bit.
    * v0: initial release.

    Example (one cat, a toy mouse, discrete actions; action 4 keeps the velocity level):

    >>> env = CatMouseEnv()
    >>> obs, infos = env.reset(seed=0)
    >>> {a: o.shape for a, o in obs.items()}
    {'cat_0': (19,), 'mouse_0': (16,)}
    >>> obs, rewards, terminations, truncations, infos = env.step({a: 4 for a in env.agents})
    >>> sorted(rewards), terminations["mouse_0"], truncations["mouse_0"]
    (['cat_0', 'mouse_0'], False, False)
    """

    metadata = {"name": "catmouse_v1", "render_modes": ["rgb_array", "human"], "render_fps": 10,
                "is_parallelizable": True}

    def __init__(self, config: EnvConfig | None = None, **overrides):
        cfg = make_config(config, **overrides)
        if not isinstance(cfg.layout, str):
            check_inside(cfg.layout, cfg.room.width, cfg.room.height)
        self.config = cfg
        self.params = p = Params.of(cfg)
        """The derived values the rules and observations read (:class:`catmouse.core.params.Params`)."""
        self.render_mode = cfg.render_mode
        self.metadata = dict(self.metadata, render_fps=cfg.control_hz)
        self.possible_agents = list(cfg.agents)
        self.agents = []
        if p.discrete:
            self.action_spaces = {a: spaces.Discrete(rules.N_ACTIONS) for a in self.possible_agents}
        else:
            self.action_spaces = {a: spaces.Box(-1.0, 1.0, (2,), np.float32) for a in self.possible_agents}
        sizes = [observations.obs_size(p, i) for i in range(len(self.possible_agents))]
        self.observation_spaces = {a: spaces.Box(-1.0, 1.0, (p.window * k,), np.float32)
                                   for a, k in zip(self.possible_agents, sizes)}
        self.state_space = spaces.Box(-1.0, 1.0, (observations.state_size(p),), np.float32)
        ends = np.cumsum(sizes).tolist()  # each agent's slice of the step's one observation array
        self._slices = [(a, j - k, j) for a, k, j in zip(self.possible_agents, sizes, ends)]
        self._draw_mean, self._draw_std = np.array(p.draw_mean), np.array(p.draw_std)
        self.np_random = None
        self.world = None
        """The :class:`catmouse.core.state.WorldState` of the running episode."""
        self.physics = None
        """The :class:`catmouse.core.physics.World` of the running episode (its ``space`` is a pymunk
        Space)."""
        self._renderer = None
        self.on_substep = None
        """Optional ``f(env, bodies)`` called after every physics tick with ``[(x, y, vx, vy)]`` per
        agent (session recording at the physics rate); None costs nothing."""

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    # ------------------------------------------------------------------ reset
    def reset(self, seed=None, options=None):
        if seed is not None or self.np_random is None:
            self.np_random, _ = seeding.np_random(seed)
        cfg, p = self.config, self.params
        rng = self.np_random
        W, H = cfg.room.width, cfg.room.height
        n = p.n_cats
        fixed = () if cfg.layout == "empty" else (
            living_room(W, H) if cfg.layout == "living_room" else
            None if cfg.layout == "random" else cfg.layout)
        # other keys are ignored, as Gymnasium's envs do (PettingZoo's API test passes some)
        opts = options or {}
        positions = spawn_points(rng, W, H, p.radius, n, cfg.spawn_separation, fixed or (), cfg.layout)
        if "positions" in opts:
            positions = self._placed(opts["positions"], positions, fixed or ())
        heading = [float(rng.uniform(-math.pi, math.pi)) for _ in range(n)]
        for a, h in opts.get("headings", {}).items():
            try:
                h = float(h)
            except (TypeError, ValueError):
                h = math.nan
            if a not in cfg.cats or not math.isfinite(h):
                raise ValueError(f"reset options headings[{a!r}]={opts['headings'][a]!r}: needs a cat name "
                                 "and a finite angle")
            heading[cfg.cats.index(a)] = h
        if fixed is None:
            fixed = random_layout(rng, W, H, [(x, y, r) for (x, y), r in zip(positions, p.radius)],
                                  cfg.room.random_count, cfg.room.random_size, cfg.room.max_coverage,
                                  clearance=cfg.cat_body.radius + 0.02)
        shapes = fixed
        self._boxes = tuple(s.bounds for s in shapes if isinstance(s, Box))
        self._circles = tuple((s.x, s.y, s.r) for s in shapes if isinstance(s, Circle))
        self.physics = World(W, H, shapes, p.radius, p.mass, positions, toy_passes_furniture=p.dot)
        smax = cfg.obs.since_engaged_max
        self.world = WorldState(
            x=[q[0] for q in positions], y=[q[1] for q in positions], vx=[0.0] * (n + 1), vy=[0.0] * (n + 1),
            level_x=[0] * (n + 1), level_y=[0] * (n + 1), heading=heading, tiredness=[0.0] * n,
            interest=[1.0] * n, engaged=[False] * n, since_engaged=[smax] * n, shapes=shapes)
        self._z = None
        self._zi = Z_BLOCK
        self._rays = None
        self.agents = list(self.possible_agents)
        self._history = None
        obs = self._observe(reset=True)
        no_terms = rules.StepResult([dict.fromkeys(p.cat_terms, 0.0) for _ in range(n)],
                                    dict.fromkeys(p.toy_terms, 0.0), None, False)
        infos = self._outputs(no_terms)[3]
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def _placed(self, given, drawn, shapes):
        """Positions from ``reset(options={"positions": {agent: (x, y)}})``, checked."""
        cfg = self.config
        out = list(drawn)
        for a, pos in given.items():
            if a not in self.possible_agents:
                raise ValueError(f"reset options positions[{a!r}]: unknown agent")
            i = self.possible_agents.index(a)
            try:
                x, y = float(pos[0]), float(pos[1])
            except (TypeError, ValueError, IndexError):
                raise ValueError(f"reset options positions[{a!r}]={pos!r}: must be (x, y)") from None
            r = self.params.radius[i]
            if not (r <= x <= cfg.room.width - r and r <= y <= cfg.room.height - r):
                raise ValueError(f"reset options positions[{a!r}]={pos!r}: the disc of radius {r} m must lie "
                                 f"inside the {cfg.room.width} x {cfg.room.height} m room")
            if not (self.params.dot and i == cfg.n_cats) and any(s.distance(x, y) < r for s in shapes):
                raise ValueError(f"reset options positions[{a!r}]={pos!r}: overlaps furniture")
            out[i] = (x, y)
        return out

    # ------------------------------------------------------------------ step
    def _parse_actions(self, actions):
        """Validated actions in agent order (an index, or an (ax, ay) pair of floats); raises
        ``ValueError`` naming the agent before anything changes."""
        if not self.agents:
            if self.world is None:
                raise ValueError("step() before reset(): call reset() first")
            who = (f"action for agent {next(iter(actions))!r}: that agent is not alive; "
                   if isinstance(actions, dict) and actions else "")
            raise ValueError(f"{who}step() called with no live agents: the episode has ended, call reset()")
        if type(actions) is dict and len(actions) == len(self.agents):
            # Fast paths, for exactly the live agents (all agents live until the end): plain ints,
            # or float arrays of shape (2,). Anything else is checked (and its error named) below.
            out = []
            try:
                if self.params.discrete:
                    for a in self.agents:
                        act = actions[a]
                        if type(act) is not int or not 0 <= act < rules.N_ACTIONS:
                            break
                        out.append(act)
                    else:
                        return out
                else:
                    for a in self.agents:
                        act = actions[a]
                        if type(act) is not np.ndarray or act.shape != (2,) or act.dtype.kind != "f":
                            break
                        ax, ay = pair = act.tolist()
                        if not (-1.0 <= ax <= 1.0 and -1.0 <= ay <= 1.0):
                            break
                        out.append(pair)
                    else:
                        return out
            except KeyError:
                pass
        return self._check_actions(actions)

    def _check_actions(self, actions):
        if not isinstance(actions, dict):
            raise ValueError(f"actions={actions!r}: must be a dict {{agent: action}}")
        if len(actions) != len(self.agents) or any(a not in actions for a in self.agents):
            for a in actions:
                if a not in self.agents:
                    raise ValueError(f"action for agent {a!r}={actions[a]!r}: that agent is not alive "
                                     f"(live agents: {self.agents})")
            missing = [a for a in self.agents if a not in actions]
            raise ValueError(f"no action for live agent {missing[0]!r}")
        out = []
        last = rules.N_ACTIONS - 1
        for a in self.possible_agents:
            act = actions[a]
            if self.params.discrete:
                if type(act) is not int:
                    try:
                        if isinstance(act, (bool, np.bool_)):
                            raise TypeError
                        act = operator.index(act)
                    except TypeError:
                        act = -1
                if not 0 <= act <= last:
                    raise ValueError(f"action for agent {a!r}={actions[a]!r}: must be an integer "
                                     f"in 0..{last} (Discrete({rules.N_ACTIONS}))")
                out.append(act)
            else:
                try:
                    if len(act) != 2 or getattr(act, "ndim", 1) != 1:
                        raise TypeError
                    # float() takes "0.5" and True: a string or a bool is not a number all the same
                    not_num = [v for v in (act[0], act[1]) if isinstance(v, (str, bytes, bool, np.bool_))]
                    if not_num:
                        raise ValueError(f"{not_num[0]!r} is a {type(not_num[0]).__name__}, not a number")
                    ax, ay = float(act[0]), float(act[1])
                except (TypeError, ValueError) as e:
                    why = f"{e}; " if str(e) else ""
                    raise ValueError(f"action for agent {a!r}={act!r}: {why}must be 2 numbers in [-1, 1] "
                                     "(Box(-1, 1, (2,)))") from None
                if not (-1.0 <= ax <= 1.0 and -1.0 <= ay <= 1.0):
                    raise ValueError(f"action for agent {a!r}={act!r}: outside [-1, 1] or not finite")
                out.append((ax, ay))
        return out

    def step(self, actions):
        acts = self._parse_actions(actions)
        st, p = self.world, self.params
        forces = rules.commands(p, st, acts)
        self._physics_period(forces)
        st.step += 1
        st.toy_contact = self.physics.toy_contact
        st.bumps = self.physics.toy_bumps
        self._rays = None
        result = rules.advance(st, p, self._draw(), self._boxes, self._circles)
        if self.render_mode is not None:
            st.trail.append(tuple(zip(st.x, st.y)))
            del st.trail[:-30]
        obs = self._observe()
        rewards, terminations, truncations, infos = self._outputs(result)
        if result.reason is not None or result.truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _physics_period(self, forces):
        """One control period of physics, read back into the world state: every body at once,
        or with turn-taking the cats (the toy held still), then the toy (the cats held)."""
        phys, p, st = self.physics, self.params, self.world
        phys.clear_events()
        hook = None if self.on_substep is None else self._substep
        if self.config.turn_taking:
            n = p.n_cats
            phys.step(forces, p.dt_physics, p.substeps, moving=[True] * n + [False], on_substep=hook)
            phys.step(forces, p.dt_physics, p.substeps, moving=[False] * n + [True], on_substep=hook)
        else:
            phys.step(forces, p.dt_physics, p.substeps, on_substep=hook)
        phys.read_into(st.x, st.y, st.vx, st.vy)

    def _substep(self, world):
        self.on_substep(self, world.peek())

    def _outputs(self, result):
        """The step's rewards, terminations, truncations and infos (the docstring's Infos); a
        reward is the sum of its terms."""
        st = self.world
        end = result.reason if result.reason is not None else ("time_limit" if result.truncated else None)
        done = result.reason is not None
        cats, toy = self.possible_agents[:-1], self.possible_agents[-1]
        rewards, infos = {}, {}
        for c, a in enumerate(cats):
            terms = result.cat_terms[c]
            rewards[a] = sum(terms.values())
            infos[a] = {"reward_terms": terms, "end_reason": end, "tiredness": st.tiredness[c],
                        "engaged": st.engaged[c], "interest": st.interest[c]}
        rewards[toy] = sum(result.toy_terms.values())
        infos[toy] = {"reward_terms": result.toy_terms, "end_reason": end, "bumps": st.bumps,
                      "contact": st.toy_contact, "prohibited": st.prohibited, "catches": st.catches}
        terminations = dict.fromkeys(self.possible_agents, done)
        truncations = dict.fromkeys(self.possible_agents, result.truncated)
        return rewards, terminations, truncations, infos

    def _draw(self):
        """The next row of Gaussian reward samples (one per term, ``mean + std * z``), from the
        env's RNG, drawn a block at a time."""
        if self._zi >= Z_BLOCK:
            z = self.np_random.standard_normal((Z_BLOCK, self.params.n_draws))
            self._z = (self._draw_mean + self._draw_std * z).tolist()
            self._zi = 0
        self._zi += 1
        return self._z[self._zi - 1]

    # ------------------------------------------------------------------ observations
    def rays(self) -> list:
        """Range-sensor distances (m) of every agent for the current state (cached per step)."""
        if self._rays is None:
            st, p = self.world, self.params
            self._rays = [ray_distances(st.x[i], st.y[i], self._boxes, self._circles, p.width, p.height)
                          for i in range(p.n_cats + 1)]
        return self._rays

    def _observe(self, reset=False):
        st, p = self.world, self.params
        if p.kinematic:
            flat = observations.kinematic_all(st, self.rays(), p)
        else:
            flat = observations.playmeow_all(st, p)
        arr = observations.as_array(flat)  # every agent's vector; each agent gets its slice
        if p.window == 1:
            return {a: arr[i:j] for a, i, j in self._slices}
        if reset:
            self._history = [deque([arr[i:j]] * p.window, maxlen=p.window) for _, i, j in self._slices]
        else:
            for h, (_, i, j) in zip(self._history, self._slices):
                h.append(arr[i:j])
        return {a: np.concatenate(h) for a, h in zip(self.possible_agents, self._history)}

    def state(self) -> np.ndarray:
        if self.world is None:
            raise ValueError("state() before reset(): call reset() first")
        return observations.as_array(observations.global_state(self.world, self.rays(), self.params))

    # ------------------------------------------------------------------ hooks for cat models
    def set_interest(self, agent: str, interest: float) -> None:
        """Set a cat's interest (0…1), e.g. from a scripted cat's interest model. Used for
        engagement, PlayMeow's session completion and `abandoned` (interest < abandon_below)."""
        if agent not in self.config.cats:
            raise ValueError(f"set_interest: agent={agent!r} is not a cat of this env")
        v = float(interest)
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"set_interest: interest for {agent!r}={interest!r} must be in [0, 1]")
        self.world.interest[int(agent[4:])] = v

    # ------------------------------------------------------------------ render
    def render(self):
        if self.render_mode is None:
            return None
        from catmouse.render import Renderer
        if self._renderer is None:
            self._renderer = Renderer(self.config, human=self.render_mode == "human")
        return self._renderer.draw(self.world)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def parallel_env(config: EnvConfig | None = None, **overrides) -> CatMouseEnv:
    """The native parallel env. See :class:`CatMouseEnv` for the arguments.

    >>> env = parallel_env(max_cycles=50)
    >>> env.possible_agents, env.action_space("cat_0")
    (['cat_0', 'mouse_0'], Discrete(9))
    """
    return CatMouseEnv(config, **overrides)


def raw_env(config: EnvConfig | None = None, **overrides):
    """The AEC env through PettingZoo's converter, without the order-enforcing wrapper."""
    return parallel_to_aec_wrapper(CatMouseEnv(config, **overrides))


def env(config: EnvConfig | None = None, **overrides):
    """The AEC env: PettingZoo's converter, with its order-enforcing wrapper."""
    return parallel_to_aec(CatMouseEnv(config, **overrides))
