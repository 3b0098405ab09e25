"""N worlds of the env stepped at once, on arrays: the simulator under the deep-RL baselines.

``BatchEnv(num_envs, seed=0, scripted={...}, **overrides)`` plays ``num_envs`` independent
worlds of one env config (the overrides of ``catmouse.env.parallel_env``; a task's ``env``
dict). It is the same game as :class:`catmouse.env.CatMouseEnv`, with one home for every rule:

* physics: :class:`catmouse.core.physics.TiledWorlds`, rooms tiled in one pymunk Space, each room
  built often enough that the worlds spread over at least N tiles (``tile_per_world=True``, the
  default; in a fixed room, a tile a world), so that a world's step costs no more at large N;
  positions outside the physics are room-local;
* actions to forces, cat rules, rewards and episode ends: :mod:`catmouse.core.rules_numpy` (the array
  twins of :mod:`catmouse.core.rules`; tests check them against each other);
* observations and the global state: the array builders of :mod:`catmouse.core.observations`, range
  sensors :func:`catmouse.core.sensors.ray_distances_batch`;
* scripted agents (a task's cat, or a toy): the batched cats of
  :mod:`catmouse.behaviours.batched` and toys of :mod:`catmouse.behaviours.batched_toys`,
  ``scripted={agent: (name, params)}`` as in :attr:`catmouse.tasks.Task.scripted`.

The API, for arrays of N worlds (agents in the env's order, cats then ``mouse_0``):

``reset(seed=None) -> obs``
    Builds the batch (a fresh Space; with a seed, a fresh RNG) and starts an episode in every
    world. ``obs`` maps every agent to a float32 array (N, window · d) (the single env's
    observation for each world).
``step(actions) -> obs, rewards, terminated, truncated, info``
    ``actions`` maps every agent without a script to (N,) integers (discrete) or (N, 2) floats
    in [-1, 1] (continuous); a bad action raises ``ValueError`` naming the agent, the world and
    the value, before anything changes. ``rewards`` maps each agent to (N,) float64;
    ``terminated``/``truncated`` are (N,) bool (for all agents of a world together);
    ``info["end_reason"]`` is (N,) int, the index in :data:`catmouse.core.rules.END_REASONS` (0 while
    the episode goes on). Worlds that ended stay ended until :meth:`reset_worlds`; stepping them
    raises ``ValueError``.
``reset_worlds(mask) -> obs``
    Starts a new episode in the worlds where `mask` is True (the others go on untouched).
``state() -> (N, s)``
    The global state (``catmouse.core.observations.state_features``).
``pop_episodes() -> list``
    One dict per episode that finished since the last call, with the figures of
    :class:`catmouse.core.metrics.RecordEpisodeStatistics` (``length``, ``duration_s``,
    ``end_reason``, ``return_<agent>``, ``engaged_fraction``, ...) and the ``world``.
``frames``
    Env steps so far, all worlds together (N a ``step``), since the batch was made: with
    :meth:`pop_episodes` the ledger that the recorder of one world has too (not in a snapshot).
``snapshot() -> bytes``, ``restore(bytes)``, ``refresh()``
    Checkpoints mid-episode: everything the batch needs to go on, back, and a fresh Space
    under the same worlds (what a restore starts from, so that a run that refreshes where it
    snapshots goes on exactly as one restored from the snapshot).

Where it differs from N single envs, and why:

* One RNG for the batch, seeded by ``reset(seed=...)``: the whole batch is deterministic for a
  seed, each world is not on its own.
* Random furniture: the batch draws a pool of rooms once (``layout_pool``, default max(N, 64);
  ``rooms_per_world`` rooms of its own per world with several cats, whose discs collide), each
  room one draw of the single env's reset from its own seed spawned from the batch's: the spawn
  points on the bare floor, then the furniture around them (``catmouse.core.layouts.spawn_points``,
  ``random_layout``). An episode starts in a room of the pool, drawn at random, from its spawn
  points (the cat's heading is drawn afresh), so every episode's start is distributed as the
  single env's, from a finite pool. Drawing new furniture at every reset would cost 0.2 ms in the
  layout draw alone, more than 20 steps of a world. Fixed layouts spawn at every reset as the
  single env does.
* The Space is shared and not rebuilt between episodes (the single env builds a fresh one at
  every reset): so the batch agrees with the single env in distribution (a test plays the same
  scripted toy and cat on both), and its rules give identical values on identical states.
* Not supported: ``turn_taking=True`` (``ValueError``), a per-tick hook (the single env's
  ``on_substep``), reset options (placed agents), rendering; the batched cats script one cat.
"""

