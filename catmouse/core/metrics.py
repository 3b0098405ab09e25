"""Every per-episode metric, defined in one place (SPEC §5, from both papers), and computed in
one: :class:`EpisodeLedger`, the running figures of N episodes at once, which both the batched
env (:class:`catmouse.envs.batched.BatchEnv`, its N worlds) and :class:`RecordEpisodeStatistics`
(one world) feed. The recorder is wrapped around whatever steps the env (the env itself or a
:class:`~catmouse.behaviours.ScriptedDriver`), as Gymnasium's ``RecordEpisodeStatistics`` is.

Units: seconds, metres; one env step is ``dt = 1/control_hz`` s (0.1 s by default).

``length``
    env steps in the episode.
``duration_s``
    ``length · dt``: how long the session lasted. Game of Cat and Mouse's evaluation criterion
    ("the longer the toy engaged the cat before an episode terminates"), its Figure 2.
``return_<agent>``
    undiscounted sum of the agent's rewards over the episode (each step's reward is the sum of
    its Gaussian terms, ``infos[agent]["reward_terms"]``).
``avg_reward_<agent>``
    ``return / length``: the average reward per step (Game of Cat and Mouse's Figure 3).
``end_reason``
    ``caught``, ``bump``, ``abandoned``, ``cat_tired`` or ``time_limit`` (the env's
    ``infos[agent]["end_reason"]``).
``caught``
    1 when the episode ended ``caught`` (the cat's paw reached a toy mouse), else 0; its mean over
    episodes is the **catch rate**. A laser dot cannot be caught, so for a dot it is always 0.
``catches``
    catch events: steps at which a cat's paw newly reached the toy (the env's
    ``infos["mouse_0"]["catches"]`` summed). For a dot the session goes on after each.
``bumps``
    new toy contacts with a wall or furniture (the env's ``infos["mouse_0"]["bumps"]`` summed).
``prohibited``
    prohibited-zone events (toy in a keep-out polygon; a dot over furniture or within
    ``HEAD_KEEP_OUT`` = 0.20 m of the cat's head), the env's ``infos["mouse_0"]["prohibited"]``
    summed over steps.
``engaged_fraction``
    fraction of the episode's steps at which at least one cat is **engaged**. Engaged (SPEC §5,
    the env's ``infos[cat]["engaged"]``): the cat faces the toy (its heading within 45° of the
    direction to the toy) and closes on it faster than 0.2 m/s, or it is within 0.3 m of the toy
    while interested (interest > 0.3).
``engagement_s``
    seconds engaged: engaged steps · dt (PlayMeow's "engagement duration").
``engagements``
    engagement onsets: steps at which some cat becomes engaged after a step where none was (the
    first step counts when a cat is engaged at once): PlayMeow's "engagement triggers".

With ``behaviour=True`` the recorder also follows the bodies (``env.world``) for three more:

``path_m``
    metres the toy travelled: the sum of its displacement per step.
``path_efficiency``
    ``engagements / path_m`` (triggers per metre of toy path, PlayMeow §IV-H); NaN when the toy
    did not move.
``response_latency_s``
    PlayMeow's "time between changes in the cat's behaviour and the system's adaptation". An
    *event* is a step t at which a cat's engagement flips (engaged ↔ not), or at which its speed
    has halved or doubled against 0.5 s earlier (``s(t) / s(t − k)`` ≥ 2 or ≤ 1/2 with
    ``k = round(0.5 s / dt)`` and speeds floored at 0.05 m/s, counted when the condition starts
    to hold, not at every step it holds). The *response* to an event at t is the first later step
    u at which the toy's heading differs from its heading at t by more than 30° (both speeds above
    0.05 m/s) or its speed differs from its speed at t by more than half (floored at 0.05 m/s).
    The latency is ``(u − t) · dt``; an event with no response before the episode ends is
    censored and dropped. Per episode: the median latency over its events; NaN with none.
"""

from __future__ import annotations

import math

import numpy as np

SPEED_FLOOR = 0.05
"""m/s: speeds below this count as this in ratios (the env's sedentary threshold)."""
EVENT_WINDOW_S = 0.5
TURN_DEG = 30.0

