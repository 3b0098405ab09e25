"""Observation vectors, each feature scaled to [-1, 1], and the feature table that names them.

:func:`features` lists, in order, the name of every feature of an agent's (unstacked)
observation; its length is the observation's size (:func:`obs_size`), and the builders below
write exactly those features in that order (a test checks both against each other).

``kinematic`` (agent i; cats are 0…n-1, the toy is n):
    own x, y (2·x/W − 1, 2·y/H − 1); own vx, vy (/ own v_max, clipped);
    cats only: cos and sin of the heading, tiredness (2·t/threshold − 1);
    every other agent in agent order: x, y, vx, vy (scaled the same way, by that agent's v_max);
    8 range sensors E, NE, N, NW, W, SW, S, SE (2·d/diagonal − 1).
``playmeow`` (PlayMeow §IV-C):
    toy: per cat: cat position relative to the toy ((x_c − x_t)/W, (y_c − y_t)/H), cat velocity
    (/ v_max), engagement indicator (0/1), time since that cat's last engagement
    (2·min(s, s_max)/s_max − 1); then the toy's distances to the nearest x and y bounds
    (2·d/(W/2) − 1, 2·d/(H/2) − 1).
    cat: the toy's position relative to the cat, own velocity, own engagement indicator, time
    since own last engagement, own distances to the bounds, tiredness.
A window of k stacks the last k vectors, oldest first (the first observation of an episode fills
the window).

The builders scale; :func:`as_array` makes the float32 vector and clips it to [−1, 1] once
(only the velocities, the tiredness and the distances to the bounds can leave it; clipping the
float32 value gives exactly what clipping the float before the cast would).
"""

from __future__ import annotations

import math

import numpy as np

from catmouse.core.params import Params
from catmouse.core.sensors import RAY_NAMES
from catmouse.core.state import WorldState


def as_array(values: list[float]) -> np.ndarray:
    """The builders' values as a float32 array, clipped to [−1, 1].

    Args:
        values: (total,) the values of one or more observation vectors, one after the other.

    Returns:
        (total,) float32, clipped to [−1, 1].
    """
    arr = np.array(values, dtype=np.float32)
    return np.clip(arr, -1.0, 1.0, out=arr)


# --------------------------------------------------------------------------- the feature table
def features(p: Params, agent_index: int) -> tuple[str, ...]:
    """Names of the features of one (unstacked) observation of agent `agent_index`, in order."""
    n = p.n_cats
    is_cat = agent_index < n
    rays = tuple(f"ray_{d}" for d in RAY_NAMES)
    if p.kinematic:
        out = ("x", "y", "vx", "vy")
        if is_cat:
            out += ("heading_cos", "heading_sin", "tiredness")
        for j, other in enumerate(p.agents):
            if j != agent_index:
                out += tuple(f"{other}.{f}" for f in ("x", "y", "vx", "vy"))
        return out + rays
    if is_cat:
        return ("toy_dx", "toy_dy", "vx", "vy", "engaged", "since_engaged", "bound_x", "bound_y", "tiredness")
    out = ()
    for cat in p.agents[:n]:
        out += tuple(f"{cat}.{f}" for f in ("dx", "dy", "vx", "vy", "engaged", "since_engaged"))
    return out + ("bound_x", "bound_y")


def obs_size(p: Params, agent_index: int) -> int:
    """Length of one (unstacked) observation of agent `agent_index`."""
    return len(features(p, agent_index))


def state_features(p: Params) -> tuple[str, ...]:
    """Names of the features of :func:`global_state`, in order."""
    out = ()
    for a in p.agents:
        out += tuple(f"{a}.{f}" for f in ("x", "y", "vx", "vy"))
    for cat in p.agents[:p.n_cats]:
        out += tuple(f"{cat}.{f}" for f in ("heading_cos", "heading_sin", "tiredness", "interest", "engaged"))
    for a in p.agents:
        out += tuple(f"{a}.ray_{d}" for d in RAY_NAMES)
    return out + ("time",)


def state_size(p: Params) -> int:
    """Length of the global state (:func:`global_state`)."""
    return len(state_features(p))


