"""``eval_curve.csv``: the learning curve from periodic evaluation on held-out env seeds.

Every ``eval_every`` env steps of training (default: the checkpoint interval, so ten points a
run) and once at the end, the current policy — saved by the learner to a scratch folder and
reloaded as the final evaluation reloads it — plays ``episodes`` episodes on the env seeds
:func:`curve_env_seeds`, disjoint from every training seed and from the final evaluation's
(``benchmarks.tasks``). By default 10 episodes for a one-world learner and 5 for a batched one,
whose env steps cost a fraction of a single-env evaluation step, and never more than keep the
points' episodes, all run to the time limit, within :data:`CURVE_SHARE` of the budget's env
steps (a budget too small for one episode a point gets no curve unless ``eval_every`` asks): so
the evaluations stay within about a tenth of a run's time. The algorithms of :data:`STATIC`,
whose policy does not learn from env steps, have none unless ``eval_every`` asks. One row per point:

``steps, episodes``
    env steps and training episodes done when the policy was taken;
``wall_s, eval_s``
    training wall seconds so far (over resumed segments, the evaluations left out) and the
    seconds this evaluation took;
``n`` and one column per metric of ``catmouse.core.metrics`` (``duration_s``, ``engagement_s``,
    ..., ``return_<agent>``): the mean over the ``n`` episodes (empty where no episode had a value).

Training does not see it: the policy plays its own env, and the global torch RNG is restored
after each point, so a run's ``episodes.csv`` and final policy are the same bits with and without
it. The file is rewritten atomically at each point; on ``--resume`` the rows after the
checkpoint are dropped and played again (the same policy, the same seeds: the same rows).
The settings are recorded in ``config.json`` (``eval_curve``); a run resumed keeps them, and a
folder made before periodic evaluation existed keeps training without it.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.evaluate import play
from benchmarks.io import write_text_atomic
from benchmarks.metrics import EVAL_METRICS, summarize_episodes

CURVE_FILE = "eval_curve.csv"
CURVE_SEED_BASE = 3_000_000_000
"""Point episode i of run seed s uses env seed CURVE_SEED_BASE + s * 1000 + i: above every training
seed (s * 1_000_000 + k, s < 2000) and the final evaluation's (2_000_000_000 + s * 1000 + i)."""
DEFAULT_EPISODES = 10
"""Episodes a point of a one-world learner (the tabular learners, which train in whole episodes)."""
DEFAULT_EPISODES_BATCHED = 5
"""Episodes a point of a batched learner (PPO and its family, DQN)."""
CURVE_SHARE = 0.1
"""The default episodes a point are capped so that all points' episodes, at the time limit, are
at most this share of the training budget's env steps."""
STATIC = {"scripted": "no training", "bc": "learns from demonstrations, not env steps"}
"""The algorithms whose policy does not learn from env steps (the report draws their level, and
the runner gives them no periodic evaluation unless asked)."""


def curve_env_seeds(seed: int, n: int) -> list:
    """The `n` held-out env seeds of run `seed`'s periodic evaluation."""
    if not 1 <= n <= 1000:
        raise ValueError(f"eval curve episodes={n}: must be in 1..1000")
    return [CURVE_SEED_BASE + seed * 1000 + i for i in range(n)]


def curve_columns(agents) -> list:
    return ["steps", "episodes", "wall_s", "eval_s", "n", *EVAL_METRICS, *(f"return_{a}" for a in agents)]


def read_curve(path) -> dict | None:
    """The columns of an ``eval_curve.csv`` as lists of floats (NaN for empty cells); None when
    there is no such file."""
    path = Path(path)
    if not path.exists():
        return None
    reader = csv.DictReader(io.StringIO(path.read_text()))
    cols = {k: [] for k in reader.fieldnames or []}
    for row in reader:
        for k, v in row.items():
            cols[k].append(float(v) if v != "" else math.nan)
    return cols


@contextlib.contextmanager
def _torch_rng_kept():
    """Restore the global torch RNG afterwards (building a net draws its throwaway initial weights)."""
    if "torch" in sys.modules:
        import torch
        with torch.random.fork_rng(devices=[]):
            yield
    else:
        yield


class EvalCurve:
    """The periodic evaluation of one run (:class:`benchmarks.experiment.run.Run` drives it)."""

    def __init__(self, run, every: int, episodes: int):
        if every < 1:
            raise ValueError(f"eval_every={every}: must be at least 1")
        self.run = run
        self.every = int(every)
        self.seeds = curve_env_seeds(run.p.spec.seed, episodes)
        self.columns = curve_columns(run.agents)
        self.rows = []
        self.next_point = self.every
        self.eval_seconds = 0.0  # this segment's, left out of wall_s
        self.wall0 = 0.0  # training seconds of the earlier segments
        self.t0 = None

    @property
    def path(self) -> Path:
        return self.run.dir / CURVE_FILE

    def settings(self) -> dict:
        return {"every": self.every, "episodes": len(self.seeds),
                "env_seeds": [self.seeds[0], self.seeds[-1]]}

    def resume(self, steps: int, wall0: float) -> None:
        """Keep the rows up to `steps` (the checkpoint resumed), continue after them."""
        old = read_curve(self.path) or {}
        if old and list(old) != self.columns:
            from benchmarks.experiment.spec import RunError
            raise RunError(f"--resume: {self.path} has columns {list(old)}, not this run's {self.columns}")
        n = sum(1 for s in old.get("steps", []) if s <= steps)
        self.rows = [{k: old[k][i] for k in self.columns} for i in range(n)]
        self.next_point = (steps // self.every + 1) * self.every
        self.wall0 = wall0

    def start(self) -> None:
        self.t0 = time.perf_counter()
        self.eval_seconds = 0.0

    def train_seconds(self) -> float:
        return time.perf_counter() - self.t0 - self.eval_seconds

    def due(self, session) -> None:
        """A point when the session's steps passed the next one (while training goes on)."""
        if session.steps >= self.next_point and not session.done:
            self.point(session)

    def finish(self, session) -> None:
        """The point at the end of the budget (unless one was just taken there)."""
        if session.steps >= self.run.p.steps and (not self.rows or self.rows[-1]["steps"] != session.steps):
            self.point(session)

    def point(self, session) -> None:
        """The current policy on the held-out seeds; one row; the file rewritten."""
        t = time.perf_counter()
        p = self.run.p
        with _torch_rng_kept(), tempfile.TemporaryDirectory(prefix="catmouse-curve-") as scratch:
            self.run.learner.save(scratch)
            policy = p.learner_cls.load_policy(scratch, p.task)
            rows = play(p.task, policy, self.seeds)
        means = summarize_episodes(rows, p.task.config.agents)
        spent = time.perf_counter() - t
        row = {"steps": session.steps, "episodes": session.episodes,
               "wall_s": round(self.wall0 + self.train_seconds() - spent, 3), "eval_s": round(spent, 3),
               "n": len(rows)}
        row.update({k: means[k]["mean"] for k in self.columns[5:]})
        self.eval_seconds += spent
        self.rows.append(row)
        while self.next_point <= session.steps:
            self.next_point += self.every
        self.write()

    def write(self) -> None:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow(["" if r[k] is None or (isinstance(r[k], float) and not math.isfinite(r[k])) else
                        (int(r[k]) if k in ("steps", "episodes", "n") else repr(float(r[k])))
                        for k in self.columns])
        write_text_atomic(self.path, buf.getvalue())
