"""What a run is, checked before anything is written: :class:`RunSpec` (the command line's
request), the algorithm's config from ``--set``, the run's identity and provenance, and
:func:`prepare` (new, resume or complete). The folder layout: :mod:`benchmarks.experiment`."""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import platform
import subprocess
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

from benchmarks.evaluate import clean, differences
from benchmarks.registry import get_algorithm
from benchmarks.tasks import get_task
from catmouse.core.config import jsonable

PACKAGES = ("catmouse", "numpy", "scipy", "pymunk", "gymnasium", "pettingzoo", "matplotlib", "tqdm", "torch",
            "torchrl", "ray")
CKPT_DIR = "checkpoints"


class RunError(Exception):
    """Bad input: the runner prints it and exits with status 2, having written nothing."""


class DamagedCheckpointWarning(UserWarning):
    """A checkpoint that cannot be resumed from; the run continues from an earlier one."""


@dataclass
class RunSpec:
    """What the command line asks of one run."""

    task: str
    algo: str
    seed: int
    out: str = "runs"
    steps: int | None = None
    """Env steps of training (default: the algorithm's default for the task)."""
    overrides: dict = field(default_factory=dict)
    """Algorithm config fields (``--set``)."""
    name: str | None = None
    """Folder name under the task (default: the learner's ``run_name(config)``, else the algorithm's name)."""
    eval_episodes: int | None = None
    checkpoint_every: int | None = None
    """Env steps between checkpoints (default: a tenth of the budget)."""
    eval_every: int | None = None
    """Env steps between the points of ``eval_curve.csv`` (default: the checkpoint interval; 0: none)."""
    curve_episodes: int | None = None
    """Held-out episodes at each point of ``eval_curve.csv`` (default: 10, a batched learner's 5)."""
    keep_checkpoints: int = 2
    resume: bool = False
    quiet: bool = False
    position: int = 0
    """Line of the progress bar (parallel runs)."""
    command: list = field(default_factory=list)

    @property
    def run_dir(self) -> Path:
        return Path(self.out) / self.task / (self.name or self.algo) / f"seed_{self.seed}"

    @property
    def label(self) -> str:
        return f"{self.task} {self.name or self.algo} seed {self.seed}"


# --------------------------------------------------------------------------- config parsing
def parse_value(text: str):
    """``--set`` values: JSON when it parses (numbers, lists, dicts, true/false), else a string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def build_config(cls, overrides: dict, algo: str):
    """The algorithm's config dataclass with `overrides`, coerced to the defaults' types, validated."""
    base = cls()
    known = {f.name: f for f in dataclasses.fields(cls)}
    kw = {}
    for k, v in overrides.items():
        if k not in known:
            raise RunError(f"--set {k}=...: {algo} has no argument {k!r}; its arguments: {', '.join(known)} "
                           f"(python -m benchmarks.run --algo {algo} --help describes them)")
        default = getattr(base, k)
        if isinstance(default, tuple) and isinstance(v, list):
            v = tuple(v)
        elif isinstance(default, float) and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        kw[k] = v
    cfg = dataclasses.replace(base, **kw)
    try:
        cfg.validate()
    except ValueError as e:
        raise RunError(f"--set: {e}") from None
    return cfg


def batch_frames(learner_cls, config) -> int | None:
    """Env steps per batch of a batched learner with `config` (``Config.frames_per_batch``): its
    budget is rounded up to whole batches. None for the others, which train in whole episodes."""
    return int(config.frames_per_batch) if getattr(learner_cls, "batched", False) else None


def normalise(obj):
    """The JSON form of `obj` (tuples become lists), as read back from config.json."""
    return json.loads(json.dumps(clean(jsonable(obj)), sort_keys=True, default=str))


DOT_ONLY = ("head_keep_out",)
"""Env config fields that play no part with a toy mouse: left out when a mouse run's recorded
config is compared with the command line's (runs recorded under env v0, whose default head
keep-out was 0.05 m, still match their tasks)."""


def comparable(identity: dict) -> dict:
    """A run's identity as it is compared: without the env fields its toy does not use."""
    env = identity.get("task", {}).get("env_config", {})
    if env.get("toy") != "mouse":
        return identity
    env = {k: v for k, v in env.items() if k not in DOT_ONLY}
    return {**identity, "task": {**identity["task"], "env_config": env}}