EPISODE_METRICS = ("duration_s", "length", "caught", "catches", "bumps", "prohibited", "engaged_fraction",
                   "engagement_s", "engagements")
"""The per-episode metrics every recorder gives (with ``end_reason``, ``return_<agent>`` and
``avg_reward_<agent>``)."""
BEHAVIOUR_METRICS = ("path_m", "path_efficiency", "response_latency_s")
"""The further metrics of a recorder with ``behaviour=True``."""


def _ratio_changed(s, s0):
    r = max(s, SPEED_FLOOR) / max(s0, SPEED_FLOOR)
    return r >= 2.0 or r <= 0.5


def behaviour_events(engaged, speed, dt: float) -> list:
    """Steps at which one cat's behaviour changes (see ``response_latency_s`` above).

    `engaged` (bools) and `speed` (m/s) are per step of the episode, index 0 being the first step.
    """
    k = max(1, round(EVENT_WINDOW_S / dt))
    events = []
    was = False
    for t in range(1, len(speed)):
        flip = bool(engaged[t]) != bool(engaged[t - 1])
        cond = t >= k and _ratio_changed(speed[t], speed[t - k])
        if flip or (cond and not was):
            events.append(t)
        was = cond
    return events


def response_latency(events, toy_vx, toy_vy, dt: float) -> float:
    """Median latency (s) of the toy's responses to `events` (step indices); NaN with none."""
    cos_turn = math.cos(math.radians(TURN_DEG))
    out = []
    n = len(toy_vx)
    for t in events:
        vx0, vy0 = toy_vx[t], toy_vy[t]
        s0 = math.hypot(vx0, vy0)
        base = max(s0, SPEED_FLOOR)
        for u in range(t + 1, n):
            vx, vy = toy_vx[u], toy_vy[u]
            s = math.hypot(vx, vy)
            if abs(max(s, SPEED_FLOOR) - base) > 0.5 * base:
                break
            if s0 > SPEED_FLOOR and s > SPEED_FLOOR and (vx * vx0 + vy * vy0) / (s * s0) < cos_turn:
                break
        else:
            continue
        out.append((u - t) * dt)
    return float(np.median(out)) if out else math.nan


