"""Deep-RL training speed: ``python -m benchmarks.train_speed``.

Frames (env steps) per second of PPO training, collection and optimisation together, with the
default network (PlayMeow's 128-256-128), on one task, three ways measured in the same run:

* ``agents.ppo.PPO`` on the native batched env (:mod:`catmouse.torchrl`, its default 256 worlds),
  with its default config, and with :data:`FAST` (5 epochs instead of 10, the rest as the
  default: half the optimisation's work; on ``playmeow_dot-v1`` its 5 seeds ended as good as
  the default's but took about 1.6× the env steps to get there,
  ``results/playmeow_dot-v1/ppo_epochs5``);
* the same PPO (default config) through TorchRL's ``PettingZooWrapper`` over the single env
  (:func:`catmouse.wrappers.torchrl_env.task_torchrl_env`, a ``SerialEnv`` of ``--wrapper-envs``);
* Stable-Baselines3's PPO (the ``compare`` extra) on the task's Gymnasium id with
  ``--sb3-envs`` envs in a ``DummyVecEnv``, the same hidden layers, epochs and minibatch size as
  the default config: what a user would pick instead.

Beside the default config, its ceiling on this machine: the optimisation alone (the default
network's forward, backward and Adam step for the config's minibatches, in plain torch) and the
batched env alone, in sequence: what PPO at this config could reach with no other cost.

Each learner trains from scratch for its frame budget (the first batch's set-up excluded: the
clock starts after it); nothing is written but the figures. Target (issue 12): >= 10,000
frames/s for the batched PPO on ``playmeow_dot-v1``, about 5x SB3's.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
import warnings

from benchmarks.io import REFERENCE, add_json_output, checked_json_output, write_json_atomic
from benchmarks.machine import describe, load_at_end, machine_info
from catmouse.core.extras import install_hint
from catmouse.tasks import get_task

TARGET = 10_000
FAST = dict(epochs=5)
"""A config that optimises half as much per frame: the default's other settings, 5 epochs."""
REFERENCE_JSON = REFERENCE / "speed" / "train.json"


class TimingSession:
    """The runner's side of a batched learner's ``train`` (:mod:`benchmarks.registry`), without
    files: an env from `make`, a frame budget, and the wall time after the first batch. Each
    ``end_steps`` counts one batch of `frames_per_batch` frames (not the env's ``frames``: the
    ``PettingZooWrapper`` env has none)."""

    def __init__(self, make, total_steps: int, frames_per_batch: int):
        self.make, self.total_steps, self.frames_per_batch = make, total_steps, frames_per_batch
        self.steps, self.batches, self.t0, self.steps0 = 0, 0, None, 0

    @property
    def done(self) -> bool:
        return self.steps >= self.total_steps

    def make_env(self, num_envs: int):
        self.env = self.make(num_envs)
        return self.env

    def collected(self, frames: int) -> None:
        pass

    def end_steps(self, extras=()) -> None:
        self.steps += self.frames_per_batch
        self.batches += 1
        if self.batches == 1:
            self.t0, self.steps0 = time.perf_counter(), self.steps

    def frames_per_second(self) -> float:
        return (self.steps - self.steps0) / (time.perf_counter() - self.t0)


def ppo_frames_per_second(task, frames: int, make, seed: int = 0, **config) -> float:
    from agents.ppo import PPO
    learner = PPO(task, PPO.Config(**config), seed)
    session = TimingSession(make, frames, learner.cfg.frames_per_batch)
    learner.train(session)
    return session.frames_per_second()