from __future__ import annotations

import math
import pickle
from dataclasses import dataclass, fields

import numpy as np

from catmouse.core import observations
from catmouse.core import rules_numpy
from catmouse.core.config import EnvConfig, make_config
from catmouse.core.layouts import Box, Circle, check_inside, living_room, random_layout, spawn_points
from catmouse.core.metrics import EpisodeLedger
from catmouse.core.params import Params
from catmouse.core.physics import TiledWorlds
from catmouse.core.rules import END_REASONS, N_ACTIONS
from catmouse.core.sensors import ray_distances_batch

__all__ = ["BatchEnv", "BatchState", "furniture_arrays"]


@dataclass
class BatchState:
    """The plain state of N worlds: :class:`catmouse.core.state.WorldState` on arrays.

    Shapes: (N, n+1) per agent (cats, then the toy), (N, n) per cat, (N,) per world. Units as in
    ``WorldState``; positions are room-local.
    """

    x: np.ndarray           # (N, n+1) m
    y: np.ndarray
    vx: np.ndarray          # (N, n+1) m/s
    vy: np.ndarray
    level_x: np.ndarray     # (N, n+1) int64 discrete velocity levels -2..2
    level_y: np.ndarray
    heading: np.ndarray     # (N, n) rad
    tiredness: np.ndarray   # (N, n)
    interest: np.ndarray    # (N, n) 0..1
    engaged: np.ndarray     # (N, n) bool
    since_engaged: np.ndarray  # (N, n) s
    paw_on_toy: np.ndarray  # (N, n) bool
    layout: np.ndarray      # (N,) int64: index of each world's furniture in BatchEnv.layouts
    step: np.ndarray        # (N,) int64 env steps this episode
    engaged_steps: np.ndarray  # (N,) int64
    session_complete: np.ndarray  # (N,) bool
    toy_contact: np.ndarray  # (N,) bool
    bumps: np.ndarray       # (N,) int64
    prohibited: np.ndarray  # (N,) int64
    catches: np.ndarray     # (N,) int64

    def rows(self, idx) -> "BatchState":
        """The state of the worlds `idx` only (copies)."""
        return BatchState(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})

    @classmethod
    def zeros(cls, n_worlds: int, n_cats: int) -> "BatchState":
        a, c = (n_worlds, n_cats + 1), (n_worlds, n_cats)
        f, i, b = np.float64, np.int64, bool
        return cls(x=np.zeros(a, f), y=np.zeros(a, f), vx=np.zeros(a, f), vy=np.zeros(a, f),
                   level_x=np.zeros(a, i), level_y=np.zeros(a, i), heading=np.zeros(c, f),
                   tiredness=np.zeros(c, f), interest=np.ones(c, f), engaged=np.zeros(c, b),
                   since_engaged=np.zeros(c, f), paw_on_toy=np.zeros(c, b), layout=np.zeros(n_worlds, i),
                   step=np.zeros(n_worlds, i), engaged_steps=np.zeros(n_worlds, i),
                   session_complete=np.zeros(n_worlds, b), toy_contact=np.zeros(n_worlds, b),
                   bumps=np.zeros(n_worlds, i), prohibited=np.zeros(n_worlds, i),
                   catches=np.zeros(n_worlds, i))