class EpisodeLedger:
    """The running figures of N episodes at once, one per world, and their rows when they end:
    the one computation of the metrics above but the behaviour ones (``return_<agent>``,
    ``avg_reward_<agent>``, ``length``, ``duration_s``, ``end_reason``, ``caught``, ``catches``,
    ``bumps``, ``prohibited``, ``engaged_fraction``, ``engagement_s``, ``engagements``).
    :class:`RecordEpisodeStatistics` feeds one of one world (the episode's steps at once, when it
    ends: cheaper than numpy per step); :class:`catmouse.envs.batched.BatchEnv` one of its N worlds,
    step by step.

    Its arrays are the state to checkpoint: :attr:`returns` (N, agents) float64, :attr:`counts`
    (``bumps``, ``prohibited``, ``catches``, ``engaged`` steps, ``onsets``: (N,) int64) and
    :attr:`prev_engaged` (N,) bool. A return is its rewards summed one step at a time, in step
    order, however many steps come at once.
    """

    COUNTS = ("bumps", "prohibited", "catches", "engaged", "onsets")

    def __init__(self, n_worlds: int, agents, dt: float):
        self.agents = list(agents)
        self.dt = dt
        self.returns = np.zeros((n_worlds, len(self.agents)))
        self.counts = {k: np.zeros(n_worlds, dtype=np.int64) for k in self.COUNTS}
        self.prev_engaged = np.zeros(n_worlds, dtype=bool)

    def start(self, worlds) -> None:
        """New episodes in `worlds` (indices or a mask): their figures back to zero."""
        self.returns[worlds] = 0.0
        for v in self.counts.values():
            v[worlds] = 0
        self.prev_engaged[worlds] = False

    def add(self, rewards, bumps, prohibited, catches, engaged) -> None:
        """One step of every world: `rewards` {agent: (N,)} (an agent missing from it gets
        nothing), the toy's new `bumps`, `prohibited` and `catches` events (N,), and whether some
        cat is `engaged` (N,) bool (numbers where N is 1)."""
        self.add_steps({a: np.reshape(r, (1, -1)) for a, r in rewards.items()},
                       *(np.reshape(x, (1, -1)) for x in (bumps, prohibited, catches, engaged)))

    def add_steps(self, rewards, bumps, prohibited, catches, engaged) -> None:
        """T steps of every world, in step order: `rewards` {agent: (T, N)}, `bumps`,
        `prohibited`, `catches` (T, N) and `engaged` (T, N) bool. A return adds its rewards one
        step at a time (``np.add.accumulate``), so T steps at once give the bits of T calls of
        :meth:`add`."""
        for j, a in enumerate(self.agents):
            if a in rewards:
                r = np.asarray(rewards[a], dtype=np.float64)
                self.returns[:, j] = np.add.accumulate(np.concatenate([self.returns[None, :, j], r]),
                                                       axis=0)[-1]
        c = self.counts
        c["bumps"] += np.sum(bumps, axis=0, dtype=np.int64)
        c["prohibited"] += np.sum(prohibited, axis=0, dtype=np.int64)
        c["catches"] += np.sum(catches, axis=0, dtype=np.int64)
        e = np.asarray(engaged, dtype=bool)
        if len(e):
            before = np.concatenate([self.prev_engaged[None], e[:-1]])
            c["engaged"] += e.sum(axis=0, dtype=np.int64)
            c["onsets"] += (e & ~before).sum(axis=0, dtype=np.int64)
            self.prev_engaged[:] = e[-1]

    def rows(self, worlds, lengths, end_reasons, world: bool = False, extra: dict | None = None) -> list:
        """One dict per world of `worlds` (indices) whose episode ended after `lengths` steps
        (ints) for `end_reasons` (strs): the metrics above, in Python ints and floats (as json and
        csv take them); ``world`` first with `world`; the columns of `extra` ({name: one value a
        row}) before the returns."""
        dt, c = self.dt, self.counts
        worlds = np.asarray(worlds)
        n = list(lengths)
        engaged = c["engaged"][worlds].tolist()
        cols = {"world": worlds.tolist()} if world else {}
        cols.update({"length": n, "duration_s": [k * dt for k in n], "end_reason": list(end_reasons),
                     "caught": [int(r == "caught") for r in end_reasons],
                     "catches": c["catches"][worlds].tolist(), "bumps": c["bumps"][worlds].tolist(),
                     "prohibited": c["prohibited"][worlds].tolist(),
                     "engaged_fraction": [e / max(k, 1) for e, k in zip(engaged, n)],
                     "engagement_s": [e * dt for e in engaged], "engagements": c["onsets"][worlds].tolist()})
        cols.update(extra or {})
        for j, a in enumerate(self.agents):
            ret = self.returns[worlds, j].tolist()
            cols[f"return_{a}"] = ret
            cols[f"avg_reward_{a}"] = [r / max(k, 1) for r, k in zip(ret, n)]
        names = list(cols)
        return [dict(zip(names, row)) for row in zip(*cols.values())]


