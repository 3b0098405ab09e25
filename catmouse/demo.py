"""``python -m catmouse.demo``: record demonstrations as session logs.

A person drives the toy (the laser dot, or the toy mouse) with the pointer while the task's
scripted cats play, in a window; every session is written as a session log
(:mod:`catmouse.record`: CSV + JSON sidecar at the physics rate). A strip under the room shows,
for each cat, its interest (0–1), its tiredness against the threshold at which it tires, whether
it is engaged, and the session's seed and time left. Closing the window or pressing Esc ends the
demo; the session being played is kept, finished as a partial log (``"end_reason": "quit"``).

``--expert NAME`` plays a scripted toy (:data:`catmouse.behaviours.SCRIPTED_TOYS`) instead, with no
window unless ``--show``. ``--seeds S …`` plays one session per seed (``reset(seed=S)``; the
policies' generators come from the same seed), so ``--expert NAME --seeds …`` remakes a
demonstration set byte for byte: its sidecars hold nothing time-dependent. Without ``--seeds`` a
person plays seeds 0, 1, 2, … until the window is closed (``--episodes N`` stops after N); an
expert needs ``--seeds`` or ``--episodes``. ``--noise SIGMA`` (an expert only) injects noise into
the expert's actions as it plays (DART: :class:`~catmouse.behaviours.base.NoisyPolicy`), so the
sessions show it recovering from where its own path would not go; the log keeps the actions it
meant to play as ``mouse_0_intended_*`` columns, which behavioural cloning learns, and the
sidecar the ``noise``.

Files are ``DIR/<PREFIX>_seed<S>.csv`` and ``.json`` (``--name PREFIX``, default ``demo``). The
sidecar adds ``demonstrator`` (``"human"`` or ``"expert:<name>"``), ``task``, ``scripted`` (the
cats' behaviours) and, for a person, ``pointer_gain``, ``realtime`` and ``recorded_at`` (UTC).
Every env is made with ``render_mode="rgb_array"``, watched or not, so that a session's
``env_config`` does not depend on whether a window was open.

Demonstrations need a task whose one learner is the toy and whose cats all follow a script
(``playmeow_dot-v1``, the default, ``toy_vs_stalker-v0``, ...). One line per session written:
path, steps, end reason, duration. Bad input (unknown task or expert, files that exist without
``--overwrite``, ...) exits with status 2 and says why.

The window runs headless under SDL's dummy video driver (``SDL_VIDEODRIVER=dummy``); tests post
pointer events to it (:func:`record_demonstrations`'s ``before_step`` hook).
"""

from __future__ import annotations

import argparse
import datetime
import itertools
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np
from PIL import Image, ImageDraw

from catmouse.behaviours import SCRIPTED_CATS, SCRIPTED_TOYS, ScriptedDriver, ScriptedPolicy
from catmouse.behaviours.base import NoisyPolicy
from catmouse.core.config import EnvConfig
from catmouse.core.extras import install_hint
from catmouse.record import SessionRecorder
from catmouse.render import Renderer
from catmouse.core.state import WorldState
from catmouse.tasks import TASKS, Task, get_task

__all__ = ["DEFAULT_TASK", "DemoError", "PointerToy", "DemoWindow", "SessionResult", "hud_lines",
           "demo_tasks", "session_path", "record_demonstrations", "main"]

DEFAULT_TASK = "playmeow_dot-v1"
"""The task demonstrations are recorded on by default: a laser dot against a stalking cat."""
HUD_LINE = 15
"""Pixels per line of the HUD strip."""
HUD_PAD = 5
HUD_BG = (250, 248, 243)
HUD_TEXT = (40, 40, 40)


class DemoError(ValueError):
    """Bad input to the demo: the message says what and why."""


