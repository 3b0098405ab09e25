"""One run in named stages, from an empty folder to its evaluation: :class:`Run`, :func:`run_one`.
The folder it writes: :mod:`benchmarks.experiment`."""

from __future__ import annotations

import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from benchmarks.evaluate import clean, evaluate
from benchmarks.experiment.curve import (CURVE_SHARE, DEFAULT_EPISODES, DEFAULT_EPISODES_BATCHED, STATIC,
                                         EvalCurve)
from benchmarks.experiment.rows import csv_columns, format_rows, parse_rows
from benchmarks.experiment.session import Session
from benchmarks.experiment.spec import (CKPT_DIR, DamagedCheckpointWarning, Prepared, RunError, RunSpec,
                                        _Damaged, batch_frames, checkpoints, latest_checkpoint,
                                        prepare, provenance)
from benchmarks.io import write_json_atomic, write_npz_atomic, write_text_atomic
from benchmarks.machine import peak_rss_mib
from benchmarks.metrics import learning_curve
from catmouse.core.metrics import RecordEpisodeStatistics


class _Never:
    def is_set(self):
        return False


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
        self.curve = None  # the periodic evaluation (eval_curve.csv), when the run has one
        self.train_t0 = None  # perf_counter at the start of this segment's training
        self.resumed_segment = None  # the training time recorded in the checkpoint resumed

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
        meta = {"format": 1, "steps": session.steps, "episodes": session.episodes, "state": rest,
                # this segment's training time so far: a run killed after this checkpoint resumes with it
                "segment": None if self.train_t0 is None else self._segment(session.steps)}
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
        self.resumed_segment = meta.get("segment")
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
                if self.env is not None:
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
                   "provenance": provenance(self.p.spec.command), "resumed": [],
                   "eval_curve": self.curve.settings() if self.curve is not None else None}
        else:
            doc = json.loads(path.read_text())
            skipped = {"skipped": self.skipped} if self.skipped else {}
            doc.setdefault("resumed", []).append({"from": self.resumed_from.name, **skipped,
                                                  **{k: v for k, v in provenance(self.p.spec.command).items()
                                                     if k in ("git_commit", "git_dirty",
                                                              "command", "started")}})
        write_json_atomic(path, doc)

    # ---------------------------------------------------------------- stages
    def execute(self) -> dict:
        p, spec = self.p, self.p.spec
        if p.state == "complete":
            return {"run": spec.label, "dir": str(self.dir), "status": "complete (skipped)"}
        self.build()
        session = self.restore()
        seconds = self.train(session)
        segment = self._segment(session.steps, seconds)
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
        self.config = p.task.config
        self.agents = list(self.config.agents)
        if getattr(p.learner_cls, "batched", False):  # it steps its own worlds (Session.make_env)
            self.env = self.stepper = None
        else:
            self.env = p.task.make_env()
            stepper = p.task.make_stepper(self.env, self.learner.scripted_agents())
            self.stepper = RecordEpisodeStatistics(stepper)
        self.columns = csv_columns(self.agents, p.learner_cls.csv_extras)
        self.dir.mkdir(parents=True, exist_ok=True)

    def restore(self) -> Session:
        """A new run's first checkpoint, or the latest one of a run to resume; the config."""
        p = self.p
        self.steps0 = self.episodes0 = 0
        if p.state == "resume":
            self.steps0, self.episodes0 = self.resume()
            self.next_checkpoint = (self.steps0 // self.every + 1) * self.every
            if self.resumed_segment:  # the time up to the checkpoint, even if the run was killed after it
                write_json_atomic(self.dir / "timing.json", self._timing(self.resumed_segment))
        self.curve = self.make_curve()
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
        if self.curve is not None:
            self.curve.start()
        self.train_t0 = time.perf_counter()
        try:
            self.learner.train(session)
        except KeyboardInterrupt:
            self.flush_rows()  # what is done; the latest checkpoint stays the resume point
            raise
        except FloatingPointError as e:  # a NaN or inf in a loss or a parameter: nothing more is written
            last = latest_checkpoint(self.dir)
            raise RunError(f"{spec.label}: training stopped at {session.steps:,} env steps: {e}. "
                           f"The last good checkpoint is kept: {last}") from e
        finally:
            if self.bar is not None:
                self.bar.close()
        seconds = self._train_seconds()
        if self.curve is not None:
            self.curve.finish(session)
        if session.batch_env is None or session.steps >= p.steps:
            self.checkpoint(session)
        else:  # a batched run resumes from its last regular checkpoint, where a full run refreshed too
            self.flush_rows()
        return seconds

    def _train_seconds(self) -> float:
        """This segment's training seconds so far, its periodic evaluations left out."""
        seconds = time.perf_counter() - self.train_t0
        return seconds - self.curve.eval_seconds if self.curve is not None else seconds

    def _segment(self, steps: int, seconds: float | None = None) -> dict:
        """This segment's entry of ``timing.json``, up to `steps` (`seconds`: its training seconds,
        by default those so far)."""
        seconds = self._train_seconds() if seconds is None else seconds
        segment = {"start_steps": self.steps0, "end_steps": steps, "seconds": round(seconds, 3),
                   "steps_per_s": round((steps - self.steps0) / max(seconds, 1e-9), 1),
                   "peak_rss_mib": peak_rss_mib()}
        if self.curve is not None:
            segment["eval_curve_seconds"] = round(self.curve.eval_seconds, 3)
        return segment

    def make_curve(self) -> EvalCurve | None:
        """The periodic evaluation: a new run's from the spec (``eval_every`` None: the checkpoint
        interval, none for the algorithms of ``STATIC``; 0: none; ``curve_episodes`` None: the
        default episodes a point, at most what keeps every point's episodes, run to the time limit,
        within ``CURVE_SHARE`` of the budget's env steps, and no curve by default where that is
        none), a resumed run's as its ``config.json`` recorded it (none for a folder
        made before it existed), its rows up to the checkpoint kept."""
        p, spec = self.p, self.p.spec
        if p.state == "new":
            if spec.eval_every is None:
                every = 0 if spec.algo in STATIC else self.every
            else:
                every = spec.eval_every
            if not every:
                return None
            episodes = spec.curve_episodes
            if episodes is None:  # the default, within a tenth of the budget even if every episode runs full
                batched = batch_frames(p.learner_cls, p.config) is not None
                points = -(-p.steps // every)
                cap = int(CURVE_SHARE * p.steps // (points * p.task.config.max_cycles))
                episodes = min(DEFAULT_EPISODES_BATCHED if batched else DEFAULT_EPISODES, cap)
                if episodes < 1:
                    if spec.eval_every is None:
                        return None  # a budget too small for a curve
                    episodes = 1
            return EvalCurve(self, every, episodes)
        settings = json.loads((self.dir / "config.json").read_text()).get("eval_curve")
        if not settings:
            return None
        curve = EvalCurve(self, settings["every"], settings["episodes"])
        timing = self.dir / "timing.json"
        segments = json.loads(timing.read_text()).get("segments", []) if timing.exists() else []
        curve.resume(self.steps0, sum(s["seconds"] for s in segments if s["end_steps"] <= self.steps0))
        return curve

    def save_policy(self):
        self.learner.save(self.dir)

    def evaluate(self, session) -> dict:
        """The saved policy, reloaded from the folder, on held-out seeds; the learning curve."""
        p, spec = self.p, self.p.spec
        policy = p.learner_cls.load_policy(self.dir, p.task)
        ev = evaluate(p.task, policy, spec.seed, p.eval_episodes)
        cols = self.curve_columns()
        ev["learning_curve"] = learning_curve(cols["steps"],
                                              {k: cols[k] for k in ["duration_s"]
                                               + [f"return_{a}" for a in self.agents]},
                                              p.steps)
        ev.update({"task": spec.task, "algo": spec.algo, "name": spec.name or spec.algo, "seed": spec.seed,
                   "train_steps": session.steps, "train_episodes": session.episodes,
                   "policy": getattr(policy, "kind", None)
                   or ("greedy" if getattr(p.config, "eval_epsilon", 0.0) == 0 else "epsilon-greedy")})
        return ev

    def plot(self, session):
        from benchmarks.plots import curves
        spec = self.p.spec
        cfg = self.config
        curves(self.dir / "curves.png", self.curve_columns(), self.p.task.learners,
               f"{spec.task} · {spec.name or spec.algo} · seed {spec.seed} · {session.steps:,} steps",
               cfg.max_cycles * cfg.dt)

    def write_results(self, ev, timing):
        write_json_atomic(self.dir / "timing.json", timing)
        write_json_atomic(self.dir / "eval.json", clean(ev))  # last: it marks a finished run

    def curve_columns(self) -> dict:
        """The numeric columns of the rows as arrays, and the agents."""
        out = {k: np.asarray([r[k] for r in self.rows], dtype=float) for k in self.columns
               if k != "end_reason"}
        out["agents"] = list(self.agents)
        return out

    def _timing(self, segment) -> dict:
        path = self.dir / "timing.json"
        old = json.loads(path.read_text()) if path.exists() else {"segments": []}
        old["segments"] = [s for s in old.get("segments", [])
                           if s["end_steps"] <= segment["start_steps"]] + [segment]
        old["machine"] = {"python": platform.python_version(), "cpu_count": os.cpu_count()}
        return old


def run_one(spec: RunSpec, stop=None, task=None) -> dict:
    """Prepare and execute one run (in this process); `task` as in :func:`prepare`."""
    return Run(prepare(spec, task), stop).execute()
