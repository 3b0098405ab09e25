"""Observation vectors, each feature scaled to [-1, 1], and their sizes from the config.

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
"""

from __future__ import annotations


def _c(v: float) -> float:
    return -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)


def obs_size(cfg, agent_index: int) -> int:
    """Length of one (unstacked) observation of agent `agent_index`."""
    n = cfg.n_cats
    is_cat = agent_index < n
    if cfg.obs.mode == "kinematic":
        return 4 + (3 if is_cat else 0) + 4 * n + 8
    return 9 if is_cat else 6 * n + 2


def state_size(cfg) -> int:
    n = cfg.n_cats
    return 4 * (n + 1) + 5 * n + 8 * (n + 1) + 1


def kinematic_all(st, rays: list, cfg, sx: float, sy: float, vmax: tuple, inv_diag2: float) -> list:
    """Every agent's kinematic vector, one after the other in agent order, as one flat list.
    `sx`, `sy` = 2/W, 2/H; `vmax` per agent; `inv_diag2` = 2/diagonal. The scaled position and
    velocity of each agent are computed once and shared."""
    n = cfg.n_cats
    thr2 = 2.0 / cfg.energy.threshold
    xs, ys, vxs, vys = st.x, st.y, st.vx, st.vy
    kin = []
    for j in range(n + 1):
        vm = vmax[j]
        vx, vy = vxs[j] / vm, vys[j] / vm
        kin.append((xs[j] * sx - 1.0, ys[j] * sy - 1.0,
                    -1.0 if vx < -1.0 else (1.0 if vx > 1.0 else vx),
                    -1.0 if vy < -1.0 else (1.0 if vy > 1.0 else vy)))
    out = []
    for i in range(n + 1):
        out += kin[i]
        if i < n:
            h = st.heading[i]
            out += (_cos(h), _sin(h), _c(st.tiredness[i] * thr2 - 1.0))
        for j in range(n + 1):
            if j != i:
                out += kin[j]
        out += [d * inv_diag2 - 1.0 for d in rays[i]]
    return out


def playmeow_all(st, cfg, vmax: tuple) -> list:
    """Every agent's PlayMeow vector, cats first, then the toy, as one flat list; `vmax` per agent.
    (Clips and minima are written out: this runs every step.)"""
    n = cfg.n_cats
    W, H = cfg.room.width, cfg.room.height
    smax = cfg.obs.since_engaged_max
    thr = cfg.energy.threshold
    xs, ys, vxs, vys = st.x, st.y, st.vx, st.vy
    tx, ty = xs[n], ys[n]
    out = []
    toy = []
    for c in range(n):
        x, y, vm = xs[c], ys[c], vmax[c]
        vx, vy = vxs[c] / vm, vys[c] / vm
        vx = -1.0 if vx < -1.0 else (1.0 if vx > 1.0 else vx)
        vy = -1.0 if vy < -1.0 else (1.0 if vy > 1.0 else vy)
        s = st.since_engaged[c]
        eng, since = 1.0 if st.engaged[c] else 0.0, 2.0 * (s if s < smax else smax) / smax - 1.0
        bx, by = W - x, H - y  # the bounds: min(x, W - x), min(y, H - y)
        bx = 4.0 * (bx if bx < x else x) / W - 1.0
        by = 4.0 * (by if by < y else y) / H - 1.0
        t = 2.0 * st.tiredness[c] / thr - 1.0
        toy += ((x - tx) / W, (y - ty) / H, vx, vy, eng, since)
        out += ((tx - x) / W, (ty - y) / H, vx, vy, eng, since,
                -1.0 if bx < -1.0 else (1.0 if bx > 1.0 else bx), -1.0 if by < -1.0 else (1.0 if by > 1.0 else by),
                -1.0 if t < -1.0 else (1.0 if t > 1.0 else t))
    out += toy
    bx, by = W - tx, H - ty
    bx = 4.0 * (bx if bx < tx else tx) / W - 1.0
    by = 4.0 * (by if by < ty else ty) / H - 1.0
    out += (-1.0 if bx < -1.0 else (1.0 if bx > 1.0 else bx), -1.0 if by < -1.0 else (1.0 if by > 1.0 else by))
    return out


def global_state(st, rays: list, cfg, vmax: tuple) -> list:
    """For centralised critics: every agent's position and velocity, each cat's heading (cos,
    sin), tiredness, interest and engagement, every agent's range sensors, and time elapsed."""
    n = cfg.n_cats
    W, H = cfg.room.width, cfg.room.height
    inv_diag2 = 2.0 / cfg.room.diagonal
    out = []
    for j in range(n + 1):
        out += [2.0 * st.x[j] / W - 1.0, 2.0 * st.y[j] / H - 1.0, _c(st.vx[j] / vmax[j]), _c(st.vy[j] / vmax[j])]
    for c in range(n):
        out += [_cos(st.heading[c]), _sin(st.heading[c]), _c(2.0 * st.tiredness[c] / cfg.energy.threshold - 1.0),
                2.0 * st.interest[c] - 1.0, 1.0 if st.engaged[c] else 0.0]
    for j in range(n + 1):
        out += [d * inv_diag2 - 1.0 for d in rays[j]]
    out.append(_c(2.0 * st.step / cfg.max_cycles - 1.0))
    return out


from math import cos as _cos, sin as _sin  # noqa: E402
