"""Env speed: ``python -m benchmarks.speed``.

Steps per second of one env (every agent acts once per step, random valid actions drawn in
advance, resets included) for three configs — the default (random layout, kinematic observations
with range sensors), ``obs_mode="playmeow"`` (no range sensors) and PlayMeow's continuous dot —
and the reset time. Two reference rows put the figures in context, since a shared VM's speed
drifts by up to a factor of two over hours:

* the floor under any env on this physics: two discs pushed by forces through the same 5 pymunk
  ticks a step, returning PettingZoo's dicts and nothing else (:class:`BarePymunk`);
* MPE2's ``simple_tag`` parallel env (``simple_tag_v4`` in mpe2 1.2, ``v3`` before; the ``compare``
  extra installs it), the field's usual multi-agent reference.

Every env figure is given as a multiple of MPE2 measured in the same run, which holds across
machines, and the one target is on it: the default config at ≥ 7× MPE2 ``simple_tag``. The rows
are measured round-robin, ``--repeats`` rounds of every row, and each figure is the best of its
rounds: a slow spell of the VM, which lasts seconds, then falls on all rows alike.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

import numpy as np

from benchmarks.io import REFERENCE, add_json_output, checked_json_output, write_json_atomic
from benchmarks.machine import describe, load_at_end, machine_info
from catmouse.core.extras import install_hint
from catmouse.env import parallel_env
from catmouse.core.rules import N_ACTIONS


def _actions(env, n, rng):
    out = []
    for _ in range(n):
        acts = {}
        for a in env.possible_agents:
            sp = env.action_space(a)
            acts[a] = (int(rng.integers(sp.n)) if hasattr(sp, "n")
                       else rng.uniform(-1, 1, sp.shape).astype(np.float32))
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
    ``catmouse.core.physics``), and the PettingZoo parallel return values (float32 observations of
    the positions and velocities, rewards, terminations, truncations, infos) — no rules, no
    furniture, no validation, no resets inside the 1000-step episode."""

    possible_agents = ["cat_0", "mouse_0"]

    def __init__(self):
        import pymunk
        from gymnasium import spaces

        self._action_space = spaces.Discrete(N_ACTIONS)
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
        obs = {a: np.array((*b.position, *b.velocity), dtype=np.float32)
               for a, b in zip(self.agents, self.bodies)}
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


DEFAULT = "default (random layout, kinematic + rays)"
TARGET_TIMES_MPE2 = 7.0
"""The default config's speed, as a multiple of MPE2's simple_tag in the same run."""
FLOOR = "reference: bare pymunk, 2 discs, no rules"
REFERENCE_JSON = REFERENCE / "speed" / "env.json"
"""The committed figures (``--json results/speed/env.json --reference``)."""


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.speed", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--steps", type=int, default=20_000, help="env steps per measurement")
    ap.add_argument("--repeats", type=int, default=3,
                    help="rounds; each round measures every row once, and each figure is its best round")
    add_json_output(ap, REFERENCE_JSON)
    args = ap.parse_args(argv)
    checked_json_output(ap, args)
    info = machine_info(["python", "-m", "benchmarks.speed"] + list(sys.argv[1:] if argv is None else argv))
    print(describe(info))
    configs = {DEFAULT: {},
               "obs_mode=playmeow": {"obs_mode": "playmeow"},
               "continuous dot, playmeow obs and rewards": {"action_mode": "continuous", "toy": "dot",
                                                            "obs_mode": "playmeow", "rewards": "playmeow"}}
    makers = {name: (lambda kw=kw: parallel_env(**kw)) for name, kw in configs.items()}
    makers[FLOOR] = BarePymunk
    mpe_env = _mpe_simple_tag()
    # Round-robin: every round measures every row once, so that a slow spell of a shared VM
    # (they last seconds) falls on all rows alike; each figure is the best of its rounds.
    rows, mpe = dict.fromkeys(makers, 0.0), 0.0
    for _ in range(args.repeats):
        for name, make in makers.items():
            rows[name] = max(rows[name], steps_per_second(make, args.steps))
        if mpe_env is not None:
            mpe = max(mpe, steps_per_second(lambda: mpe_env.parallel_env(max_cycles=1000), args.steps // 4))
    for name in list(configs) + [FLOOR]:
        print(f"{name:48s} {rows[name]:10,.0f} steps/s")
    reset_ms = min(reset_seconds(parallel_env, 500) for _ in range(args.repeats)) * 1e3
    print(f"{'reset, default config':48s} {reset_ms:10.3f} ms")
    print("as fractions of the bare-pymunk reference row (the floor) in this run:")
    for k in configs:
        print(f"  {k:46s} {rows[k] / rows[FLOOR]:8.2f}")
    out = {"steps_per_second": rows, "fraction_of_floor": {k: rows[k] / rows[FLOOR] for k in configs},
           "reset_ms": reset_ms, "python": platform.python_version(), "machine": platform.machine(),
           "command": "python -m benchmarks.speed" + (f" --json {args.json}" if args.json else "")
           + (" --reference" if args.reference else "")}
    if mpe_env is None:
        print(f"mpe2 is not installed: no MPE2 simple_tag comparison ({install_hint('compare')})")
    else:
        name = f"MPE2 {mpe_env.__name__.split('.')[-1]} (parallel)"
        print(f"{name:48s} {mpe:10,.0f} steps/s")
        out["mpe2"] = {"env": mpe_env.__name__, "steps_per_second": mpe}
        out["times_mpe2"] = {k: v / mpe for k, v in rows.items()}
        print("as multiples of MPE2 in this run (a machine-independent figure):")
        for k, v in out["times_mpe2"].items():
            print(f"  {k:46s} {v:8.1f}x")
        times = out["times_mpe2"][DEFAULT]
        out["target"] = {"default_times_mpe2": TARGET_TIMES_MPE2, "met": times >= TARGET_TIMES_MPE2}
        print(f"target: the default config at >= {TARGET_TIMES_MPE2:g}x MPE2: {times:.1f}x, "
              f"{'met' if times >= TARGET_TIMES_MPE2 else 'NOT met'}")
    out["measured_on"] = load_at_end(info)
    if args.json:
        write_json_atomic(args.json, out)


if __name__ == "__main__":
    main()