# ---------------------------------------------------------------------------------------- the toy
class PointerToy(ScriptedPolicy):
    """The toy follows a pointer: desired velocity ``gain * (pointer - toy position)``, capped at the
    toy's ``v_max``; it stands still while there is no pointer yet.

    Args:
        gain: 1/s; how fast the toy closes the distance (``gain * dt`` below 1 does not overshoot).

    Set :attr:`pointer` to ``(x, y)`` in room metres (:meth:`point_at` clips it to the room). The
    pointer is kept across episodes, as a real pointer stays where it is.
    """

    role = "toy"

    def __init__(self, config: EnvConfig, agent: str = "mouse_0", gain: float = 5.0):
        super().__init__(config, agent)
        g = float(gain)
        if not (math.isfinite(g) and g > 0):
            raise ValueError(f"PointerToy.gain={gain!r}: must be a positive number")
        self.gain = g
        self.pointer: tuple | None = None

    def point_at(self, x: float, y: float) -> None:
        """Put the pointer at (x, y) m, clipped to the room."""
        room = self.config.room
        self.pointer = (min(max(float(x), 0.0), room.width), min(max(float(y), 0.0), room.height))

    def desired_velocity(self, world: WorldState) -> tuple:
        if self.pointer is None:
            return 0.0, 0.0
        i = self.index
        vx = self.gain * (self.pointer[0] - world.x[i])
        vy = self.gain * (self.pointer[1] - world.y[i])
        n = math.hypot(vx, vy)
        if n > self.v_max:
            vx, vy = vx * self.v_max / n, vy * self.v_max / n
        return vx, vy


# ---------------------------------------------------------------------------------------- the HUD
def hud_lines(world: WorldState, config: EnvConfig, seed: int | None, demonstrator: str = "") -> list:
    """The HUD's text: the session line (seed, time left in seconds, who plays), then one line per
    cat (interest 0–1, tiredness / the threshold at which it tires, engaged yes/no)."""
    left = max(config.max_cycles - world.step, 0) / config.control_hz
    head = f"seed {seed}   time left {left:.1f} s"
    if demonstrator:
        head += f"   {demonstrator}"
    lines = [head + "   (Esc: stop)"]
    for c, cat in enumerate(config.cats):
        lines.append(f"{cat}: interest {world.interest[c]:.2f}   tiredness {world.tiredness[c]:.1f}"
                     f"/{config.energy.threshold:g}   engaged {'yes' if world.engaged[c] else 'no'}")
    return lines


def hud_image(lines: Sequence[str], width: int) -> np.ndarray:
    """`lines` drawn (Pillow) on a strip `width` pixels wide, as a uint8 (H, W, 3) array."""
    img = Image.new("RGB", (width, 2 * HUD_PAD + HUD_LINE * len(lines)), HUD_BG)
    d = ImageDraw.Draw(img)
    for k, text in enumerate(lines):
        d.text((8, HUD_PAD + HUD_LINE * k), text, fill=HUD_TEXT)
    return np.asarray(img, dtype=np.uint8)


# ---------------------------------------------------------------------------------------- the window
class DemoWindow:
    """A pygame window: the env's frame with the HUD strip under it, and the pointer read back.

    :meth:`poll` reads the events: ``MOUSEMOTION`` and ``MOUSEBUTTONDOWN`` move :attr:`pointer`
    (room metres, by :meth:`Renderer.to_m`; None until the pointer first moves), ``QUIT`` or Esc
    set :attr:`closed`. :meth:`show` draws a frame; :meth:`tick` paces the loop in real time.
    """

    def __init__(self, config: EnvConfig, n_hud_lines: int, title: str = "catmouse demo"):
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
        except ImportError:
            raise DemoError(f"the demo window needs pygame: {install_hint('human')}") from None
        self._pg = pygame
        self.renderer = Renderer(config)
        self.size = (self.renderer.w, self.renderer.h + 2 * HUD_PAD + HUD_LINE * n_hud_lines)
        pygame.display.init()
        self.screen = pygame.display.set_mode(self.size)
        pygame.display.set_caption(title)
        self.clock = pygame.time.Clock()
        self.pointer: tuple | None = None
        self.closed = False

    def poll(self) -> None:
        """Read the pending events into :attr:`pointer` and :attr:`closed`."""
        pg = self._pg
        for ev in pg.event.get():
            if ev.type in (pg.MOUSEMOTION, pg.MOUSEBUTTONDOWN):
                self.pointer = self.renderer.to_m(*ev.pos)
            elif ev.type == pg.QUIT or (ev.type == pg.KEYDOWN and ev.key == pg.K_ESCAPE):
                self.closed = True

    def show(self, frame: np.ndarray, lines: Sequence[str]) -> None:
        """Draw `frame` (uint8 (H, W, 3)) with the HUD `lines` under it and flip."""
        hud = hud_image(lines, frame.shape[1])
        arr = np.concatenate([frame, hud], axis=0)
        surf = self._pg.surfarray.make_surface(arr.swapaxes(0, 1))
        self.screen.blit(surf, (0, 0))
        self._pg.display.flip()

    def tick(self, hz: float) -> None:
        """Wait so that the loop runs at `hz` steps a second."""
        self.clock.tick(hz)

    def close(self) -> None:
        if self.screen is not None:
            self._pg.display.quit()
            self.screen = None


