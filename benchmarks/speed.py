"""Env speed: ``python -m benchmarks.speed``.

Steps per second of one env (every agent acts once per step, random valid actions drawn in
advance, resets included), for the default config (random layout, kinematic observations with
range sensors) and for ``obs_mode="playmeow"`` (no range sensors), each against its target, and
the reset time. A reference row gives the floor under any env on this physics: two discs pushed by
forces through the same 5 pymunk ticks a step, returning PettingZoo's dicts and nothing else
(:class:`BarePymunk`); each env figure is also given as a fraction of it, which drifts less than
the figures themselves on a shared VM. Where the ``mpe2`` package is installed, MPE2's
``simple_tag_v3`` parallel env is measured in the same run, and every figure is also given as a
multiple of it (this shared 2-core VM's speed drifts over hours: MPE2 has measured 1,500–2,700
steps/s in this project's runs, and 2,800 when the environment issue was filed). The rows are
measured round-robin, ``--repeats`` rounds of every row, and each figure is the best of its
rounds: a slow spell of the VM, which lasts seconds, then falls on all rows alike.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from catmouse.env import parallel_env


def _actions(env, n, rng):
    out = []
    for _ in range(n):
        acts = {}
        for a in env.possible_agents:
            sp = env.action_space(a)
            acts[a] = int(rng.integers(sp.n)) if hasattr(sp, "n") else rng.uniform(-1, 1, sp.shape).astype(np.float32)
        out.append(acts)
    return out


def steps_per_second(make, steps: int, seed: int = 0) -> float:
    env = make()
    env.reset(seed=seed)
    acts = _actions(env, steps, np.random.default_rng(seed))
    t0 = time.perf_counter()
    for a in acts:
        if not env.agents:
            env.reset()
        env.step(a)  # every agent lives until its episode ends, so each step gets all of `a`
    return steps / (time.perf_counter() - t0)


def reset_seconds(make, n: int) -> float:
    env = make()
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(n):
        env.reset()
    return (time.perf_counter() - t0) / n


class BarePymunk:
    """The floor under any env on this physics: two force-driven discs in a walled 4 x 3 m room,
    5 ticks of pymunk per step like the default config (through pymunk's public API, as
    ``catmouse.physics``), and the PettingZoo parallel return values (float32 observations of
    the positions and velocities, rewards, terminations, truncations, infos) — no rules, no
    furniture, no validation, no resets inside the 1000-step episode."""

    possible_agents = ["cat_0", "mouse_0"]

    def __init__(self):
        import pymunk
        from gymnasium import spaces

        self._action_space = spaces.Discrete(9)
        self.space = space = pymunk.Space()
        space.damping = 1.0
        walls = [((0, 0), (4, 0)), ((4, 0), (4, 3)), ((4, 3), (0, 3)), ((0, 3), (0, 0))]
        space.add(*[pymunk.Segment(space.static_body, a, b, 0.05) for a, b in walls])
        self.bodies = []
        for x in (1.0, 3.0):
            b = pymunk.Body(4.0, float("inf"))
            b.position = (x, 1.5)
            space.add(b, pymunk.Circle(b, 0.15))
            self.bodies.append(b)
        self.agents = list(self.possible_agents)
        self.t = 0

    def action_space(self, agent):
        return self._action_space

    def reset(self, seed=None):
        self.t = 0
        self.agents = list(self.possible_agents)

    def step(self, actions):
        forces = [((a % 3 - 1) * 4.0, (a // 3 - 1) * 4.0) for a in actions.values()]
        for _ in range(5):
            for b, f in zip(self.bodies, forces):
                b.force = f
            self.space.step(0.02)
        obs = {a: np.array((*b.position, *b.velocity), dtype=np.float32) for a, b in zip(self.agents, self.bodies)}
        self.t += 1
        done = self.t >= 1000
        if done:
            self.agents = []
        return (obs, dict.fromkeys(obs, 0.0), dict.fromkeys(obs, False), dict.fromkeys(obs, done),
                {a: {} for a in obs})


def _mpe_simple_tag():
    """MPE2's simple_tag module (``simple_tag_v4`` in mpe2 1.2, ``simple_tag_v3`` before), or None."""
    import importlib
    for name in ("simple_tag_v4", "simple_tag_v3"):
        try:
            return importlib.import_module(f"mpe2.{name}")
        except ImportError:
            continue
    return None