def provenance(command) -> dict:
    root = Path(__file__).resolve().parents[2]
    commit = dirty = None
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10).stdout.strip() or None
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10).stdout
        dirty = bool(status.strip()) if commit else None
    except (OSError, subprocess.SubprocessError):
        pass
    versions = {}
    for p in PACKAGES:
        try:
            versions[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            pass
    return {"git_commit": commit, "git_dirty": dirty, "packages": versions,
            "python": platform.python_version(), "platform": platform.platform(), "command": list(command),
            "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}


# --------------------------------------------------------------------------- preparation
@dataclass
class Prepared:
    spec: RunSpec
    task: object
    learner_cls: type
    config: object
    steps: int
    eval_episodes: int
    identity: dict
    state: str
    """``new``, ``resume`` (from the newest valid checkpoint) or ``complete`` (skipped with --resume)."""
    checkpoint: Path | None = None
    """The newest checkpoint file of a run to resume (:meth:`Run.resume` checks that it reads back)."""


def checkpoints(run_dir: Path) -> list:
    """A run's checkpoint files, newest first."""
    return sorted((Path(run_dir) / CKPT_DIR).glob("step_*.npz"), reverse=True)


def latest_checkpoint(run_dir: Path) -> Path | None:
    found = checkpoints(run_dir)
    return found[0] if found else None


class _Damaged(Exception):
    """A checkpoint file that does not read back as one of this run's checkpoints."""


def prepare(spec: RunSpec, task=None) -> Prepared:
    """Check everything about a run before anything is written; raise RunError on bad input.

    `task` overrides the registered task named ``spec.task`` (a custom ``Task`` through the same
    runner; its description is recorded in config.json all the same)."""
    try:
        task = task if task is not None else get_task(spec.task)
        cls = get_algorithm(spec.algo)
    except ValueError as e:
        raise RunError(str(e)) from None
    try:
        cls.check_task(task)
    except ValueError as e:
        raise RunError(str(e)) from None
    cfg = build_config(cls.Config, spec.overrides, spec.algo)
    if spec.name is None:
        spec = dataclasses.replace(spec, name=cls.run_name(cfg) if hasattr(cls, "run_name") else spec.algo)
    steps = spec.steps if spec.steps is not None else cls.default_steps(task)
    if steps < 1:
        raise RunError(f"--steps={steps}: must be at least 1")
    n_eval = spec.eval_episodes if spec.eval_episodes is not None else task.eval_episodes
    if not 1 <= n_eval <= 1000:
        raise RunError(f"--eval-episodes={n_eval}: must be in 1..1000")
    if spec.eval_every is not None and spec.eval_every < 0:
        raise RunError(f"--eval-every={spec.eval_every}: must be at least 0 (0: no periodic evaluation)")
    if spec.curve_episodes is not None and not 1 <= spec.curve_episodes <= 1000:
        raise RunError(f"--curve-episodes={spec.curve_episodes}: must be in 1..1000")
    if spec.seed < 0 or spec.seed > 1999:
        raise RunError(f"--seeds: seed {spec.seed} must be in 0..1999 (env seeds are derived from it)")
    identity = normalise({"task": dict(task.describe(), env_config=task.config), "algo": spec.algo,
                          "name": spec.name or spec.algo, "algo_config": cfg, "seed": spec.seed,
                          "steps": steps, "eval_episodes": n_eval})
    run_dir = spec.run_dir
    cfg_path = run_dir / "config.json"
    state, ckpt = "new", None
    if cfg_path.exists():
        try:
            existing = json.loads(cfg_path.read_text())["run"]
        except (json.JSONDecodeError, KeyError, OSError) as e:
            raise RunError(f"{cfg_path} is not a run's config ({e}); not touching {run_dir}") from None
        diff = differences(comparable(existing), comparable(identity))
        if diff:
            raise RunError(f"{run_dir} holds a run with another config; not overwriting it. Differences: "
                           + "; ".join(diff[:6]) + (" ..." if len(diff) > 6 else "")
                           + ". Use another --out or --name, or delete the folder.")
        if (run_dir / "eval.json").exists():
            if not spec.resume:
                raise RunError(f"{run_dir} already holds this finished run; not overwriting it "
                               "(--resume skips finished runs; delete the folder to run it again)")
            state = "complete"
        elif not spec.resume:
            raise RunError(f"{run_dir} holds an unfinished run of this config: continue it with --resume, "
                           "or delete the folder")
        else:
            ckpt = latest_checkpoint(run_dir)
            if ckpt is None:
                raise RunError(f"--resume: no checkpoint in {run_dir / CKPT_DIR}; cannot continue that run "
                               "(delete the folder to start it again)")
            state = "resume"
    elif spec.resume:
        raise RunError(f"--resume: no run to resume at {run_dir} (no config.json; missing checkpoint). "
                       "Run without --resume to start it.")
    elif run_dir.exists() and any(run_dir.iterdir()):
        raise RunError(f"{run_dir} exists and is not a run folder (no config.json); not writing into it")
    if state == "new" and hasattr(cls, "check_run"):
        try:
            cls.check_run(task, cfg)
        except ValueError as e:
            raise RunError(str(e)) from None
    return Prepared(spec, task, cls, cfg, steps, n_eval, identity, state, ckpt)

