"""Every metric of the benchmarks, defined in one place (SPEC §5, from both papers).

Units: seconds, metres; one env step is ``dt = 1/control_hz`` s (0.1 s by default).

Per episode (training rows in ``episodes.csv``; evaluation episodes in ``eval.json``)
--------------------------------------------------------------------------------------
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
    1 when the episode ended ``caught`` (the cat's paw reached the toy), else 0; its mean over
    episodes is the **catch rate**.
``bumps``
    new toy contacts with a wall or furniture (the env's ``infos["mouse_0"]["bumps"]`` summed).
``prohibited``
    prohibited-zone events (toy in a keep-out polygon; a dot over furniture or within 0.05 m of
    the cat's head), the env's ``infos["mouse_0"]["prohibited"]`` summed over steps.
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

Evaluation (``eval.json``)
--------------------------
The final policy (greedy for the tabular learners) plays ``eval_episodes`` episodes on held-out
env seeds (``benchmarks.tasks.eval_env_seeds``: disjoint from every training seed). Each metric
above is summarised over those episodes as ``{"mean", "ci95": [lo, hi], "n"}``: the mean and a
95 % Student-t interval of the mean (``mean ± t(0.975, n−1) · sd / √n``) over the episodes with a
finite value (NaN latencies and efficiencies are left out; ``n`` counts the rest). ``end_reasons``
counts how the episodes ended.

Learning curve
--------------
``episodes.csv`` is the learning curve: every metric of a training episode against the
``episode`` number and the cumulative env ``steps`` at its end. ``eval.json`` adds
``learning_curve``: the means of ``duration_s`` and ``return_<agent>`` over training episodes in
20 equal bins of env steps, so curves of several seeds line up.

Across seeds (``python -m benchmarks.report``)
----------------------------------------------
Each run contributes one number per metric: its evaluation mean. The report gives the mean of
those over seeds with a 95 % Student-t interval over seeds (``n`` = number of seeds).
"""

from __future__ import annotations

import math

import numpy as np

SPEED_FLOOR = 0.05
"""m/s: speeds below this count as this in ratios (the env's sedentary threshold)."""
EVENT_WINDOW_S = 0.5
TURN_DEG = 30.0
CURVE_BINS = 20

EPISODE_METRICS = ("duration_s", "length", "caught", "bumps", "prohibited", "engaged_fraction",
                   "engagement_s", "engagements", "path_m", "path_efficiency", "response_latency_s")
"""Per-episode evaluation metrics (with ``return_<agent>`` and ``avg_reward_<agent>``)."""