TARGETS = {"default (random layout, kinematic + rays)": 20_000, "obs_mode=playmeow": 40_000}
"""Steps/s the environment issue asks of this 2-core machine."""
FLOOR = "reference: bare pymunk, 2 discs, no rules"


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.speed", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--steps", type=int, default=20_000, help="env steps per measurement")
    ap.add_argument("--repeats", type=int, default=3,
                    help="rounds; each round measures every row once, and each figure is its best round")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    configs = {"default (random layout, kinematic + rays)": {},
               "obs_mode=playmeow": {"obs_mode": "playmeow"},
               "continuous dot, playmeow obs and rewards": {"action_mode": "continuous", "toy": "dot",
                                                            "obs_mode": "playmeow", "rewards": "playmeow"}}
    makers = {name: (lambda kw=kw: parallel_env(**kw)) for name, kw in configs.items()}
    makers[FLOOR] = BarePymunk
    simple_tag_v3 = _mpe_simple_tag()
    # Round-robin: every round measures every row once, so that a slow spell of this shared VM
    # (they last seconds) falls on all rows alike; each figure is the best of its rounds.
    rows, mpe = dict.fromkeys(makers, 0.0), 0.0
    for _ in range(args.repeats):
        for name, make in makers.items():
            rows[name] = max(rows[name], steps_per_second(make, args.steps))
        if simple_tag_v3 is not None:
            mpe = max(mpe, steps_per_second(lambda: simple_tag_v3.parallel_env(max_cycles=1000), args.steps // 4))
    for name in configs:
        target = TARGETS.get(name)
        verdict = "" if target is None else f"   target {target:,}: {'met' if rows[name] >= target else 'NOT met'}"
        print(f"{name:48s} {rows[name]:10,.0f} steps/s{verdict}")
    print(f"{FLOOR:48s} {rows[FLOOR]:10,.0f} steps/s")
    print("as fractions of the floor in this run (the targets are 0.20 and 0.40 of the ~100,000 steps/s the env issue "
          "gives for a bare pymunk env here):")
    for k in configs:
        print(f"  {k:46s} {rows[k] / rows[FLOOR]:8.2f}")
    reset_ms = min(reset_seconds(parallel_env, 500) for _ in range(args.repeats)) * 1e3
    print(f"{'reset, default config':48s} {reset_ms:10.3f} ms   target < 1 ms: {'met' if reset_ms < 1 else 'NOT met'}")
    out = {"steps_per_second": rows, "fraction_of_floor": {k: rows[k] / rows[FLOOR] for k in configs},
           "targets": TARGETS, "reset_ms": reset_ms, "python": platform.python_version(),
           "machine": platform.machine(), "command": "python -m benchmarks.speed" + (f" --json {args.json}" if args.json else "")}
    if simple_tag_v3 is None:
        print("mpe2 not installed: no MPE2 simple_tag_v3 comparison (pip install mpe2)")
    else:
        print(f"{'MPE2 simple_tag_v3 (parallel)':48s} {mpe:10,.0f} steps/s")
        out["mpe2_simple_tag_v3"] = mpe
        out["times_mpe2"] = {k: v / mpe for k, v in rows.items()}
        print("as multiples of MPE2 in this run (a machine-independent figure):")
        for k, v in out["times_mpe2"].items():
            print(f"  {k:46s} {v:8.1f}x")
    if args.json:
        from benchmarks.io import write_json_atomic
        write_json_atomic(args.json, out)


if __name__ == "__main__":
    main()