def furniture_arrays(layouts) -> tuple:
    """``(boxes, circles)``: (L, B, 4) bounds and (L, C, 3) ``(x, y, r)`` of every layout, padded
    with NaN rows (B and C at least 1)."""
    nb = max([sum(isinstance(s, Box) for s in lay) for lay in layouts] + [1])
    nc = max([sum(isinstance(s, Circle) for s in lay) for lay in layouts] + [1])
    boxes = np.full((len(layouts), nb, 4), np.nan)
    circles = np.full((len(layouts), nc, 3), np.nan)
    for k, lay in enumerate(layouts):
        b = [s.bounds for s in lay if isinstance(s, Box)]
        c = [(s.x, s.y, s.r) for s in lay if isinstance(s, Circle)]
        if b:
            boxes[k, :len(b)] = b
        if c:
            circles[k, :len(c)] = c
    return boxes, circles


def _distance_to_furniture(x, y, boxes, circles):
    """(K, T) distances of points (K, T) to the nearest piece of furniture of their room
    (`boxes` (K, B, 4), `circles` (K, C, 3)); inf in an empty room. As ``Box.distance`` and
    ``Circle.distance``: 0 inside."""
    px, py = x[..., None], y[..., None]
    b = boxes[:, None]
    dx = np.maximum(np.maximum(b[..., 0] - px, 0.0), px - b[..., 2])
    dy = np.maximum(np.maximum(b[..., 1] - py, 0.0), py - b[..., 3])
    c = circles[:, None]
    dc = np.maximum(np.hypot(px - c[..., 0], py - c[..., 1]) - c[..., 2], 0.0)
    d = np.concatenate([np.hypot(dx, dy), dc], axis=-1)
    return np.fmin.reduce(d, axis=-1, initial=np.inf)  # fmin: NaN rows (no piece) are skipped


def _episode_state(policy) -> dict:
    """The attributes of a batched policy that change while it plays: its arrays (and tuples of
    arrays) and plain numbers; its configuration objects (config, rooms, planners) are rebuilt."""
    out = {}
    for k, v in vars(policy).items():
        if isinstance(v, (np.ndarray, int, float, np.generic)) or (
                isinstance(v, tuple) and v and all(isinstance(x, np.ndarray) for x in v)):
            out[k] = v
    return out


