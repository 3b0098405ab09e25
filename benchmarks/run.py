"""The benchmark runner: ``python -m benchmarks.run --algo NAME [--task T ...] [--seeds S ...]``.

Runs every (task, algorithm, seed) of the command line — in this process, in ``--workers K``
local processes, or as Ray tasks (``--ray local`` or ``--ray ADDRESS``) — each into its own
folder ``<out>/<task>/<algo>/seed_<n>/`` (layout: ``benchmarks.experiment``); ``<out>`` is
``runs/`` unless given, and ``results/`` (the committed reference results) needs ``--reference``.
Every run is checked
before any starts: an unknown algorithm or task, a bad ``--set``, a folder that holds another
config, a finished run, or a ``--resume`` without a checkpoint is an error (exit status 2) and
nothing is written.

Ctrl-C: each run finishes its current episode, writes a checkpoint and its episodes, and the
runner exits with status 130; ``--resume`` continues from there to the same result as an
uninterrupted run (a second Ctrl-C stops at once, keeping the episodes done and the last
checkpoint). With Ray, finished runs are kept and unfinished ones are cancelled.
"""

from __future__ import annotations

import argparse
import signal
import sys
import textwrap
import threading
import time

from benchmarks.experiment import RunError, RunSpec, batch_frames, parse_value, prepare, run_one
from benchmarks.io import SCRATCH, check_output
from benchmarks.registry import ALGORITHMS, arguments
from benchmarks.tasks import TASKS
from catmouse.core.extras import install_hint

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


# --------------------------------------------------------------------------- help
def _compact(n: int) -> str:
    """An exact step count, short: 2,000,000 -> 2M, 600,000 -> 600k, 12,345 -> 12,345."""
    if n % 1_000_000 == 0:
        return f"{n // 1_000_000}M"
    return f"{n // 1000}k" if n % 1000 == 0 else f"{n:,}"


def default_budget(cls, task) -> int | None:
    """The env steps a run of learner `cls` on `task` trains without ``--steps``: the
    ``default_steps`` that ``benchmarks.experiment.prepare`` calls; None where it cannot run the task."""
    try:
        cls.check_task(task)
    except ValueError:
        return None
    return cls.default_steps(task)


def _rounding(classes: dict) -> str:
    """How each algorithm's budget is rounded up: whole batches (of its default config) or whole episodes."""
    batched, episodic = {}, []
    for name, cls in classes.items():
        cfg = cls.Config()
        per = batch_frames(cls, cfg)
        if per is None:
            episodic.append(name)
        else:
            batched.setdefault(f"{cfg.num_envs} worlds x {cfg.rollout_len} steps = "
                               f"{per:,} env steps", []).append(name)
    parts = [", ".join(f"{', '.join(names)} to whole batches of {size}" for size, names in batched.items())
             + " (their default num_envs and rollout_len; --set changes them)"] if batched else []
    parts += [f"{', '.join(episodic)} to whole episodes"] if episodic else []
    return "--steps (and each default) rounds up: " + "; ".join(parts) + "."


def _budget_table(classes: dict) -> list:
    """Task x algorithm: the default budget (``-``: the algorithm cannot run the task)."""
    names = list(classes)
    cells = {t: [default_budget(classes[a], task) for a in names] for t, task in TASKS.items()}
    text = {t: ["-" if v is None else _compact(v) for v in row] for t, row in cells.items()}
    widths = [max(len(a), *(len(text[t][j]) for t in TASKS)) for j, a in enumerate(names)]
    tw = max(len(t) for t in TASKS)
    lines = [f"  {'task':{tw}s}  " + " ".join(f"{a:>{w}s}" for a, w in zip(names, widths))]
    lines += [f"  {t:{tw}s}  " + " ".join(f"{c:>{w}s}" for c, w in zip(text[t], widths)) for t in TASKS]
    return lines


def _wrap(text: str, indent: str) -> list:
    return textwrap.wrap(text, width=100, initial_indent=indent, subsequent_indent=indent,
                         break_on_hyphens=False) or [indent.rstrip()]


