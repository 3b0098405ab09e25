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
import threading
import time

from benchmarks.experiment import RunError, RunSpec, parse_value, prepare, run_one
from benchmarks.io import SCRATCH, check_output
from benchmarks.registry import ALGORITHMS
from benchmarks.tasks import TASKS

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def _epilog() -> str:
    lines = ["algorithms:"]
    lines += [f"  {n:12s} {e.summary}" for n, e in ALGORITHMS.items()]
    lines += ["", "tasks:"]
    for n, t in TASKS.items():
        lines.append(f"  {n:18s} learners {', '.join(t.learners)}; default --steps {t.steps:,}")
        lines.append(f"  {'':18s} {t.description}")
    lines += ["", "example:", "  python -m benchmarks.run --algo qlearning --task toy_vs_stalker-v0 --seeds 0 1 2 3 4 "
              "--workers 2   # into runs/", "  python -m benchmarks.report   # runs/README.md"]
    return "\n".join(lines)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.run", description=__doc__.split("\n\n")[0],
                                 epilog=_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algo", nargs="+", required=True, choices=list(ALGORITHMS), metavar="ALGO",
                    help=f"one or more of: {', '.join(ALGORITHMS)}")
    ap.add_argument("--task", nargs="+", default=["cat_and_mouse-v0"], choices=list(TASKS), metavar="TASK",
                    help=f"one or more of: {', '.join(TASKS)} (default: cat_and_mouse-v0)")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0], help="run seeds (default: 0)")
    ap.add_argument("--steps", type=int, help="training env steps per run (default: the task's; see below)")
    ap.add_argument("--out", default=str(SCRATCH), help="results root (default: runs); results/ holds the committed "
                    "reference results and needs --reference")
    ap.add_argument("--reference", action="store_true",
                    help="allow --out inside results/ (to make or extend the reference results)")
    ap.add_argument("--name", help="folder name under the task instead of the algorithm's (one --algo only)")
    ap.add_argument("--set", nargs="+", action="extend", default=[], metavar="KEY=VALUE", dest="overrides",
                    help="algorithm arguments, e.g. --set alpha=0.2 eps_end=0.01 (values parsed as JSON)")
    ap.add_argument("--workers", type=int, default=1, help="runs in parallel local processes (default: 1)")
    ap.add_argument("--ray", metavar="ADDRESS", help="run as Ray tasks: 'local' starts a local Ray instance, "
                    "anything else is passed to ray.init(address=...)")
    ap.add_argument("--resume", action="store_true",
                    help="continue unfinished runs from their latest checkpoint; skip finished ones")
    ap.add_argument("--checkpoint-every", type=int, help="env steps between checkpoints (default: a tenth of --steps)")
    ap.add_argument("--eval-episodes", type=int, help="evaluation episodes on held-out seeds (default: the task's)")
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
                                   checkpoint_every=args.checkpoint_every, resume=args.resume,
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
        raise RunError("--ray needs the ray package: pip install 'catmouse[ray]'") from None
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