def optimisation_frames_per_second(task, repeats: int = 3, seed: int = 0, **config) -> float:
    """Frames per second of PPO's optimisation alone, the floor of its cost: the config's actor and
    critic (``agents.nets.mlp``, the default network unless `config` says otherwise) and one Adam,
    forward, backward and step on random inputs, ``epochs`` passes of one batch in minibatches;
    no env, no TorchRL, no loss terms, no checks. The best of `repeats` batches."""
    import torch

    from agents.nets import mlp, task_shapes
    from agents.ppo import PPOConfig
    c = PPOConfig(**config)
    c.validate()
    torch.set_num_threads(c.threads)
    shapes = task_shapes(task)
    nets = []
    for g in shapes.groups:
        obs = shapes.obs_dim[g]
        nets.append((mlp(obs, 4 if shapes.continuous else 9, c.hidden, c.activation), obs))
        nets.append((mlp(obs, 1, c.hidden, c.activation), obs))
    optim = torch.optim.Adam([p for net, _ in nets for p in net.parameters()], lr=c.lr)
    gen = torch.Generator().manual_seed(seed)
    n = c.frames_per_batch
    inputs = {obs: torch.randn(n, obs, generator=gen) for _, obs in nets}
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(c.epochs):
            for start in range(0, n, c.minibatch_size):
                loss = sum(net(inputs[obs][start:start + c.minibatch_size]).square().mean()
                           for net, obs in nets)
                optim.zero_grad(set_to_none=True)
                loss.backward()
                optim.step()
        best = min(best, time.perf_counter() - t0)
    return n / best


