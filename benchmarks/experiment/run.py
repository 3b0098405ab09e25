"""One benchmark run — (task, algorithm, seed) — from an empty folder to its evaluation.

The run folder ``<out>/<task>/<algo>/seed_<n>/`` (``<algo>`` is ``--name`` when given) holds:

``config.json``
    ``run``: everything that defines the result (the task and its full env config, the
    algorithm and its config, the seed, the step budget, the evaluation episodes): a folder whose
    ``run`` differs from the command line's is "another config"; ``task_description``;
    ``provenance``: git commit (and whether the tree was dirty), package versions, Python, the
    command line, the start time; ``resumed``: one entry per ``--resume``.
``episodes.csv``
    one row per training episode: ``episode, steps`` (env steps at its end), ``length,
    duration_s, return_<agent>`` (every agent), ``end_reason, bumps, prohibited, catches,
    engaged_fraction`` and the learner's extras (``epsilon``), as measured by the recorder
    around the stepper. Definitions: ``catmouse.core.metrics``.
``checkpoints/step_<steps>.npz``
    the learner's state (tables, RNG state) and the counters, at episode boundaries every
    ``checkpoint_every`` steps, at the start, on Ctrl-C and at the end (the last two kept); a
    batched learner's between its batches, with the state of its env's worlds (``env_state``,
    ``catmouse.envs.batched.BatchEnv.snapshot``), and not when it is stopped (it resumes from its last
    regular checkpoint, where an uninterrupted run gave its worlds a fresh Space too).
    ``--resume`` continues from the newest checkpoint that reads back whole; a damaged newer one
    (unreadable, truncated, another run's content) is skipped with a
    :class:`DamagedCheckpointWarning` and recorded in ``config.json``'s ``resumed`` entry.
``tables.npz`` (tabular) / the learner's policy files
    the final policy, which the evaluation reloads.
``eval.json``
    the final evaluation on held-out env seeds (every metric with its 95 % interval, every
    episode) and the learning curve in 20 step bins. Written last: its presence marks a finished run.
``curves.png``
    Game of Cat and Mouse's Figures 2 and 3 for this run.
``timing.json``
    wall time and env steps per second of each training segment (not part of the result).

Determinism: episode k resets the env with ``train_env_seed(seed, k)`` and the learner's RNG is
seeded with ``seed``; a checkpoint holds the learner's whole state at an episode boundary, so a
run resumed from any checkpoint ends bit-identical to an uninterrupted one.

Every file is written atomically (``benchmarks.io``). ``episodes.csv`` is rewritten with each
checkpoint (rows are kept in memory in between), so it never holds fewer rows than the latest
checkpoint; on resume the rows after the checkpoint are dropped and played again.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime as _dt
import io
import json
import os
import platform
import subprocess
import sys
import time
import warnings
from collections import deque
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np

from benchmarks.evaluate import clean, differences, evaluate
from benchmarks.io import write_json_atomic, write_npz_atomic, write_text_atomic
from benchmarks.metrics import learning_curve
from benchmarks.registry import get_algorithm
from benchmarks.tasks import get_task, train_env_seed
from catmouse.core.config import jsonable
from catmouse.core.metrics import RecordEpisodeStatistics

PACKAGES = ("catmouse", "numpy", "scipy", "pymunk", "gymnasium", "pettingzoo", "matplotlib", "tqdm", "torch",
            "torchrl", "ray")
CKPT_DIR = "checkpoints"


class RunError(Exception):
    """Bad input: the runner prints it and exits with status 2, having written nothing."""


class DamagedCheckpointWarning(UserWarning):
    """A checkpoint that cannot be resumed from; the run continues from an earlier one."""


class _Never:
    def is_set(self):
        return False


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
    root = Path(__file__).resolve().parent.parent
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
    return {"git_commit": commit, "git_dirty": dirty, "packages": versions, "python": platform.python_version(),
            "platform": platform.platform(), "command": list(command),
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
    if spec.seed < 0 or spec.seed > 1999:
        raise RunError(f"--seeds: seed {spec.seed} must be in 0..1999 (env seeds are derived from it)")
    identity = normalise({"task": dict(task.describe(), env_config=task.config), "algo": spec.algo,
                          "name": spec.name or spec.algo, "algo_config": cfg, "seed": spec.seed, "steps": steps,
                          "eval_episodes": n_eval})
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
    return Prepared(spec, task, cls, cfg, steps, n_eval, identity, state, ckpt)


# --------------------------------------------------------------------------- episodes.csv
def csv_columns(agents, extras) -> dict:
    """The columns of ``episodes.csv`` in order, each with the format of its values."""
    cols = {"episode": "d", "steps": "d", "length": "d", "duration_s": ".1f"}
    cols.update({f"return_{a}": ".4f" for a in agents})
    cols.update({"end_reason": "s", "bumps": "d", "prohibited": "d", "catches": "d", "engaged_fraction": ".4f"})
    cols.update({x: ".4f" for x in extras})
    return cols


def _digits(fmt: str):
    """Decimals of a float column's format (``".4f"`` -> 4), None for other columns."""
    return int(fmt[1:-1]) if fmt.endswith("f") else None