# ---------------------------------------------------------------------------------------- sessions
@dataclass(frozen=True)
class SessionResult:
    """One session written."""

    path: Path
    """The CSV (its sidecar is the same name with ``.json``)."""
    seed: int
    steps: int
    """Control steps played."""
    end_reason: str
    """The env's end reason, or ``"quit"`` when the window was closed during the session."""
    duration_s: float
    """Simulated seconds played (``steps / control_hz``)."""

    def line(self) -> str:
        return f"{self.path}: {self.steps} steps, {self.end_reason}, {self.duration_s:.1f} s"


def demo_tasks() -> list:
    """The tasks demonstrations can be recorded on: the toy is the one learner, every cat scripted."""
    out = []
    for name, t in TASKS.items():
        cfg = t.config
        if tuple(t.learners) == (cfg.agents[-1],) and all(c in t.scripted for c in cfg.cats):
            out.append(name)
    return out


def session_path(folder, prefix: str, seed: int) -> Path:
    """``folder/<prefix>_seed<seed>.csv``."""
    return Path(folder) / f"{prefix}_seed{seed}.csv"


def _check_task(name: str) -> Task:
    if name not in TASKS:
        raise DemoError(f"unknown task {name!r}; known tasks: {', '.join(TASKS)}")
    if name not in demo_tasks():
        raise DemoError(f"task {name!r} cannot be demonstrated: it needs the toy as its one learner "
                        f"and every cat scripted; tasks that can: {', '.join(demo_tasks())}")
    return get_task(name)


def _check_seeds(seeds, episodes):
    if episodes is not None and (isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1):
        raise DemoError(f"episodes={episodes!r}: must be a positive integer")
    if seeds is None:
        return None
    seeds = list(seeds)
    if not seeds:
        raise DemoError("seeds: the list is empty; give at least one seed")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise DemoError(f"seeds: {s!r} is not a non-negative integer")
    dup = sorted({s for s in seeds if seeds.count(s) > 1})
    if dup:
        raise DemoError(f"seeds: {dup} given more than once (each seed is one file)")
    seeds = [int(s) for s in seeds]
    return seeds[:episodes] if episodes is not None else seeds


def _check_free(folder: Path, prefix: str, seeds, overwrite: bool) -> None:
    """Refuse (FileExistsError) if a session this run may write exists already."""
    if overwrite:
        return
    if seeds is None:  # open-ended: any <prefix>_seed<N> may be reached
        found = sorted(p.name for p in folder.glob(f"{prefix}_seed*")
                       if p.name[len(prefix) + 5:].split(".")[0].isdigit())
    else:
        found = [p.name for s in seeds for p in _files(session_path(folder, prefix, s)) if p.exists()]
    if found:
        raise FileExistsError(f"{folder}: sessions exist already ({', '.join(found[:4])}"
                              f"{', ...' if len(found) > 4 else ''}); pass --overwrite to replace them, "
                              "or choose another --name or folder")


def _files(csv_path: Path) -> tuple:
    return csv_path, csv_path.with_suffix(".json"), csv_path.with_name(csv_path.name + ".partial")


def _cat_policies(task: Task, config: EnvConfig) -> dict:
    pols = {}
    for agent, (name, params) in task.scripted.items():
        if name not in SCRIPTED_CATS:
            raise DemoError(f"task {task.name}: scripted {agent}={name!r} is not one of "
                            f"{sorted(SCRIPTED_CATS)}")
        pols[agent] = SCRIPTED_CATS[name](config, agent, **params)
    return pols