def mean_ci(values, confidence: float = 0.95) -> dict:
    """``{"mean", "ci95": [lo, hi], "n"}`` of the finite `values`: a Student-t interval of the
    mean. An interval needs two values: with fewer its bounds are NaN."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = int(a.size)
    if n == 0:
        return {"mean": math.nan, "ci95": [math.nan, math.nan], "n": 0}
    m = float(a.mean())
    if n < 2:
        return {"mean": m, "ci95": [math.nan, math.nan], "n": n}
    from scipy.stats import t
    half = float(t.ppf(0.5 + confidence / 2, n - 1) * a.std(ddof=1) / math.sqrt(n))
    return {"mean": m, "ci95": [m - half, m + half], "n": n}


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


class EpisodeTally:
    """One training episode's figures for ``episodes.csv``, added up step by step from the step's
    rewards and infos alone (the light sibling of :class:`EpisodeTracker`, which evaluation uses
    and which reads the env's state for its behaviour metrics).

    ``add(rewards, infos)`` after every env step; then ``session.end_episode(*tally.row(), extras)``.
    It counts the steps, every agent's return, the toy's bumps and prohibited-zone events, and the
    steps in which at least one cat was engaged; the end reason is the toy's last one.
    """

    __slots__ = ("agents", "cats", "returns", "length", "bumps", "prohibited", "engaged", "end_reason")

    def __init__(self, agents):
        self.agents = list(agents)
        self.cats = [a for a in self.agents if a.startswith("cat")]
        self.returns = dict.fromkeys(self.agents, 0.0)
        self.length = self.bumps = self.prohibited = self.engaged = 0
        self.end_reason = None

    def add(self, rewards: dict, infos: dict) -> None:
        self.length += 1
        returns = self.returns
        for a in self.agents:
            returns[a] += rewards[a]
        im = infos["mouse_0"]
        self.bumps += im["bumps"]
        self.prohibited += im["prohibited"]
        self.end_reason = im["end_reason"]
        for c in self.cats:
            if infos[c]["engaged"]:
                self.engaged += 1
                break

    def row(self) -> tuple:
        """``(length, returns, end_reason, bumps, prohibited, engaged steps)``: the arguments of
        :meth:`benchmarks.experiment.Session.end_episode` before its extras."""
        return self.length, self.returns, self.end_reason, self.bumps, self.prohibited, self.engaged


class EpisodeTracker:
    """Collects one evaluation episode's metrics from the env's state after every step.

    ``reset(env)`` after ``env.reset``; ``step(env, rewards, infos)`` after each ``env.step``;
    ``finish(end_reason) -> dict`` of the per-episode metrics above.
    """

    def __init__(self, env):
        cfg = env.config
        self.dt = cfg.dt
        self.n = cfg.n_cats
        self.agents = list(env.possible_agents)

    def reset(self, env):
        st = env.world
        n = self.n
        self.returns = dict.fromkeys(self.agents, 0.0)
        self.length = self.bumps = self.prohibited = self.engaged_steps = self.onsets = 0
        self.path = 0.0
        self.last = (st.x[n], st.y[n])
        self.prev_engaged = False
        self.cat_engaged = [[] for _ in range(n)]
        self.cat_speed = [[] for _ in range(n)]
        self.toy_v = ([], [])

    def step(self, env, rewards, infos):
        st = env.world
        n = self.n
        for a, r in rewards.items():
            self.returns[a] += r
        self.length += 1
        im = infos["mouse_0"]
        self.bumps += im["bumps"]
        self.prohibited += im["prohibited"]
        eng = False
        for c in range(n):
            e = bool(st.engaged[c])
            eng |= e
            self.cat_engaged[c].append(e)
            self.cat_speed[c].append(math.hypot(st.vx[c], st.vy[c]))
        self.engaged_steps += eng
        self.onsets += eng and not self.prev_engaged
        self.prev_engaged = eng
        x, y = st.x[n], st.y[n]
        self.path += math.hypot(x - self.last[0], y - self.last[1])
        self.last = (x, y)
        self.toy_v[0].append(st.vx[n])
        self.toy_v[1].append(st.vy[n])

    def finish(self, end_reason) -> dict:
        L = max(self.length, 1)
        events = sorted({t for c in range(self.n)
                         for t in behaviour_events(self.cat_engaged[c], self.cat_speed[c], self.dt)})
        row = {"length": self.length, "duration_s": self.length * self.dt, "end_reason": end_reason,
               "caught": int(end_reason == "caught"), "bumps": self.bumps, "prohibited": self.prohibited,
               "engaged_fraction": self.engaged_steps / L, "engagement_s": self.engaged_steps * self.dt,
               "engagements": self.onsets, "path_m": self.path,
               "path_efficiency": self.onsets / self.path if self.path > 1e-9 else math.nan,
               "response_latency_s": response_latency(events, self.toy_v[0], self.toy_v[1], self.dt)}
        for a in self.agents:
            row[f"return_{a}"] = self.returns[a]
            row[f"avg_reward_{a}"] = self.returns[a] / L
        return row


def summarize_episodes(rows: list, agents) -> dict:
    """Per-metric ``mean_ci`` over evaluation episodes, plus ``end_reasons`` counts."""
    keys = list(EPISODE_METRICS) + [f"{p}_{a}" for a in agents for p in ("return", "avg_reward")]
    out = {k: mean_ci([r[k] for r in rows]) for k in keys}
    reasons = {}
    for r in rows:
        reasons[r["end_reason"]] = reasons.get(r["end_reason"], 0) + 1
    out["end_reasons"] = reasons
    return out


def learning_curve(steps, columns: dict, total_steps: int, bins: int = CURVE_BINS) -> dict:
    """Means of each column over training episodes in `bins` equal bins of env steps (by the
    episode's end step); a bin with no episode ends is NaN."""
    steps = np.asarray(steps, dtype=float)
    top = max(float(total_steps), float(steps.max()) if steps.size else 1.0)
    edges = np.linspace(0.0, top, bins + 1)
    idx = np.clip(np.searchsorted(edges, steps, side="left") - 1, 0, bins - 1)
    out = {"step_bin_edges": edges.tolist()}
    for name, col in columns.items():
        col = np.asarray(col, dtype=float)
        out[name] = [float(col[idx == b].mean()) if np.any(idx == b) else math.nan for b in range(bins)]
    return out