class BatchEnv:
    """N worlds of one env config, stepped at once (see the module's docstring).

    Example (four worlds; every agent's actions are one array over the worlds):

    >>> env = BatchEnv(4, seed=0)
    >>> obs = env.reset()
    >>> {a: o.shape for a, o in obs.items()}
    {'cat_0': (4, 19), 'mouse_0': (4, 16)}
    >>> obs, rewards, terminated, truncated, infos = env.step({a: np.full(4, 4) for a in env.agents})
    >>> rewards["cat_0"].shape, terminated.shape
    ((4,), (4,))
    """

    def __init__(self, num_envs: int, seed: int | None = 0, scripted: dict | None = None,
                 layout_pool: int | None = None, rooms_per_world: int = 4, config: EnvConfig | None = None,
                 tile_per_world: bool = True, **overrides):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r}: must be a positive integer")
        if layout_pool is not None and (isinstance(layout_pool, bool) or not isinstance(layout_pool, int)
                                        or layout_pool < 1):
            raise ValueError(f"layout_pool={layout_pool!r}: must be a positive integer (or None)")
        if isinstance(rooms_per_world, bool) or not isinstance(rooms_per_world, int) or rooms_per_world < 1:
            raise ValueError(f"rooms_per_world={rooms_per_world!r}: must be a positive integer")
        if not isinstance(tile_per_world, bool):
            raise ValueError(f"tile_per_world={tile_per_world!r}: must be True or False")
        self.tile_per_world = tile_per_world
        """Each world plays in tiles of the physics' Space of its own (``TiledWorlds``'s option of
        that name: the cost per world does not grow with N); False puts every world of a room in one
        tile, as before the option existed (bit for bit)."""
        cfg = make_config(config, **overrides)
        if cfg.turn_taking:
            raise ValueError("turn_taking=True: the batched env moves all agents at once; use catmouse.env")
        if not isinstance(cfg.layout, str):
            check_inside(cfg.layout, cfg.room.width, cfg.room.height)
        self.config = cfg
        self.params = p = Params.of(cfg)
        self.num_envs = num_envs
        self.exclusive = p.n_cats > 1
        """Each world has rooms of its own (several cats collide with each other, so two worlds
        cannot share a room); with one cat all worlds draw their rooms from one pool."""
        self.rooms_per_world = rooms_per_world if cfg.layout == "random" else 1
        self.layout_pool = max(num_envs, 64) if layout_pool is None else layout_pool
        self.agents = list(cfg.agents)
        self.n_cats = p.n_cats
        self._sizes = [observations.obs_size(p, i) for i in range(len(self.agents))]
        ends = np.cumsum(self._sizes).tolist()
        self._slices = [(j - k, j) for k, j in zip(self._sizes, ends)]
        self.obs_sizes = {a: p.window * k for a, k in zip(self.agents, self._sizes)}
        """Length of each agent's (stacked) observation."""
        self.state_size = observations.state_size(p)
        self._scripted_spec = dict(scripted or {})
        for a, spec in self._scripted_spec.items():
            if a not in self.agents:
                raise ValueError(f"scripted[{a!r}]: not an agent of this env {self.agents}")
            if not (isinstance(spec, tuple) and len(spec) == 2 and isinstance(spec[1], dict)):
                raise ValueError(f"scripted[{a!r}]={spec!r}: must be (behaviour name, params dict)")
        self.free_agents = [a for a in self.agents if a not in self._scripted_spec]
        """The agents whose actions ``step`` takes (the others follow their scripts)."""
        self._draw_mean, self._draw_std = np.array(p.draw_mean), np.array(p.draw_std)
        self._seed = seed
        self.rng = None
        self.st = None
        self.frames = 0
        """Env steps so far, all worlds together (see the module docstring)."""

    # ------------------------------------------------------------------ build
    def _build(self, seed) -> None:
        cfg, p, N = self.config, self.params, self.num_envs
        root = np.random.SeedSequence(seed)
        self.rng = np.random.default_rng(root.spawn(1)[0])
        W, H = p.width, p.height
        self._spawns = None
        if cfg.layout == "random":
            # Each room is one draw of the single env's reset: spawn points on the bare floor,
            # then the furniture around them (catmouse.env.CatMouseEnv.reset); an episode in the
            # room starts from those points.
            room = cfg.room
            count = N * self.rooms_per_world if self.exclusive else self.layout_pool
            layouts, spawns = [], []
            for seq in root.spawn(count):
                g = np.random.default_rng(seq)
                pos = spawn_points(g, W, H, p.radius, p.n_cats, cfg.spawn_separation, (), cfg.layout)
                layouts.append(random_layout(g, W, H, [(x, y, r) for (x, y), r in zip(pos, p.radius)],
                                             room.random_count, room.random_size, room.max_coverage,
                                             clearance=cfg.cat_body.radius + 0.02))
                spawns.append(pos)
            self._spawns = np.array(spawns)  # (rooms, n+1, 2)
        else:
            fixed = () if cfg.layout == "empty" else (living_room(W, H) if cfg.layout == "living_room"
                                                      else tuple(cfg.layout))
            layouts = [fixed] * (N if self.exclusive else 1)
        self.layouts = tuple(layouts)
        """The rooms' furniture, one tuple of shapes per tile (``BatchState.layout`` indexes it)."""
        self._make_worlds()

    def _make_worlds(self) -> None:
        """The physics, the per-room arrays, a zero state and the scripted policies of the rooms
        in ``self.layouts``."""
        cfg, p, N = self.config, self.params, self.num_envs
        self.physics = self._new_physics()
        self._boxes_of, self._circles_of = furniture_arrays(self.layouts)
        self.st = BatchState.zeros(N, p.n_cats)
        self._hist = np.zeros((N,) + self._hist_shape(), dtype=np.float32)
        self._done = np.zeros(N, dtype=bool)
        self._ledger = EpisodeLedger(N, self.agents, p.dt)
        self._finished = []
        self._rays = None
        self._spawn_rays = None
        if self._spawns is not None and p.kinematic:  # each room's episodes start from its spawn points
            self._spawn_rays = self._rays_of(np.arange(len(self.layouts)), self._spawns[:, :, 0],
                                             self._spawns[:, :, 1])
        self.scripted = {}
        for a, (name, params) in self._scripted_spec.items():
            if a in cfg.cats:
                from catmouse.behaviours.batched import BATCHED_CATS as table
            else:
                from catmouse.behaviours.batched_toys import BATCHED_TOYS as table
            if name not in table:
                raise ValueError(f"scripted[{a!r}]={name!r}: not one of the batched behaviours "
                                 f"{sorted(table)}")
            self.scripted[a] = table[name](cfg, N, self.layouts, agent=a, **params)

    # ------------------------------------------------------------------ snapshots
    def snapshot(self) -> bytes:
        """Everything that decides how the batch goes on from here, as bytes (a pickle): the
        rooms, the RNG, the state, the episodes' figures so far and the scripted policies' episode
        state. :meth:`restore` of it continues exactly as :meth:`refresh` does (not as the batch
        would have without either: their Space is a fresh one)."""
        if self.st is None:
            raise ValueError("snapshot() before reset(): call reset() first")
        phys = self.physics
        state = {"format": 1, "seed": self._seed, "layouts": self.layouts, "spawns": self._spawns,
                 "rng": self.rng.bit_generator.state, "st": {f.name: getattr(self.st, f.name)
                                                             for f in fields(BatchState)},
                 "hist": self._hist, "done": self._done, "returns": self._ledger.returns,
                 "ep": self._ledger.counts, "prev_engaged": self._ledger.prev_engaged,
                 "finished": self._finished, "bodies": phys.read(), "touching": phys.touching,
                 "policies": {a: _episode_state(pol) for a, pol in self.scripted.items()}}
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    def restore(self, blob: bytes) -> None:
        """Continue from a :meth:`snapshot` (of a batch of the same config and size)."""
        try:
            s = pickle.loads(blob)
            if s.get("format") != 1 or s["hist"].shape != (self.num_envs,) + self._hist_shape():
                raise ValueError("another batch size or config")
        except Exception as e:
            raise ValueError(f"BatchEnv.restore: not a snapshot of this batch ({e})") from None
        self._seed, self.layouts, self._spawns = s["seed"], s["layouts"], s["spawns"]
        self._make_worlds()
        self.rng = np.random.default_rng()
        self.rng.bit_generator.state = s["rng"]
        self.st = BatchState(**s["st"])
        self._hist, self._done, self._finished = s["hist"], s["done"], s["finished"]
        ledger = self._ledger
        ledger.returns, ledger.counts, ledger.prev_engaged = s["returns"], s["ep"], s["prev_engaged"]
        for a, pol in self.scripted.items():
            vars(pol).update(s["policies"][a])
        # each world's tile follows from its room (a snapshot's "tile", before tile_per_world, too)
        self._place_bodies(self.physics.tiles_of(np.arange(self.num_envs), self.st.layout), s["bodies"],
                           s["touching"])

    def refresh(self) -> None:
        """Rebuild the Space and put every body back where it is, moving as it moves: what
        :meth:`restore` does, so that a run that snapshots at a checkpoint and refreshes goes on
        exactly as one resumed from that snapshot."""
        phys = self.physics
        bodies, tile, touching = phys.read(), phys.tile.copy(), phys.touching
        self.physics = self._new_physics()
        self._place_bodies(tile, bodies, touching)

    def _new_physics(self) -> TiledWorlds:
        """A fresh Space with the tiles of the rooms in ``self.layouts``."""
        p = self.params
        return TiledWorlds(p.width, p.height, self.layouts, self.num_envs, p.radius, p.mass,
                           toy_passes_furniture=p.dot, cats_collide=self.exclusive,
                           tile_per_world=self.tile_per_world)

    def _place_bodies(self, tile, bodies, touching) -> None:
        """Every world's bodies into `tile` (N,), at room-local `bodies` ``(x, y, vx, vy)``."""
        x, y, vx, vy = bodies
        worlds = np.arange(self.num_envs)
        self.physics.place(worlds, tile, x, y, vx, vy, carried_contacts=touching)
        self._rays = None

    def _hist_shape(self) -> tuple:
        return (self.params.window, sum(self._sizes))

    def observations(self) -> dict:
        """Every agent's current observations (what the last step or reset returned)."""
        return self._obs()

    # ------------------------------------------------------------------ episodes
    def reset(self, seed=None):
        """A fresh batch (new Space; a new RNG when `seed` is given, or before the first reset)
        with an episode started in every world. Returns the observations."""
        if seed is not None:
            self._seed = seed
        elif self.rng is not None:
            seed = int(self.rng.integers(2 ** 63))
        self._build(self._seed if seed is None else seed)
        return self.reset_worlds(np.ones(self.num_envs, dtype=bool))

    def reset_worlds(self, mask):
        """Start new episodes in the worlds where `mask` (N,) is True; returns every world's
        observations (the others' as they were)."""
        if self.st is None:
            raise ValueError("reset_worlds() before reset(): call reset() first")
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"reset_worlds: mask has shape {mask.shape}, expected ({self.num_envs},)")
        worlds = np.flatnonzero(mask)
        if len(worlds):
            self._start(worlds)
            for a, policy in self.scripted.items():
                policy.reset(mask, self.rng)
            self._push_interest()
            self._rays = None
            rows = self.st.rows(worlds)
            rays = None if self._spawn_rays is None else self._spawn_rays[rows.layout]
            self._hist[worlds] = self._observe_flat(rows, rays)[:, None, :]
        return self._obs()

    def _push_interest(self) -> None:
        """The scripted cats' interest into the state (``ScriptedDriver`` does it for the single env)."""
        for c, cat in enumerate(self.agents[:self.n_cats]):
            if cat in self.scripted:
                self.st.interest[:, c] = self.scripted[cat].interest

    def _start(self, worlds) -> None:
        """New episodes in `worlds`: a room, spawn points, headings; the state and the episode's
        figures back to their start."""
        p, st, rng = self.params, self.st, self.rng
        K, n = len(worlds), p.n_cats
        M = self.rooms_per_world
        if self.exclusive:  # each world in rooms of its own: M of them, world k's are k*M .. k*M+M-1
            lay = worlds * M + (rng.integers(M, size=K) if M > 1 else 0)
        else:
            lay = rng.integers(len(self.layouts), size=K)
        tiles = self.physics.tiles_of(worlds, lay)
        if self._spawns is not None:
            x, y = self._spawns[lay, :, 0], self._spawns[lay, :, 1]
        else:
            x, y = self._spawn(lay)
        self.physics.place(worlds, tiles, x, y)
        st.layout[worlds] = lay
        st.x[worlds], st.y[worlds] = x, y
        for a in (st.vx, st.vy, st.level_x, st.level_y, st.tiredness, st.step, st.engaged_steps, st.bumps,
                  st.prohibited, st.catches):
            a[worlds] = 0
        st.heading[worlds] = rng.uniform(-math.pi, math.pi, size=(K, n))
        st.interest[worlds] = 1.0
        st.engaged[worlds] = False
        st.paw_on_toy[worlds] = False
        st.since_engaged[worlds] = p.since_engaged_max
        st.session_complete[worlds] = False
        st.toy_contact[worlds] = False
        self._done[worlds] = False
        self._ledger.start(worlds)

    def _spawn(self, lay, tries: int = 8):
        """Spawn points (K, n+1) on the free floor of rooms `lay` (K,): the cats first, apart,
        then the toy at least ``spawn_separation`` from every cat (as the single env's ``_spawn``);
        `tries` candidates a round, redrawn for the worlds that found none."""
        p, rng, cfg = self.params, self.rng, self.config
        K, n = len(lay), p.n_cats
        x, y = np.zeros((K, n + 1)), np.zeros((K, n + 1))
        boxes, circles = self._boxes_of[lay], self._circles_of[lay]
        for i, r in enumerate(p.radius):
            todo = np.arange(K)
            for _ in range(1000):
                cx = r + (p.width - 2 * r) * rng.random((len(todo), tries))
                cy = r + (p.height - 2 * r) * rng.random((len(todo), tries))
                ok = _distance_to_furniture(cx, cy, boxes[todo], circles[todo]) >= r + 0.02
                for j in range(i):
                    d = np.hypot(cx - x[todo, j:j + 1], cy - y[todo, j:j + 1])
                    ok &= d >= (cfg.spawn_separation if i == n else 2 * r + 0.05)
                found = ok.any(axis=1)
                first = ok.argmax(axis=1)
                rows = np.flatnonzero(found)
                x[todo[rows], i] = cx[rows, first[rows]]
                y[todo[rows], i] = cy[rows, first[rows]]
                todo = todo[~found]
                if not len(todo):
                    break
            else:
                raise ValueError(f"layout={cfg.layout!r}: no free floor to spawn {self.agents[i]}")
        return x, y

    # ------------------------------------------------------------------ step
    def _actions(self, actions) -> list:
        """Every agent's actions, validated: (N,) int64 or (N, 2) float64 per agent."""
        if not isinstance(actions, dict):
            raise ValueError(f"actions={type(actions).__name__}: must be a dict {{agent: array}}")
        for a in actions:
            if a not in self.free_agents:
                why = "it follows a script" if a in self.scripted else "not an agent of this env"
                raise ValueError(f"action for agent {a!r}: {why} (agents that take actions: "
                                 f"{self.free_agents})")
        N = self.num_envs
        out = []
        for a in self.agents:
            if a in self.scripted:  # one that ``observes`` acts on its observation, not the state
                pol = self.scripted[a]
                act = pol.act(self._obs()[a] if getattr(pol, "observes", False) else self.st, self.rng)
            elif a in actions:
                act = np.asarray(actions[a])
            else:
                raise ValueError(f"no action for agent {a!r}")
            if self.params.discrete:
                if act.shape != (N,) or act.dtype.kind not in "iu":
                    raise ValueError(f"actions for agent {a!r}: shape {act.shape} dtype {act.dtype}, "
                                     f"expected ({N},) integers in 0..{N_ACTIONS - 1}")
                bad = (act < 0) | (act >= N_ACTIONS)
            else:
                if act.shape != (N, 2) or act.dtype.kind != "f":
                    raise ValueError(f"actions for agent {a!r}: shape {act.shape} dtype {act.dtype}, "
                                     f"expected ({N}, 2) floats in [-1, 1]")
                act = act.astype(np.float64)
                bad = ~((act >= -1.0) & (act <= 1.0)).all(axis=1)  # NaN fails both
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise ValueError(f"action for agent {a!r} in world {k}: {act[k].tolist()!r} is "
                                 "outside its space "
                                 f"({'Discrete(9)' if self.params.discrete else 'Box(-1, 1, (2,))'}) "
                                 "or not finite")
            out.append(act)
        return out

    def _forces(self, acts):
        """(N, n+1) forces of the actions (discrete ones update the velocity levels)."""
        p, st = self.params, self.st
        fx, fy = np.empty_like(st.x), np.empty_like(st.x)
        for i, act in enumerate(acts):
            if p.discrete:
                d = rules_numpy.ACTION_DELTAS[act]
                st.level_x[:, i] = rules_numpy.next_level(st.level_x[:, i], d[:, 0])
                st.level_y[:, i] = rules_numpy.next_level(st.level_y[:, i], d[:, 1])
                tx, ty = rules_numpy.target_velocity_discrete(st.level_x[:, i], st.level_y[:, i], p.v_max[i])
            else:
                tx, ty = rules_numpy.target_velocity_continuous(act[:, 0], act[:, 1], p.v_max[i])
            fx[:, i], fy[:, i] = rules_numpy.control_force(st.vx[:, i], st.vy[:, i], tx, ty,
                                                           p.dt, p.a_max[i], p.mass[i])
        return fx, fy

    def step(self, actions):
        if self.st is None:
            raise ValueError("step() before reset(): call reset() first")
        if self._done.any():
            k = int(np.flatnonzero(self._done)[0])
            raise ValueError(f"world {k} has ended: call reset_worlds(mask) for the ended worlds "
                             "before step()")
        p, st = self.params, self.st
        acts = self._actions(actions)
        self._push_interest()
        fx, fy = self._forces(acts)
        phys = self.physics
        phys.clear_events()
        phys.step(fx, fy, p.dt_physics, p.substeps)
        st.x, st.y, st.vx, st.vy = phys.read()
        st.step += 1
        self.frames += self.num_envs
        st.toy_contact = phys.toy_contact.copy()
        st.bumps = phys.toy_bumps.copy()
        self._rays = None
        samples = self._draw_mean + self._draw_std * self.rng.standard_normal((self.num_envs, p.n_draws))
        res = rules_numpy.advance(st, p, samples, self._boxes_of[st.layout], self._circles_of[st.layout])
        rewards = {}
        for c, a in enumerate(self.agents[:p.n_cats]):
            rewards[a] = sum(t[:, c] for t in res.cat_terms.values())
        rewards[self.agents[-1]] = sum(res.toy_terms.values())
        flat = self._observe_flat()
        self._hist[:, :-1] = self._hist[:, 1:]
        self._hist[:, -1] = flat
        terminated = res.reason > 0
        truncated = res.truncated
        reason = np.where(truncated, END_REASONS.index("time_limit"), res.reason)
        self._record(rewards, reason)
        self._done = terminated | truncated
        info = {"end_reason": reason, "reward_terms": {"cats": res.cat_terms, "toy": res.toy_terms},
                "tiredness": st.tiredness.copy(), "engaged": st.engaged.copy(),
                "interest": st.interest.copy(), "bumps": st.bumps.copy(), "contact": st.toy_contact.copy(),
                "prohibited": st.prohibited.copy(), "catches": st.catches.copy()}
        return self._obs(), rewards, terminated, truncated, info

    def _record(self, rewards, reason) -> None:
        """The episode figures of every world (:class:`catmouse.core.metrics.EpisodeLedger`); a
        row for each episode that ended."""
        st = self.st
        self._ledger.add(rewards, st.bumps, st.prohibited, st.catches, st.engaged.any(axis=1))
        ended = np.flatnonzero(reason)
        if len(ended):  # a scripted policy may add columns (the population cat: cat, day, session)
            extra = {k: v for pol in self.scripted.values() if hasattr(pol, "episode_columns")
                     for k, v in pol.episode_columns(ended).items()}
            self._finished += self._ledger.rows(ended, st.step[ended].tolist(),
                                                [END_REASONS[r] for r in reason[ended].tolist()], world=True,
                                                extra=extra)

    def pop_episodes(self) -> list:
        """The figures of the episodes that finished since the last call (see the docstring)."""
        out, self._finished = self._finished, []
        return out

    # ------------------------------------------------------------------ observations
    def rays(self) -> np.ndarray:
        """(N, n+1, 8) range-sensor distances of every agent (cached per step)."""
        if self._rays is None:
            self._rays = self._rays_of(self.st.layout, self.st.x, self.st.y)
        return self._rays

    def _rays_of(self, layout, x, y) -> np.ndarray:
        """(K, n+1, 8) range-sensor distances of agents at `x`, `y` (K, n+1) in rooms `layout` (K,)."""
        p = self.params
        K, A = x.shape
        b = np.repeat(self._boxes_of[layout], A, axis=0)
        c = np.repeat(self._circles_of[layout], A, axis=0)
        return ray_distances_batch(x.ravel(), y.ravel(), b, c, p.width, p.height).reshape(K, A, 8)

    def _observe_flat(self, st=None, rays=None) -> np.ndarray:
        """Every agent's newest observation vector, one row per world (of `st`, default all;
        `rays`: theirs where they are known, as at a room's spawn points)."""
        p = self.params
        if st is None:
            st, rays = self.st, (self.rays() if p.kinematic else None)
        elif rays is None and p.kinematic:
            rays = self._rays_of(st.layout, st.x, st.y)
        if p.kinematic:
            vals = observations.kinematic_batch(st, rays, p)
        else:
            vals = observations.playmeow_batch(st, p)
        return observations.as_array_batch(vals)

    def _obs(self) -> dict:
        N = self.num_envs
        return {a: self._hist[:, :, i:j].reshape(N, -1).copy()
                for a, (i, j) in zip(self.agents, self._slices)}

    def state(self) -> np.ndarray:
        """(N, s) float32: every world's global state (``catmouse.core.observations.state_features``)."""
        if self.st is None:
            raise ValueError("state() before reset(): call reset() first")
        return observations.as_array_batch(observations.global_state_batch(self.st, self.rays(), self.params))