def sb3_frames_per_second(task, frames: int, n_envs: int, seed: int = 0, epochs: int = 10,
                          minibatch_size: int = 1024) -> float | None:
    try:
        from stable_baselines3 import PPO as SB3PPO
        from stable_baselines3.common.env_util import make_vec_env
    except ImportError:
        return None
    import gymnasium as gym

    import catmouse  # noqa: F401  (registers the Gymnasium ids)
    vec = make_vec_env(lambda: gym.make(task.gym_id), n_envs=n_envs, seed=seed)
    model = SB3PPO("MlpPolicy", vec, n_steps=512, batch_size=minibatch_size, n_epochs=epochs,
                   learning_rate=3e-4, seed=seed,
                   policy_kwargs=dict(net_arch=[128, 256, 128]), device="cpu", verbose=0)
    model.learn(total_timesteps=n_envs * 512)  # the set-up and a first batch, untimed
    before = model.num_timesteps
    t0 = time.perf_counter()
    model.learn(total_timesteps=frames, reset_num_timesteps=False)
    return (model.num_timesteps - before) / (time.perf_counter() - t0)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.train_speed", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--task", default="playmeow_dot-v1", help="a task with one learner (SB3 "
                    "trains one agent)")
    ap.add_argument("--frames", type=int, default=300_000, help="frames of the batched PPO")
    ap.add_argument("--wrapper-frames", type=int, default=8_192, help="frames of PPO through "
                    "PettingZooWrapper")
    ap.add_argument("--wrapper-envs", type=int, default=8, help="single envs in the "
                    "PettingZooWrapper SerialEnv")
    ap.add_argument("--sb3-frames", type=int, default=40_960, help="frames of SB3's PPO")
    ap.add_argument("--sb3-envs", type=int, default=4, help="envs of SB3's DummyVecEnv")
    ap.add_argument("--threads", type=int, default=None, help="torch threads of the batched PPO "
                    "rows and of their ceiling's optimisation (default: PPOConfig's threads)")
    add_json_output(ap, REFERENCE_JSON)
    args = ap.parse_args(argv)
    checked_json_output(ap, args)
    if args.threads is not None and args.threads < 1:
        ap.error(f"--threads {args.threads}: must be at least 1")
    task = get_task(args.task)
    if task.gym_id is None:
        ap.error(f"--task {args.task}: has {len(task.learners)} learners; pick a task where one agent learns")
    command = ["python", "-m", "benchmarks.train_speed"] + list(sys.argv[1:] if argv is None else argv)
    info = machine_info(command)
    print(describe(info), flush=True)
    from catmouse.torchrl import make_env
    from catmouse.wrappers.torchrl_env import task_torchrl_env
    from torchrl.envs import SerialEnv

    rows = {}
    from agents.ppo import PPOConfig
    threads = {} if args.threads is None else {"threads": args.threads}
    default = PPOConfig(**threads)
    rows["ppo_batched"] = ppo_frames_per_second(task, args.frames, lambda n: make_env(task, n, seed=0),
                                                **threads)
    print(f"{'PPO, native batched env (256 worlds)':52s} {rows['ppo_batched']:10,.0f} frames/s", flush=True)
    # the ceiling of the default config here: its optimisation alone, then the env alone (the
    # collection's floor), the two in sequence as PPO runs them
    from benchmarks.batch_speed import batched_steps_per_second
    opt = optimisation_frames_per_second(task, **threads)
    env_alone, _ = batched_steps_per_second(task, default.num_envs, max(args.frames // 2, default.num_envs))
    ceiling = 1.0 / (1.0 / opt + 1.0 / env_alone)
    print(f"{'  its optimisation alone (plain torch, random inputs)':52s} {opt:10,.0f} frames/s", flush=True)
    print(f"{f'  the batched env alone ({default.num_envs} worlds)':52s} "
          f"{env_alone:10,.0f} frames/s", flush=True)
    print(f"{'  ceiling: the two in sequence, nothing else':52s} {ceiling:10,.0f} frames/s", flush=True)
    fast_label = ", ".join(f"{k}={v}" for k, v in FAST.items())
    rows["ppo_batched_fast"] = ppo_frames_per_second(task, args.frames,
                                                     lambda n: make_env(task, n, seed=0), **FAST, **threads)
    print(f"{'  the same with ' + fast_label:52s} {rows['ppo_batched_fast']:10,.0f} frames/s", flush=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        k = args.wrapper_envs
        rows["ppo_pettingzoo_wrapper"] = ppo_frames_per_second(
            task, args.wrapper_frames, lambda n: SerialEnv(n, lambda: task_torchrl_env(task, seed=0)),
            num_envs=k, rollout_len=64, minibatch_size=256)
    print(f"{f'PPO, PettingZooWrapper over the single env ({k} envs)':52s} "
          f"{rows['ppo_pettingzoo_wrapper']:10,.0f} frames/s", flush=True)
    sb3 = sb3_frames_per_second(task, args.sb3_frames, args.sb3_envs, epochs=default.epochs,
                                minibatch_size=default.minibatch_size)
    if sb3 is None:
        print(f"stable-baselines3 is not installed: no SB3 comparison ({install_hint('compare')})")
    else:
        rows["sb3_ppo"] = sb3
        print(f"{f'Stable-Baselines3 PPO ({args.sb3_envs} envs, DummyVecEnv)':52s} {sb3:10,.0f} frames/s")
    used = ("epochs", "minibatch_size", "lr", "threads")
    out = {"task": task.name, "frames_per_second": rows,
           "default_config": {k: getattr(default, k) for k in used},
           "fast_config": FAST, "python": platform.python_version(),
           "machine": platform.machine(),
           "command": " ".join(command)}
    for k, v in rows.items():
        if k not in ("ppo_batched", "ppo_batched_fast"):
            out.setdefault("batched_times", {})[k] = rows["ppo_batched"] / v
            print(f"  batched PPO = {rows['ppo_batched'] / v:6.1f}x {k}")
    met = rows["ppo_batched"] >= TARGET
    out["default_config_ceiling"] = {"optimisation_alone": opt, "env_alone": env_alone, "ceiling": ceiling,
                                     "ppo_batched_of_ceiling": rows["ppo_batched"] / ceiling}
    out["target"] = {"frames_per_second": TARGET, "met": met,
                     "met_fast_config": rows["ppo_batched_fast"] >= TARGET,
                     "within_default_ceiling": ceiling >= TARGET}
    print(f"target: batched PPO >= {TARGET:,} frames/s: {'met' if met else 'NOT met'} with the "
          f"default config, {'met' if rows['ppo_batched_fast'] >= TARGET else 'NOT met'} with {fast_label}; "
          f"the default config's ceiling here is {ceiling:,.0f} (PPO reaches "
          f"{rows['ppo_batched'] / ceiling:.0%} of it)")
    out["measured_on"] = load_at_end(info)
    if args.json:
        write_json_atomic(args.json, out)


if __name__ == "__main__":
    main()