class RecordEpisodeStatistics:
    """Wraps a stepper and measures each episode it plays (the metrics above).

    ``stepper`` is a :class:`catmouse.env.CatMouseEnv` or anything with its ``reset`` and
    ``step`` (a :class:`~catmouse.behaviours.ScriptedDriver`; its ``env`` is then the env);
    ``reset`` and ``step`` pass through unchanged, and any other attribute is the stepper's.
    After the step that ends an episode, :attr:`episode` holds that episode's metrics (a dict)
    and :attr:`episodes` counts the episodes finished. With ``behaviour=True`` it also reads the
    bodies from ``env.world`` after every step, for ``path_m``, ``path_efficiency`` and
    ``response_latency_s`` (costlier: for evaluations).

    Its ledger is the batched env's (:class:`catmouse.envs.batched.BatchEnv`): :meth:`pop_episodes`
    (the metrics of the episodes finished since the last call) and :attr:`frames` (env steps so far).
    """

    def __init__(self, stepper, behaviour: bool = False):
        self.stepper = stepper
        self.env = getattr(stepper, "env", stepper)
        self.behaviour = behaviour
        cfg = self.env.config
        self.dt = cfg.dt
        self.agents = list(cfg.agents)
        self.cats = list(cfg.cats)
        self.toy = self.agents[-1]
        self.ledger = EpisodeLedger(1, self.agents, self.dt)
        """Computes the episode's row (one world) from its steps, kept as lists until it ends."""
        self.length = 0
        self.episode = None
        """The metrics of the last finished episode (None before the first ends)."""
        self.episodes = 0
        self.frames = 0
        """Env steps stepped through the recorder since it was made."""
        self._finished = []

    def __getattr__(self, name):
        return getattr(self.stepper, name)

    def reset(self, seed=None, options=None):
        out = self.stepper.reset(seed=seed, options=options)
        self.length = 0
        # bumps, prohibited, catches, engaged, rewards
        self._steps = ([], [], [], [], {a: [] for a in self.agents})
        if self.behaviour:
            st, n = self.env.world, len(self.cats)
            self.path = 0.0
            self.last = (st.x[n], st.y[n])
            self.cat_engaged = [[] for _ in range(n)]
            self.cat_speed = [[] for _ in range(n)]
            self.toy_v = ([], [])
        return out

    def step(self, actions=None):
        out = self.stepper.step(actions)
        _, rewards, _, _, infos = out
        self.length += 1
        self.frames += 1
        toy = infos[self.toy]
        bumps, prohibited, catches, engaged, rew = self._steps
        bumps.append(toy["bumps"])
        prohibited.append(toy["prohibited"])
        catches.append(toy["catches"])
        engaged.append(any(infos[c]["engaged"] for c in self.cats))
        for a, v in rew.items():
            v.append(rewards.get(a, 0.0))  # + 0.0 changes no sum that starts at 0.0
        if self.behaviour:
            self._follow(infos)
        if not self.env.agents:
            self.episode = self._finish(toy["end_reason"])
            self.episodes += 1
            self._finished.append(self.episode)
        return out

    def pop_episodes(self) -> list:
        """The metrics of the episodes that finished since the last call (one dict each, as
        :attr:`episode`), oldest first."""
        out, self._finished = self._finished, []
        return out

    def _follow(self, infos):
        st, n = self.env.world, len(self.cats)
        for c, cat in enumerate(self.cats):
            self.cat_engaged[c].append(bool(infos[cat]["engaged"]))
            self.cat_speed[c].append(math.hypot(st.vx[c], st.vy[c]))
        x, y = st.x[n], st.y[n]
        self.path += math.hypot(x - self.last[0], y - self.last[1])
        self.last = (x, y)
        self.toy_v[0].append(st.vx[n])
        self.toy_v[1].append(st.vy[n])

    def _finish(self, end_reason) -> dict:
        bumps, prohibited, catches, engaged, rew = self._steps
        self.ledger.start([0])
        self.ledger.add_steps({a: np.array(v)[:, None] for a, v in rew.items()},
                              *(np.array(x)[:, None] for x in (bumps, prohibited, catches, engaged)))
        extra = None
        if self.behaviour:
            onsets = int(self.ledger.counts["onsets"][0])
            events = sorted({t for c in range(len(self.cats))
                             for t in behaviour_events(self.cat_engaged[c], self.cat_speed[c], self.dt)})
            extra = {"path_m": [self.path],
                     "path_efficiency": [onsets / self.path if self.path > 1e-9 else math.nan],
                     "response_latency_s": [response_latency(events, self.toy_v[0], self.toy_v[1], self.dt)]}
        for pol in getattr(self.stepper, "policies", {}).values():  # the population cat: cat, day, session
            if hasattr(pol, "episode_columns"):
                extra = {**(extra or {}), **{k: [v] for k, v in pol.episode_columns().items()}}
        return self.ledger.rows([0], [self.length], [end_reason], extra=extra)[0]