def _algo_help(name: str) -> list:
    """One algorithm's section of ``--algo NAME --help``: its budgets and its ``--set`` arguments."""
    entry = ALGORITHMS[name]
    cls = entry.load()
    lines = _wrap(f"{name}: {entry.summary}", "")
    runs = {t: default_budget(cls, task) for t, task in TASKS.items()}
    lines += ["", "  default --steps (without --steps):"]
    lines += [f"    {t:24s} {v:>12,}" for t, v in runs.items() if v is not None]
    other = [t for t, v in runs.items() if v is None]
    if other:
        lines += _wrap(f"cannot run: {', '.join(other)}", "    ")
    cfg = cls.Config()
    per = batch_frames(cls, cfg)
    lines += _wrap(f"--steps rounds up to whole batches of num_envs x rollout_len = {cfg.num_envs} x "
                   f"{cfg.rollout_len} = {per:,} env steps (with the defaults)" if per is not None
                   else "--steps rounds up to whole episodes", "  ")
    lines += ["", f"  --set arguments of {name} (KEY=VALUE; VALUE is read as JSON, else as a string):"]
    for arg in arguments(cls.Config):
        lines.append(f"    {arg.name}: {arg.type} = {arg.default_text}")
        lines += _wrap(arg.doc or "(undocumented)", "        ")
    return lines


def _population_lines() -> list:
    """The cats of the days tasks (catmouse.behaviours.population: its docstring has every axis,
    range and source)."""
    from catmouse.behaviours.population import POPULATION_V0 as pop
    lines = _wrap(f"the cat population {pop.version} of the *_days tasks (train on the train cats, scored "
                  "on the held-out ones; every axis, its range and source: "
                  "catmouse/behaviours/population.py):", "")
    lines.append(f"  {'name':6s} {'set':8s} {'walk':>5s} {'sprint':>6s} {'react':>6s} {'init':>5s} "
                 f"{'noise':>6s} {'erratic':>7s} {'hab rate':>8s} {'rest':>5s}")
    for c in pop.cats:
        p = c.params
        lines.append(f"  {c.name:6s} {c.set:8s} {p.walk_speed:5.3f} {p.sprint_speed:6.2f} "
                     f"{p.reaction_time:6.3f} {p.initial_interest:5.3f} {p.perception_noise:6.3f} "
                     f"{p.erratic:7.3f} {c.habituation[0]:8.4f} {c.habituation[2]:5.3f}")
    return lines


def _epilog(algos=()) -> str:
    """The help after the options: with `algos` (``--algo NAME --help``) their sections, else
    the algorithms, the tasks and the default budgets (this imports every learner)."""
    if algos:
        lines = []
        for name in algos:
            lines += _algo_help(name) + [""]
        return "\n".join(lines[:-1])
    classes = {n: e.load() for n, e in ALGORITHMS.items()}
    lines = _wrap("algorithms (python -m benchmarks.run --algo NAME --help lists NAME's --set arguments, "
                  "their types, defaults and meaning):", "")
    lines += [f"  {n:12s} {e.summary}" for n, e in ALGORITHMS.items()]
    lines += ["", "tasks:"]
    for n, t in TASKS.items():
        lines.append(f"  {n:24s} learners {', '.join(t.learners)}")
        lines += _wrap(t.description, f"  {'':24s} ")
    lines += [""] + _population_lines()
    lines += [""] + _wrap("default --steps (env steps of training) of each task and algorithm, the "
                          "budget a run gets without --steps (-: the algorithm cannot run the task):", "")
    lines += _budget_table(classes)
    lines += [""] + _wrap(_rounding(classes), "")
    lines += ["", "example:", "  python -m benchmarks.run --algo qlearning --task toy_vs_stalker-v0 "
              "--seeds 0 1 2 3 4 --workers 2   # into runs/",
              "  python -m benchmarks.run --algo ppo --help   # PPO's arguments",
              "  python -m benchmarks.report   # runs/README.md"]
    return "\n".join(lines)