def _play(env, policies: dict, toy: ScriptedPolicy, path: Path, seed: int, meta: dict, overwrite: bool,
          window: DemoWindow | None, realtime: bool, demonstrator: str,
          before_step: Callable | None) -> SessionResult:
    """Play and record one session; the window (if any) is drawn and read every step."""
    cfg = env.config
    labels = {toy.agent: lambda: toy.intended} if isinstance(toy, NoisyPolicy) else None
    rec = SessionRecorder(env, path, meta=meta, overwrite=overwrite, labels=labels)
    driver = ScriptedDriver(rec, {**policies, toy.agent: toy})
    end = "quit"
    try:
        driver.reset(seed=seed)
        while env.agents:
            if window is not None:
                window.show(env.render(), hud_lines(env.world, cfg, seed, demonstrator))
                if realtime:
                    window.tick(cfg.control_hz)
                if before_step is not None:
                    before_step(window, env)
                window.poll()
                if window.closed:
                    break
                if isinstance(toy, PointerToy) and window.pointer is not None:
                    toy.point_at(*window.pointer)
            infos = driver.step()[4]
            if infos[toy.agent]["end_reason"] is not None:
                end = infos[toy.agent]["end_reason"]
        if end == "quit" and rec.writer is not None and not rec.writer.closed:
            rec.writer.meta["end_reason"] = "quit"
    finally:
        rec.close()
    steps = env.world.step
    return SessionResult(path=path, seed=seed, steps=steps, end_reason=end, duration_s=steps / cfg.control_hz)