# --------------------------------------------------------------------------- the builders
def kinematic_all(st: WorldState, rays: list, p: Params) -> list[float]:
    """Every agent's kinematic vector, one after the other in agent order, as one flat list.
    The scaled position and velocity of each agent are computed once and shared.

    Args:
        st: the plain state of one world.
        rays: (n_agents, 8) range-sensor distances, m, one sequence per agent in agent order.
        p: the env's derived values.

    Returns:
        (sum of obs_size(p, i) over the agents,) the unclipped vectors, agent after agent.
    """
    n = p.n_cats
    kin = []
    for j in range(n + 1):
        vm = p.v_max[j]
        kin.append((st.x[j] * p.sx - 1.0, st.y[j] * p.sy - 1.0, st.vx[j] / vm, st.vy[j] / vm))
    out = []
    for i in range(n + 1):
        out += kin[i]
        if i < n:
            h = st.heading[i]
            out += (math.cos(h), math.sin(h), st.tiredness[i] * p.tired2 - 1.0)
        for j in range(n + 1):
            if j != i:
                out += kin[j]
        out += [d * p.inv_diag2 - 1.0 for d in rays[i]]
    return out


def playmeow_all(st: WorldState, p: Params) -> list[float]:
    """Every agent's PlayMeow vector, cats first, then the toy, as one flat list. (It and
    :func:`global_state` scale as ``2·t/threshold − 1`` where :func:`kinematic_all` multiplies by
    ``p.tired2``: the same value up to the last bit, kept as each was written so that recorded
    episodes stay bit for bit.)

    Args:
        st: the plain state of one world.
        p: the env's derived values.

    Returns:
        (sum of obs_size(p, i) over the agents,) the unclipped vectors, agent after agent.
    """
    n = p.n_cats
    W, H = p.width, p.height
    smax = p.since_engaged_max
    tx, ty = st.x[n], st.y[n]
    out = []
    toy = []
    for c in range(n):
        x, y, vm = st.x[c], st.y[c], p.v_max[c]
        vx, vy = st.vx[c] / vm, st.vy[c] / vm
        eng = 1.0 if st.engaged[c] else 0.0
        since = 2.0 * min(st.since_engaged[c], smax) / smax - 1.0
        bx = 4.0 * min(W - x, x) / W - 1.0
        by = 4.0 * min(H - y, y) / H - 1.0
        tired = 2.0 * st.tiredness[c] / p.threshold - 1.0
        toy += ((x - tx) / W, (y - ty) / H, vx, vy, eng, since)
        out += ((tx - x) / W, (ty - y) / H, vx, vy, eng, since, bx, by, tired)
    out += toy
    out += (4.0 * min(W - tx, tx) / W - 1.0, 4.0 * min(H - ty, ty) / H - 1.0)
    return out


def global_state(st: WorldState, rays: list, p: Params) -> list[float]:
    """For centralised critics: every agent's position and velocity, each cat's heading (cos,
    sin), tiredness, interest and engagement, every agent's range sensors, and time elapsed.

    Args:
        st: the plain state of one world.
        rays: (n_agents, 8) range-sensor distances, m, one sequence per agent in agent order.
        p: the env's derived values.

    Returns:
        (state_size(p),) the unclipped values, in the order of :func:`state_features`.
    """
    n = p.n_cats
    W, H = p.width, p.height
    out = []
    for j in range(n + 1):
        vm = p.v_max[j]
        out += [2.0 * st.x[j] / W - 1.0, 2.0 * st.y[j] / H - 1.0, st.vx[j] / vm, st.vy[j] / vm]
    for c in range(n):
        out += [math.cos(st.heading[c]), math.sin(st.heading[c]), 2.0 * st.tiredness[c] / p.threshold - 1.0,
                2.0 * st.interest[c] - 1.0, 1.0 if st.engaged[c] else 0.0]
    for j in range(n + 1):
        out += [d * p.inv_diag2 - 1.0 for d in rays[j]]
    out.append(2.0 * st.step / p.max_cycles - 1.0)
    return out