def csv_row(columns: dict, values: dict) -> dict:
    """A row of `values` for these columns, floats rounded to the decimals the CSV keeps: the row
    in memory is then exactly the row read back from episodes.csv (a resumed run's earlier rows)."""
    return {k: round(values[k], d) if (d := _digits(f)) is not None and values[k] is not None else values[k]
            for k, f in columns.items()}


def format_rows(columns: dict, rows: list) -> str:
    """The CSV text of `rows` (dicts of numbers and strings): the one place rows become text."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow(["" if row[k] is None else format(row[k], f) for k, f in columns.items()])
    return buf.getvalue()


def parse_rows(columns: dict, text: str, where, limit: int) -> list:
    """The first `limit` rows back from the CSV text of :func:`format_rows` (numbers as numbers)."""
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header != list(columns):
        raise RunError(f"{where}: columns {header} are not this run's {list(columns)}")
    kinds = {"d": int, "s": str}
    rows = []
    for line, values in enumerate(reader, start=2):
        if len(rows) == limit:
            break
        try:
            if len(values) != len(columns):
                raise ValueError(f"{len(values)} fields, expected {len(columns)}")
            rows.append({k: (kinds.get(f, float)(v) if v != "" else None) for (k, f), v in zip(columns.items(), values)})
        except ValueError as e:
            raise RunError(f"{where}, line {line}: {e}") from None
    return rows


# --------------------------------------------------------------------------- the session
class Session:
    """What a learner's ``train`` sees: the stepper, the budget, and ``end_episode``.

    ``stepper`` is wrapped in :class:`catmouse.core.metrics.RecordEpisodeStatistics`: the episode's
    figures for ``episodes.csv`` come from it, so a learner keeps no books of its own.
    """

    def __init__(self, run, stepper, env, steps=0, episodes=0):
        self.run = run
        self.stepper = stepper
        self.env = env
        self.total_steps = run.p.steps
        self.steps = steps
        self.episodes = episodes
        self.stop_requested = False
        self._learners = list(run.p.task.learners)
        self._recent = deque(maxlen=100)
        self._next_post = 0.0
        self._recorded = stepper.episodes
        self.batch_env = None
        """The env of a batched learner (:meth:`make_env`)."""
        self._shown = 0
        """Frames of the batch being collected that the progress bar already counts (:meth:`collected`)."""

    @property
    def done(self) -> bool:
        return self.stop_requested or self.steps >= self.total_steps

    def env_seed(self, episode: int) -> int:
        return train_env_seed(self.run.p.spec.seed, episode)

    def end_episode(self, extras=()):
        """Record the episode the stepper just finished (see ``episodes.csv``), with the learner's
        `extras` (one value per ``csv_extras`` name); checkpoint when one is due."""
        stats = self.stepper.episode
        if self.stepper.episodes != self._recorded + 1:
            raise RuntimeError("end_episode() must follow each episode the stepper finished, once")
        self._recorded += 1
        self.steps += stats["length"]
        self._log(stats, extras)
        self._progress(stats)
        if self.run.stop.is_set():
            self.stop_requested = True
        if self.steps >= self.run.next_checkpoint and not self.done:
            self.run.checkpoint(self)

    def _log(self, stats: dict, extras) -> None:
        """One row of ``episodes.csv`` (``steps``: the session's env steps when it was logged)."""
        row = {"episode": self.episodes, "steps": self.steps}
        row.update({k: stats[k] for k in ("length", "duration_s")})
        row.update({f"return_{a}": stats[f"return_{a}"] for a in self.env.possible_agents})
        row.update({k: stats[k] for k in ("end_reason", "bumps", "prohibited", "catches", "engaged_fraction")})
        row.update(zip(self.run.p.learner_cls.csv_extras, extras))
        self.run.rows.append(csv_row(self.run.columns, row))
        self.episodes += 1

    # ---------------------------------------------------------------- batched learners
    def make_env(self, num_envs: int):
        """The task's native TorchRL env (``catmouse.torchrl.make_env``) on `num_envs` worlds,
        seeded by the run's seed, or, on resume, restored from the checkpoint; :meth:`end_batch`
        reads its episodes and checkpoints it."""
        from catmouse.torchrl import make_env
        env = make_env(self.run.p.task, num_envs, seed=self.env_seed(0))
        if self.run.env_state is not None:
            env.restore(self.run.env_state)
        self.batch_env = env
        return env

    def collected(self, frames: int) -> None:
        """While a batched learner collects a batch: `frames` more env steps of it are done. Only
        the progress bar moves (from the first steps, not after the first whole batch); the
        frames are counted by :meth:`end_batch`."""
        if self.run.bar is not None:
            self._shown += int(frames)
            self.run.bar.update(int(frames))

    def end_batch(self, frames: int, extras=()) -> None:
        """After a batched learner's batch of `frames` env steps (all worlds together) and its
        update: log the episodes that ended in it (with the learner's `extras`), count the frames,
        draw progress, and checkpoint the learner and the env when one is due."""
        self.steps += int(frames)
        rows = self.batch_env.pop_episodes()
        for stats in rows:
            self._log(stats, extras)
        if self.run.bar is not None:
            for stats in rows:
                self._remember(stats)
            self.run.bar.update(int(frames) - self._shown)  # the rest of the batch (all of it without collected())
            self._shown = 0
            self._post()
        if self.run.stop.is_set():
            self.stop_requested = True
        if self.steps >= self.run.next_checkpoint and not self.done:
            self.run.checkpoint(self)

    def _progress(self, stats):
        if self.run.bar is None:
            return
        self._remember(stats)
        self.run.bar.update(stats["length"])
        self._post()

    def _remember(self, stats):
        """An episode's duration and learners' returns, for the progress bar's means."""
        self._recent.append((stats["duration_s"], [stats[f"return_{a}"] for a in self._learners]))

    def _post(self):
        """The progress bar's figures: the mean duration and returns of the last 100 episodes."""
        bar = self.run.bar
        now = time.monotonic()
        if now >= self._next_post and self._recent:
            self._next_post = now + 0.5
            n = len(self._recent)
            post = {"dur": f"{sum(d for d, _ in self._recent) / n:.1f}s"}
            for j, a in enumerate(self._learners):
                post[f"R[{a}]"] = f"{sum(r[j] for _, r in self._recent) / n:.0f}"
            bar.set_postfix(post, refresh=False)


# --------------------------------------------------------------------------- the run
class Run:
    """One run, in named stages: :meth:`build`, :meth:`restore`, :meth:`train`, then
    :meth:`save_policy`, :meth:`evaluate`, :meth:`plot` and :meth:`write_results`."""

    def __init__(self, p: Prepared, stop=None):
        self.p = p
        self.dir = p.spec.run_dir
        self.stop = stop or _Never()
        self.rows = []
        self.bar = None
        self.learner = None
        every = p.spec.checkpoint_every or max(1, p.steps // 10)
        self.every = every
        self.next_checkpoint = every
        self.episodes0 = 0
        self.env_state = None  # a batched learner's worlds, from the checkpoint resumed
        self.resumed_from, self.skipped = None, []  # the checkpoint resumed, the damaged ones skipped

    # ---------------------------------------------------------------- files
    def flush_rows(self):
        write_text_atomic(self.dir / "episodes.csv", format_rows(self.columns, self.rows))

    def checkpoint(self, session):
        self.flush_rows()
        state = self.learner.state_dict()
        arrays = {f"state__{k}": v for k, v in state.items() if isinstance(v, np.ndarray)}
        rest = {k: v for k, v in state.items() if not isinstance(v, np.ndarray)}
        env = session.batch_env
        if env is not None:  # a batched learner's worlds, and a fresh Space as a resumed run has
            arrays["env_state"] = np.frombuffer(env.snapshot(), dtype=np.uint8)
            env.refresh()
        meta = {"format": 1, "steps": session.steps, "episodes": session.episodes, "state": rest}
        path = self.dir / CKPT_DIR / f"step_{session.steps:012d}.npz"
        write_npz_atomic(path, meta=np.array(json.dumps(meta)), **arrays)
        for old in sorted((self.dir / CKPT_DIR).glob("step_*.npz"))[:-self.p.spec.keep_checkpoints]:
            old.unlink()
        while self.next_checkpoint <= session.steps:
            self.next_checkpoint += self.every

    def load_checkpoint(self, path: Path):
        """Load the learner's state and the rows up to checkpoint `path`; returns (steps, episodes).

        Raises :class:`_Damaged` when the file is unreadable, truncated or not this run's (the
        learner may then hold part of it: :meth:`resume` builds a fresh one), RunError when
        ``episodes.csv`` holds fewer episodes than the checkpoint."""
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                state = dict(meta["state"])
                state.update({k[len("state__"):]: z[k] for k in z.files if k.startswith("state__")})
                env_state = z["env_state"].tobytes() if "env_state" in z.files else None
            steps, episodes = meta["steps"], meta["episodes"]
            if meta.get("format") != 1:
                raise ValueError(f"format {meta.get('format')!r}, expected 1")
            if not (type(steps) is int and type(episodes) is int and 0 <= episodes <= steps):
                raise ValueError(f"counters steps={steps!r}, episodes={episodes!r} are not a run's")
            if path.name != f"step_{steps:012d}.npz":
                raise ValueError(f"it holds step {steps}, not the step its name says")
            self.learner.load_state_dict(state)
        except Exception as e:  # a damaged file or another run's content: say which and what
            raise _Damaged(f"{path}: {type(e).__name__}: {e}") from None
        self.env_state = env_state
        csv_path, n = self.dir / "episodes.csv", episodes
        rows = parse_rows(self.columns, csv_path.read_text(), csv_path, n) if csv_path.exists() else []
        if len(rows) < n:
            raise RunError(f"--resume: {csv_path} has {len(rows)} episodes, the checkpoint {n}")
        self.rows = rows
        return steps, episodes

    def resume(self):
        """Load the newest checkpoint that reads back (:meth:`load_checkpoint`), skipping damaged
        newer ones with a :class:`DamagedCheckpointWarning`; returns (steps, episodes). RunError,
        naming every file tried, when none does."""
        self.skipped = []
        for path in checkpoints(self.dir):
            try:
                counters = self.load_checkpoint(path)
            except _Damaged as e:
                self.skipped.append(str(e))
                self.env.close()
                self.build()  # a fresh learner: the failed load may have changed part of it
                continue
            self.resumed_from = path
            if self.skipped:
                warnings.warn(f"--resume: skipped {len(self.skipped)} damaged checkpoint(s) ("
                              + "; ".join(self.skipped) + f"); resuming {self.p.spec.label} from {path.name}",
                              DamagedCheckpointWarning, stacklevel=2)
            return counters
        raise RunError(f"--resume: no valid checkpoint in {self.dir / CKPT_DIR}; tried "
                       + "; ".join(self.skipped or ["nothing (no step_*.npz)"])
                       + ". Delete the folder to start the run again.")

    def write_config(self):
        path = self.dir / "config.json"
        if self.p.state == "new":
            doc = {"run": self.p.identity, "task_description": self.p.task.description,
                   "provenance": provenance(self.p.spec.command), "resumed": []}
        else:
            doc = json.loads(path.read_text())
            skipped = {"skipped": self.skipped} if self.skipped else {}
            doc.setdefault("resumed", []).append({"from": self.resumed_from.name, **skipped,
                                                  **{k: v for k, v in provenance(self.p.spec.command).items()
                                                     if k in ("git_commit", "git_dirty", "command", "started")}})
        write_json_atomic(path, doc)

    # ---------------------------------------------------------------- stages
    def execute(self) -> dict:
        p, spec = self.p, self.p.spec
        if p.state == "complete":
            return {"run": spec.label, "dir": str(self.dir), "status": "complete (skipped)"}
        self.build()
        session = self.restore()
        seconds = self.train(session)
        segment = {"start_steps": self.steps0, "end_steps": session.steps, "seconds": round(seconds, 3),
                   "steps_per_s": round((session.steps - self.steps0) / max(seconds, 1e-9), 1)}
        timing = self._timing(segment)
        out = {"run": spec.label, "dir": str(self.dir), "steps": session.steps, "episodes": session.episodes,
               "steps_per_s": segment["steps_per_s"]}
        if session.steps < p.steps:
            write_json_atomic(self.dir / "timing.json", timing)
            return dict(out, status="interrupted")
        self.save_policy()
        t1 = time.perf_counter()
        ev = self.evaluate(session)
        timing["eval_seconds"] = round(time.perf_counter() - t1, 3)
        self.plot(session)
        self.write_results(ev, timing)
        m = ev["metrics"]
        return dict(out, status="done", eval_duration_s=m["duration_s"]["mean"],
                    eval_duration_ci=m["duration_s"]["ci95"])

    def build(self):
        """The learner, the env and the stepper it trains on (recorded), and the run folder."""
        p = self.p
        self.learner = p.learner_cls(p.task, p.config, p.spec.seed)
        self.env = p.task.make_env()
        self.stepper = RecordEpisodeStatistics(p.task.make_stepper(self.env, self.learner.scripted_agents()))
        self.columns = csv_columns(self.env.possible_agents, p.learner_cls.csv_extras)
        self.dir.mkdir(parents=True, exist_ok=True)

    def restore(self) -> Session:
        """A new run's first checkpoint, or the latest one of a run to resume; the config."""
        p = self.p
        self.steps0 = self.episodes0 = 0
        if p.state == "resume":
            self.steps0, self.episodes0 = self.resume()
            self.next_checkpoint = (self.steps0 // self.every + 1) * self.every
        self.write_config()
        session = Session(self, self.stepper, self.env, self.steps0, self.episodes0)
        if p.state == "new":
            self.checkpoint(session)
        return session

    def train(self, session) -> float:
        """The learner's training, with a progress bar; its final checkpoint. Returns seconds."""
        p, spec = self.p, self.p.spec
        if not spec.quiet:
            from tqdm import tqdm
            tty = sys.stderr.isatty()
            per_batch = batch_frames(p.learner_cls, p.config)
            total = p.steps if per_batch is None else -(-p.steps // per_batch) * per_batch  # whole batches
            self.bar = tqdm(total=total, initial=self.steps0, desc=spec.label, unit="step", unit_scale=True,
                            position=spec.position, leave=True, dynamic_ncols=True,
                            mininterval=0.5 if tty else 30.0, smoothing=0.05)
        t0 = time.perf_counter()
        try:
            self.learner.train(session)
        except KeyboardInterrupt:
            self.flush_rows()  # what is done; the latest checkpoint stays the resume point
            raise
        except FloatingPointError as e:  # a NaN or inf in a loss or a parameter: nothing more is written
            last = latest_checkpoint(self.dir)
            raise RunError(f"{spec.label}: training stopped at {session.steps:,} env steps: {e}. The last good "
                           f"checkpoint is kept: {last}") from e
        finally:
            if self.bar is not None:
                self.bar.close()
        seconds = time.perf_counter() - t0
        if session.batch_env is None or session.steps >= p.steps:
            self.checkpoint(session)
        else:  # a batched run resumes from its last regular checkpoint, where a full run refreshed too
            self.flush_rows()
        return seconds

    def save_policy(self):
        self.learner.save(self.dir)

    def evaluate(self, session) -> dict:
        """The saved policy, reloaded from the folder, on held-out seeds; the learning curve."""
        p, spec = self.p, self.p.spec
        policy = p.learner_cls.load_policy(self.dir, p.task)
        ev = evaluate(p.task, policy, spec.seed, p.eval_episodes)
        cols = self.curve_columns()
        ev["learning_curve"] = learning_curve(cols["steps"], {k: cols[k] for k in
                                              ["duration_s"] + [f"return_{a}" for a in self.env.possible_agents]},
                                              p.steps)
        ev.update({"task": spec.task, "algo": spec.algo, "name": spec.name or spec.algo, "seed": spec.seed,
                   "train_steps": session.steps, "train_episodes": session.episodes,
                   "policy": getattr(policy, "kind", None)
                   or ("greedy" if getattr(p.config, "eval_epsilon", 0.0) == 0 else "epsilon-greedy")})
        return ev

    def plot(self, session):
        from benchmarks.plots import curves
        spec = self.p.spec
        cfg = self.env.config
        curves(self.dir / "curves.png", self.curve_columns(), self.p.task.learners,
               f"{spec.task} · {spec.name or spec.algo} · seed {spec.seed} · {session.steps:,} steps",
               cfg.max_cycles * cfg.dt)

    def write_results(self, ev, timing):
        write_json_atomic(self.dir / "timing.json", timing)
        write_json_atomic(self.dir / "eval.json", clean(ev))  # last: it marks a finished run

    def curve_columns(self) -> dict:
        """The numeric columns of the rows as arrays, and the agents."""
        out = {k: np.asarray([r[k] for r in self.rows], dtype=float) for k in self.columns if k != "end_reason"}
        out["agents"] = list(self.env.possible_agents)
        return out

    def _timing(self, segment) -> dict:
        path = self.dir / "timing.json"
        old = json.loads(path.read_text()) if path.exists() else {"segments": []}
        old["segments"] = [s for s in old.get("segments", []) if s["end_steps"] <= segment["start_steps"]] + [segment]
        old["machine"] = {"python": platform.python_version(), "cpu_count": os.cpu_count()}
        return old


def run_one(spec: RunSpec, stop=None, task=None) -> dict:
    """Prepare and execute one run (in this process); `task` as in :func:`prepare`."""
    return Run(prepare(spec, task), stop).execute()
