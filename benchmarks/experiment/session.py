"""What a learner's ``train`` sees of its run: :class:`Session`."""

from __future__ import annotations

import time
from collections import deque

from benchmarks.experiment.rows import csv_row
from benchmarks.tasks import train_env_seed


class Session:
    """What a learner's ``train`` sees: the stepper or the batched env, the budget, and one call,
    :meth:`end_steps`, after each episode or batch.

    The session reads a *ledger*: ``pop_episodes()`` (the figures of the episodes finished since
    the last call, for ``episodes.csv``) and ``frames`` (env steps so far), so a learner keeps no
    books of its own. A single-world learner's ledger is its ``stepper``, wrapped in
    :class:`catmouse.core.metrics.RecordEpisodeStatistics`; a batched learner has no stepper and
    no single env (both None): it steps its own worlds (:meth:`make_env`), whose env is the ledger.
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
        self._agents = list(run.agents)
        self._recent = deque(maxlen=100)
        self._next_post = 0.0
        self.batch_env = None
        """The env of a batched learner (:meth:`make_env`)."""
        self._ledger = None
        """What :meth:`end_steps` reads: the stepper or the batched env."""
        self._frames = 0
        """The ledger's ``frames`` at the last :meth:`end_steps` (or when it was attached)."""
        if stepper is not None:
            self._attach(stepper)
        self._shown = 0
        """Frames since the last :meth:`end_steps` that the progress bar already shows (:meth:`collected`)."""

    @property
    def done(self) -> bool:
        return self.stop_requested or self.steps >= self.total_steps

    def env_seed(self, episode: int) -> int:
        return train_env_seed(self.run.p.spec.seed, episode)

    def _attach(self, ledger) -> None:
        self._ledger, self._frames = ledger, ledger.frames

    def make_env(self, num_envs: int):
        """The task's native TorchRL env (``catmouse.torchrl.make_env``) on `num_envs` worlds,
        seeded by the run's seed, or, on resume, restored from the checkpoint; :meth:`end_steps`
        reads its episodes and frames, and the checkpoints save it."""
        from catmouse.torchrl import make_env
        env = make_env(self.run.p.task, num_envs, seed=self.env_seed(0))
        if self.run.env_state is not None:
            env.restore(self.run.env_state)
        self.batch_env = env
        self._attach(env)
        return env

    def collected(self, frames: int) -> None:
        """While a batched learner collects a batch: `frames` more env steps of it are done. Only
        the progress bar moves (from the first steps, not after the first whole batch); the
        frames are counted by :meth:`end_steps`."""
        if self.run.bar is not None:
            self._shown += int(frames)
            self.run.bar.update(int(frames))

    def end_steps(self, extras=()) -> None:
        """After each episode of the stepper, or each batch of a batched learner and its update:
        log the episodes that ended since the last call (``episodes.csv``, with the learner's
        `extras`, one value per ``csv_extras`` name), count the env steps since then, draw
        progress, and checkpoint the learner (and a batched learner's env) when one is due."""
        if self._ledger is None:
            raise RuntimeError("end_steps() before any steps: a batched learner calls make_env() first")
        frames = self._ledger.frames - self._frames
        self._frames += frames
        self.steps += frames
        rows = self._ledger.pop_episodes()
        for stats in rows:
            self._log(stats, extras)
        if self.run.bar is not None:
            for stats in rows:
                self._remember(stats)
            self.run.bar.update(frames - self._shown)  # what collected() did not show
            self._shown = 0
            self._post()
        self._after_steps()

    def _log(self, stats: dict, extras) -> None:
        """One row of ``episodes.csv`` (``steps``: the session's env steps when it was logged)."""
        row = {"episode": self.episodes, "steps": self.steps}
        row.update({k: stats[k] for k in ("length", "duration_s")})
        row.update({f"return_{a}": stats[f"return_{a}"] for a in self._agents})
        row.update({k: stats[k] for k in ("end_reason", "bumps", "prohibited",
                                          "catches", "engaged_fraction")})
        row.update(zip(self.run.p.learner_cls.csv_extras, extras))
        self.run.rows.append(csv_row(self.run.columns, row))
        self.episodes += 1

    def _after_steps(self) -> None:
        """After :meth:`end_steps`: a stop asked for, the learning curve's point when one is
        due (before the checkpoint: a checkpoint's steps have their point), the checkpoint."""
        if self.run.stop.is_set():
            self.stop_requested = True
        if self.run.curve is not None:
            self.run.curve.due(self)
        if self.steps >= self.run.next_checkpoint and not self.done:
            self.run.checkpoint(self)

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