def record_demonstrations(folder, *, task: str = DEFAULT_TASK, expert: str | None = None,
                          expert_params: dict | None = None, seeds: Iterable[int] | None = None,
                          episodes: int | None = None, name: str = "demo", overwrite: bool = False,
                          show: bool | None = None, realtime: bool = True, max_seconds: float | None = None,
                          pointer_gain: float = 5.0, noise: float = 0.0, before_step: Callable | None = None,
                          on_session: Callable | None = None) -> list:
    """Record demonstration sessions into `folder` (made if missing) and return their
    :class:`SessionResult` list.

    Args:
        task: the task's env config and scripted cats (see :func:`demo_tasks`).
        expert: a scripted toy of :data:`~catmouse.behaviours.SCRIPTED_TOYS` (with `expert_params`);
            None: a person with the pointer (:class:`PointerToy`, gain `pointer_gain`).
        seeds: one session per seed; None: 0, 1, 2, … until the window is closed (a person only).
        episodes: at most this many sessions.
        name: file prefix: ``<name>_seed<S>.csv`` / ``.json``.
        overwrite: replace sessions that exist (otherwise ``FileExistsError`` before anything runs).
        show: open the window; default: for a person yes, for an expert no (a person always needs it).
        realtime: pace the window at the control rate (False: as fast as it draws; tests).
        max_seconds: cap a session at this many seconds (the env's ``max_cycles``; default the task's).
        noise: with an expert: the noise injected into its actions (:class:`NoisyPolicy`: the standard
            deviation per axis of a continuous action, the chance of a random discrete one); 0: none.
        before_step: ``f(window, env)`` called before the events are read at every step (tests post
            events with it).
        on_session: ``f(result)`` called after each session is written.
    """
    t = _check_task(task)
    if expert is not None and expert not in SCRIPTED_TOYS:
        raise DemoError(f"unknown expert {expert!r}; known experts: {', '.join(SCRIPTED_TOYS)}")
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        raise DemoError(f"name={name!r}: must be a plain file name prefix")
    seeds = _check_seeds(seeds, episodes)
    if seeds is None:
        if expert is not None and episodes is None:
            raise DemoError("an expert records a fixed set: give seeds (--seeds S ...) or episodes "
                            "(--episodes N)")
        if episodes is not None:
            seeds = list(range(episodes))
    if show is None:
        show = expert is None
    if expert is None and not show:
        raise DemoError("a person needs the window: show=False works with an expert only")
    try:
        noise = NoisyPolicy.check_noise(noise, t.config.action_mode == "discrete")
    except ValueError as e:
        raise DemoError(str(e)) from None
    if noise and expert is None:
        raise DemoError("noise is injected into an expert's actions: give an expert (--expert NAME)")
    overrides = {"render_mode": "rgb_array"}
    if max_seconds is not None:
        s = float(max_seconds)
        if not (math.isfinite(s) and s > 0):
            raise DemoError(f"max_seconds={max_seconds!r}: must be a positive number")
        overrides["max_cycles"] = max(1, round(s * t.config.control_hz))
    env = t.make_env(**overrides)
    cfg = env.config
    toy_agent = cfg.agents[-1]
    if expert is not None:
        toy = SCRIPTED_TOYS[expert](cfg, toy_agent, **dict(expert_params or {}))
        if noise:
            toy = NoisyPolicy(toy, noise)
        demonstrator = f"expert:{expert}"
    else:
        toy = PointerToy(cfg, toy_agent, gain=pointer_gain)
        demonstrator = "human"
    cats = _cat_policies(t, cfg)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    _check_free(folder, name, seeds, overwrite)

    meta = {"demonstrator": demonstrator, "task": t.name,
            "scripted": {a: {"behaviour": n, "params": p} for a, (n, p) in t.scripted.items()}}
    if expert is not None:
        meta["expert_params"] = dict(expert_params or {})
        if noise:
            meta["noise"] = noise
    else:
        meta["pointer_gain"] = toy.gain
        meta["realtime"] = bool(realtime)
    window = DemoWindow(cfg, 1 + cfg.n_cats) if show else None
    results = []
    try:
        for seed in (seeds if seeds is not None else itertools.count()):
            m = dict(meta)
            if expert is None:
                m["recorded_at"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
            r = _play(env, cats, toy, session_path(folder, name, seed), seed, m, overwrite, window, realtime,
                      demonstrator, before_step)
            results.append(r)
            if on_session is not None:
                on_session(r)
            if window is not None and window.closed:
                break
    finally:
        if window is not None:
            window.close()
        env.close()
    return results


# ---------------------------------------------------------------------------------------- the CLI
DESCRIPTION = """\
Record demonstrations as session logs (CSV + JSON sidecar at the physics rate).

A person drives the toy (the laser dot, or the toy mouse) with the pointer while the task's
scripted cats play; the strip under the room shows each cat's interest, tiredness and engagement,
and the session's seed and time left. Close the window or press Esc to stop: the session being
played is kept (end reason "quit"). With --expert a scripted toy plays instead, with no window
unless --show; with --seeds the sessions are deterministic, so --expert NAME --seeds ... remakes a
set byte for byte. Bad input exits with status 2."""
def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a positive number")
    return v


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a positive integer")
    return v


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: a seed must be a non-negative integer")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m catmouse.demo", description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog="examples:\n"
               "  python -m catmouse.demo --record demos/                  # a person, seeds 0, 1, 2, ...\n"
               "  python -m catmouse.demo --record demos/ --seeds 0 1 2    # a person, three sessions\n"
               "  python -m catmouse.demo --record demos/ --expert run_away --seeds 0 1 2 3  # reproducible\n"
               "  python -m catmouse.demo --record demos/ --expert circle --episodes 50 --noise 0.3  # DART\n"
               f"\ntasks: {', '.join(demo_tasks())}\nexperts: {', '.join(SCRIPTED_TOYS)}")
    p.add_argument("--record", type=Path, required=True, metavar="DIR",
                   help="folder for the session logs (created if missing)")
    p.add_argument("--task", default=DEFAULT_TASK, metavar="NAME",
                   help=f"the env config and scripted cats (default {DEFAULT_TASK})")
    p.add_argument("--expert", metavar="NAME",
                   help="a scripted toy plays instead of a person (no window unless --show)")
    p.add_argument("--show", action="store_true", help="with --expert: watch it in the window")
    p.add_argument("--noise", type=_positive_float, default=0.0, metavar="SIGMA",
                   help="with --expert: noise injected into its actions, the intended ones logged (DART): "
                        "the standard deviation of a continuous action, the chance of a random discrete one")
    p.add_argument("--seeds", type=_seed, nargs="+", metavar="S",
                   help="one session per seed (default: 0, 1, 2, ... until the window is closed)")
    p.add_argument("--episodes", type=_positive_int, metavar="N", help="at most N sessions")
    p.add_argument("--max-seconds", type=_positive_float, metavar="S",
                   help="cap each session at S seconds (default: the task's length)")
    p.add_argument("--name", default="demo", metavar="PREFIX",
                   help="file names PREFIX_seed<S>.csv/.json (default demo)")
    p.add_argument("--overwrite", action="store_true", help="replace sessions that exist")
    p.add_argument("--no-realtime", action="store_true", help="do not pace the window at the control rate")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        record_demonstrations(args.record, task=args.task, expert=args.expert, seeds=args.seeds,
                              episodes=args.episodes, name=args.name, overwrite=args.overwrite,
                              show=True if args.show else None, realtime=not args.no_realtime,
                              max_seconds=args.max_seconds, noise=args.noise,
                              on_session=lambda r: print(r.line(), flush=True))
    except (DemoError, FileExistsError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # the session being played was finished as a partial log
        print("interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