# --------------------------------------------------------------------------- the same builders on arrays
# For the batched env (catmouse.envs.batched): `st` holds (N, n+1) / (N, n) arrays, `rays` is (N, n+1, 8);
# each returns (N, total) float64 with the same features in the same order as its float twin above,
# by the same arithmetic (a test checks them value for value).
def kinematic_batch(st, rays: np.ndarray, p: Params) -> np.ndarray:
    """:func:`kinematic_all` for N worlds.

    Args:
        st: the arrays of N worlds (:class:`catmouse.envs.batched.BatchState`).
        rays: (N, n_agents, 8) float64 range-sensor distances, m.
        p: the env's derived values.

    Returns:
        (N, total) float64, unclipped, total the sum of obs_size(p, i) over the agents.
    """
    n = p.n_cats
    vm = np.asarray(p.v_max)
    kin = np.stack([st.x * p.sx - 1.0, st.y * p.sy - 1.0, st.vx / vm, st.vy / vm], axis=2)  # (N, n+1, 4)
    ray = rays * p.inv_diag2 - 1.0
    out = []
    for i in range(n + 1):
        out.append(kin[:, i])
        if i < n:
            h = st.heading[:, i]
            out.append(np.stack([np.cos(h), np.sin(h), st.tiredness[:, i] * p.tired2 - 1.0], axis=1))
        out += [kin[:, j] for j in range(n + 1) if j != i]
        out.append(ray[:, i])
    return np.concatenate(out, axis=1)


def playmeow_batch(st, p: Params) -> np.ndarray:
    """:func:`playmeow_all` for N worlds.

    Args:
        st: the arrays of N worlds (:class:`catmouse.envs.batched.BatchState`).
        p: the env's derived values.

    Returns:
        (N, total) float64, unclipped, total the sum of obs_size(p, i) over the agents.
    """
    n = p.n_cats
    W, H = p.width, p.height
    smax = p.since_engaged_max
    tx, ty = st.x[:, n], st.y[:, n]
    out, toy = [], []
    for c in range(n):
        x, y, vm = st.x[:, c], st.y[:, c], p.v_max[c]
        vx, vy = st.vx[:, c] / vm, st.vy[:, c] / vm
        eng = st.engaged[:, c].astype(np.float64)
        since = 2.0 * np.minimum(st.since_engaged[:, c], smax) / smax - 1.0
        bx = 4.0 * np.minimum(W - x, x) / W - 1.0
        by = 4.0 * np.minimum(H - y, y) / H - 1.0
        tired = 2.0 * st.tiredness[:, c] / p.threshold - 1.0
        toy += [(x - tx) / W, (y - ty) / H, vx, vy, eng, since]
        out += [(tx - x) / W, (ty - y) / H, vx, vy, eng, since, bx, by, tired]
    out += toy
    out += [4.0 * np.minimum(W - tx, tx) / W - 1.0, 4.0 * np.minimum(H - ty, ty) / H - 1.0]
    return np.stack(out, axis=1)


def global_state_batch(st, rays: np.ndarray, p: Params) -> np.ndarray:
    """:func:`global_state` for N worlds.

    Args:
        st: the arrays of N worlds (:class:`catmouse.envs.batched.BatchState`).
        rays: (N, n_agents, 8) float64 range-sensor distances, m.
        p: the env's derived values.

    Returns:
        (N, state_size(p)) float64, unclipped.
    """
    n = p.n_cats
    W, H = p.width, p.height
    out = []
    for j in range(n + 1):
        vm = p.v_max[j]
        out += [2.0 * st.x[:, j] / W - 1.0, 2.0 * st.y[:, j] / H - 1.0, st.vx[:, j] / vm, st.vy[:, j] / vm]
    for c in range(n):
        h = st.heading[:, c]
        out += [np.cos(h), np.sin(h), 2.0 * st.tiredness[:, c] / p.threshold - 1.0,
                2.0 * st.interest[:, c] - 1.0, st.engaged[:, c].astype(np.float64)]
    cols = np.stack(out, axis=1)
    return np.concatenate([cols, (rays * p.inv_diag2 - 1.0).reshape(len(cols), -1),
                           (2.0 * st.step / p.max_cycles - 1.0)[:, None]], axis=1)


def as_array_batch(values: np.ndarray) -> np.ndarray:
    """:func:`as_array` for (N, total) values: (N, total) float32, clipped to [−1, 1]."""
    arr = values.astype(np.float32)
    return np.clip(arr, -1.0, 1.0, out=arr)