def _algos_in(argv) -> list:
    """The known algorithms named by ``--algo`` in `argv` (before or after ``--help``)."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--algo", nargs="+", default=[])
    known, _ = pre.parse_known_args(argv)
    return [a for a in known.algo if a in ALGORITHMS]


class _Help(argparse.Action):
    """``-h/--help``: the usage and options, then :func:`_epilog` for the ``--algo`` given (made
    only when asked for: it imports the learners)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        parser.epilog = _epilog(_algos_in(parser.argv))
        parser.print_help()
        parser.exit()


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` that keeps the command line it parses (for :class:`_Help`)."""

    argv: list = []

    def parse_known_args(self, args=None, namespace=None):
        self.argv = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(args, namespace)


def parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="python -m benchmarks.run", description=__doc__.split("\n\n")[0], add_help=False,
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-h", "--help", action=_Help, help="show this help: the algorithms, the tasks "
                    "and the default --steps of each; with --algo NAME, NAME's --set arguments and defaults")
    ap.add_argument("--algo", nargs="+", required=True, choices=list(ALGORITHMS), metavar="ALGO",
                    help=f"one or more of: {', '.join(ALGORITHMS)}")
    ap.add_argument("--task", nargs="+", default=["cat_and_mouse-v0"], choices=list(TASKS), metavar="TASK",
                    help=f"one or more of: {', '.join(TASKS)} (default: cat_and_mouse-v0)")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0], help="run seeds (default: 0)")
    ap.add_argument("--steps", type=int, help="training env steps per run (default: the algorithm's "
                    "for the task, in the table below), rounded up to whole batches (deep RL) or "
                    "episodes (the others)")
    ap.add_argument("--out", default=str(SCRATCH), help="results root (default: runs); results/ holds "
                    "the committed reference results and needs --reference")
    ap.add_argument("--reference", action="store_true",
                    help="allow --out inside results/ (to make or extend the reference results)")
    ap.add_argument("--name", help="folder name under the task instead of the algorithm's (one --algo only)")
    ap.add_argument("--set", nargs="+", action="extend", default=[], metavar="KEY=VALUE", dest="overrides",
                    help="algorithm arguments, e.g. --set alpha=0.2 eps_end=0.01 (values parsed as JSON); "
                    "--algo NAME --help lists NAME's")
    ap.add_argument("--workers", type=int, default=1, help="runs in parallel local processes (default: 1)")
    ap.add_argument("--ray", metavar="ADDRESS", help="run as Ray tasks: 'local' starts a local Ray instance, "
                    "anything else is passed to ray.init(address=...)")
    ap.add_argument("--resume", action="store_true",
                    help="continue unfinished runs from their latest checkpoint; skip finished ones")
    ap.add_argument("--checkpoint-every", type=int, help="env steps between checkpoints (default: a "
                    "tenth of --steps)")
    ap.add_argument("--eval-episodes", type=int, help="evaluation episodes on held-out seeds "
                    "(default: the task's)")
    ap.add_argument("--eval-every", type=int, help="env steps between the points of the learning curve "
                    "from held-out evaluation, eval_curve.csv (default: --checkpoint-every's interval; none "
                    "for scripted and bc; 0: none)")
    ap.add_argument("--curve-episodes", type=int,
                    help="held-out episodes at each point of eval_curve.csv (default: 10, a batched "
                    "learner's 5, fewer where a tenth of --steps is less than the points' episodes at "
                    "the time limit)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    return ap


def specs_from(args, argv) -> list:
    if args.name and len(args.algo) > 1:
        raise RunError("--name needs exactly one --algo")
    overrides = {}
    for item in args.overrides:
        k, sep, v = item.partition("=")
        if not sep or not k:
            raise RunError(f"--set {item!r}: expected KEY=VALUE")
        overrides[k] = parse_value(v)
    if args.workers < 1:
        raise RunError(f"--workers={args.workers}: must be at least 1")
    if args.checkpoint_every is not None and args.checkpoint_every < 1:
        raise RunError(f"--checkpoint-every={args.checkpoint_every}: must be at least 1")
    if len(set(args.seeds)) != len(args.seeds):
        raise RunError(f"--seeds {args.seeds}: repeated seed")
    try:
        check_output(args.out, args.reference)
    except ValueError as e:
        raise RunError(str(e)) from None
    command = ["python", "-m", "benchmarks.run"] + list(argv)
    parallel = args.workers > 1 or args.ray
    out = []
    for task in args.task:
        for algo in args.algo:
            for seed in args.seeds:
                out.append(RunSpec(task=task, algo=algo, seed=seed, out=args.out, steps=args.steps,
                                   overrides=overrides, name=args.name, eval_episodes=args.eval_episodes,
                                   checkpoint_every=args.checkpoint_every, eval_every=args.eval_every,
                                   curve_episodes=args.curve_episodes, resume=args.resume,
                                   quiet=args.quiet or bool(args.ray), position=0, command=command))
    if parallel:
        for i, s in enumerate(out):
            s.position = i % args.workers if not args.ray else 0
    return out


def _report(res: dict) -> None:
    if res["status"] == "done":
        lo, hi = res["eval_duration_ci"]
        ci = "" if lo is None else f" [{lo:.1f}, {hi:.1f}]"
        print(f"{res['run']}: {res['steps']:,} steps, {res['steps_per_s']:,.0f} steps/s; eval duration "
              f"{res['eval_duration_s']:.1f} s{ci} -> {res['dir']}", flush=True)
    elif res["status"] == "interrupted":
        print(f"{res['run']}: interrupted at {res['steps']:,} steps ({res['episodes']} episodes written); "
              f"continue with --resume -> {res['dir']}", flush=True)
    else:
        print(f"{res['run']}: {res['status']} -> {res['dir']}", flush=True)


# --------------------------------------------------------------------------- local processes
_STOP = None


def _init_worker(stop):
    global _STOP
    _STOP = stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent turns Ctrl-C into `stop`


def _worker_job(spec):
    if _STOP.is_set():  # Ctrl-C came before this run started: leave its folder alone
        return {"run": spec.label, "dir": str(spec.run_dir), "status": "not started (Ctrl-C)"}
    return run_one(spec, _STOP)


def run_local(specs, workers, stop) -> list:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    ctx = mp.get_context("spawn")
    shared = ctx.Event()
    results = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(shared,)) as ex:
        futures = {ex.submit(_worker_job, s): s for s in specs}
        pending = set(futures)
        while pending:
            if stop.is_set() and not shared.is_set():
                shared.set()
            done = {f for f in pending if f.done()}
            for f in done:
                pending.discard(f)
                res = f.result()
                results.append(res)
                _report(res)
            if not done:
                time.sleep(0.2)
    return results


# --------------------------------------------------------------------------- Ray
def _ray_files(run_dir):
    from pathlib import Path
    root = Path(run_dir)
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def _ray_job(spec, files_in):
    """On a Ray worker: rebuild the run folder (for --resume) in a temporary directory, run,
    and send every file of the folder back."""
    import dataclasses
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        s = dataclasses.replace(spec, out=tmp, quiet=True)
        for rel, data in files_in.items():
            p = s.run_dir / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(data)
        res = run_one(s)
        return res, _ray_files(s.run_dir)


def run_ray(specs, address, stop) -> list:
    try:
        import ray
    except ImportError:
        raise RunError(f"--ray needs the ray package: {install_hint('ray')}") from None
    from benchmarks.io import write_bytes_atomic
    ray.init(address=None if address == "local" else address, include_dashboard=False,
             ignore_reinit_error=True, log_to_driver=False)
    job = ray.remote(num_cpus=1)(_ray_job)
    refs = {}
    for s in specs:
        files = _ray_files(s.run_dir) if s.resume and s.run_dir.exists() else {}
        refs[job.remote(s, files)] = s
    results = []
    try:
        pending = list(refs)
        while pending:
            if stop.is_set():
                for r in pending:
                    ray.cancel(r, force=True)
                print(f"interrupted: {len(pending)} Ray runs cancelled, finished runs kept", flush=True)
                break
            ready, pending = ray.wait(pending, num_returns=1, timeout=0.5)
            for r in ready:
                res, files = ray.get(r)
                spec = refs[r]
                for rel, data in sorted(files.items(), key=lambda kv: kv[0] == "eval.json"):
                    write_bytes_atomic(spec.run_dir / rel, data)  # eval.json last: it marks a finished run
                res["dir"] = str(spec.run_dir)
                results.append(res)
                _report(res)
    finally:
        ray.shutdown()
    if stop.is_set():
        results.append({"status": "interrupted"})
    return results


# --------------------------------------------------------------------------- main
class _CtrlC:
    """First Ctrl-C: ask runs to stop after their episode; the second raises KeyboardInterrupt."""

    def __init__(self):
        self.event = threading.Event()

    def __call__(self, signum, frame):
        if self.event.is_set():
            raise KeyboardInterrupt
        self.event.set()
        print("\nCtrl-C: finishing the current episodes and writing checkpoints (again to stop at once)",
              file=sys.stderr, flush=True)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    try:
        errors = []
        specs = []
        for s in specs_from(args, argv):
            try:
                specs.append(prepare(s).spec)  # with its folder name filled in
            except RunError as e:
                errors.append(str(e))
        if errors:
            raise RunError("\n".join(errors))
    except RunError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    ctrl_c = _CtrlC()
    previous = signal.signal(signal.SIGINT, ctrl_c)
    try:
        if args.ray:
            results = run_ray(specs, args.ray, ctrl_c.event)
        elif args.workers > 1 and len(specs) > 1:
            results = run_local(specs, args.workers, ctrl_c.event)
        else:
            results = []
            for s in specs:
                res = run_one(s, ctrl_c.event)
                results.append(res)
                _report(res)
                if ctrl_c.event.is_set():
                    break
    except RunError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted: episodes written, resume from the last checkpoint with --resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGINT, previous)
    if ctrl_c.event.is_set() or any(r["status"] == "interrupted" for r in results):
        return EXIT_INTERRUPTED
    return 0


if __name__ == "__main__":
    sys.exit(main())
