"""A native TorchRL env over the batched simulator: ``catmouse.torchrl.make_env(task, num_envs)``.

``make_env(task, num_envs, seed=0, device="cpu")`` returns a :class:`CatMouseTorchEnv`, a TorchRL
``EnvBase`` with ``batch_size=[num_envs]`` that plays ``num_envs`` worlds of a task
(:mod:`catmouse.tasks`) at once on :class:`catmouse.envs.batched.BatchEnv`. The task's scripted agents
(its cat, for the toy tasks) act inside the env; the learning agents are grouped by name, as
TorchRL's ``PettingZooWrapper`` groups them (``cat_0`` in group ``cat``, ``mouse_0`` in group
``mouse``), so a training script written for one runs on the other. Keys, for each learning
group ``g`` (``n_g`` agents, 1 here):

| key | shape | dtype |
|---|---|---|
| ``(g, "observation")`` | ``[N, n_g, d_g]`` in [-1, 1] | float32 |
| ``(g, "action")``, discrete | ``[N, n_g]``, ``Categorical(9)`` | int64 |
| ``(g, "action")``, continuous | ``[N, n_g, 2]`` in [-1, 1] | float32 |
| ``(g, "reward")`` | ``[N, n_g, 1]`` | float32 |
| ``(g, "done")``, ``(g, "terminated")``, ``(g, "truncated")`` | ``[N, n_g, 1]`` | bool |
| ``"done"``, ``"terminated"``, ``"truncated"`` | ``[N, 1]`` | bool |
| ``"state"`` (with ``state=True``, the default for tasks where several agents learn) | ``[N, s]`` | float32 |

Episodes end for all agents of a world together; TorchRL's ``_reset`` mask (``step_and_maybe_reset``,
collectors, ``rollout``) starts new ones in the ended worlds. :meth:`CatMouseTorchEnv.pop_episodes`
gives the figures of the episodes that ended since the last call
(``catmouse.envs.batched.BatchEnv.pop_episodes``). Seeding: ``set_seed(s)`` (or ``seed=``) rebuilds the batch
at the next reset from that seed; the run of a seed is deterministic (see ``catmouse.envs.batched`` for how it
relates to the single env). :meth:`CatMouseTorchEnv.snapshot` and :meth:`~CatMouseTorchEnv.restore` save and
restore the worlds mid-episode (the runner's checkpoints).

Both cores: ``make_env(task, num_envs, seed=s, workers=W)`` with ``W > 1`` returns a
:class:`CatMouseParallelEnv`: TorchRL's own ``ParallelEnv`` of ``W`` :class:`CatMouseTorchEnv`
halves (``num_envs / W`` worlds each, one process each, the data over shared memory), seen
through TorchRL's ``BatchSizeTransform`` as one env of ``batch_size=[num_envs]`` with the keys,
specs and reset masks above: world ``k * num_envs / W + j`` is world ``j`` of worker ``k``. The
worlds of worker ``k`` are seeded with :func:`worker_seeds` ``(s, W)[k]``, the first 64-bit word
of ``numpy.random.SeedSequence(s).spawn(W)[k]`` (``set_seed(s)`` seeds them the same way), so
the same seed and ``W`` give the same run every time; a run with ``W`` workers is not the run
with one (each half draws its own rooms and starts). :meth:`~CatMouseParallelEnv.pop_episodes`,
``frames``, :meth:`~CatMouseParallelEnv.snapshot`, :meth:`~CatMouseParallelEnv.restore` and
:meth:`~CatMouseParallelEnv.refresh` work across the workers (a snapshot restores only into an
env of the same ``workers`` and ``num_envs``). ``workers=1`` (the default) is
:class:`CatMouseTorchEnv` itself, as before the option existed. Close the env (``env.close()``)
to end its processes.
"""

from __future__ import annotations

import functools
import multiprocessing
import pickle

import numpy as np
try:
    import torch
    from tensordict import TensorDict
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase, ParallelEnv, TransformedEnv
    from torchrl.envs.transforms import BatchSizeTransform
except ModuleNotFoundError as _e:  # without the 'rl' extra
    from catmouse.core.extras import missing_rl
    raise missing_rl(__name__, _e) from _e

from catmouse.envs.batched import BatchEnv
from catmouse.core.rules import N_ACTIONS
from catmouse.core.validate import check_int
from catmouse.tasks import Task, get_task

__all__ = ["CatMouseTorchEnv", "CatMouseParallelEnv", "make_env", "group_of", "worker_seeds"]

SNAPSHOT_FORMAT = "catmouse.parallel.1"
"""The tag of a :meth:`CatMouseParallelEnv.snapshot` (one :meth:`CatMouseTorchEnv.snapshot` a worker)."""


def group_of(agent: str) -> str:
    """The TorchRL group of an agent: its name up to the ``_`` (``cat_0`` -> ``cat``)."""
    return agent.split("_")[0]


class CatMouseTorchEnv(EnvBase):
    """The task's learning agents on ``num_envs`` batched worlds (see the module docstring)."""

    batch_locked = True

    def __init__(self, task: Task | str, num_envs: int, seed: int = 0, device="cpu",
                 state: bool | None = None, **batch_kwargs):
        task = get_task(task) if isinstance(task, str) else task
        if not isinstance(task, Task):
            raise ValueError(f"task={task!r}: must be a task name or a catmouse.tasks.Task")
        self.task = task
        self.batch = BatchEnv(num_envs, seed=seed, scripted=dict(task.scripted), **task.env, **batch_kwargs)
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        b = self.batch
        self.learners = [a for a in b.agents if a in task.learners]
        self.groups = {}
        for a in self.learners:
            self.groups.setdefault(group_of(a), []).append(a)
        self.with_state = len(self.learners) > 1 if state is None else bool(state)
        self._seed = seed
        self._built = False
        self._restored = False
        N = num_envs
        obs, act, rew, done = {}, {}, {}, {}
        for g, agents in self.groups.items():
            k = len(agents)
            d = b.obs_sizes[agents[0]]
            obs[g] = Composite(observation=Bounded(-1.0, 1.0, (N, k, d), dtype=torch.float32, device=device),
                               shape=(N, k))
            if b.params.discrete:
                a_spec = Categorical(N_ACTIONS, shape=(N, k), dtype=torch.int64, device=device)
            else:
                a_spec = Bounded(-1.0, 1.0, (N, k, 2), dtype=torch.float32, device=device)
            act[g] = Composite(action=a_spec, shape=(N, k))
            rew[g] = Composite(reward=Unbounded((N, k, 1), dtype=torch.float32, device=device), shape=(N, k))
            done[g] = Composite(**{key: Categorical(2, (N, k, 1), dtype=torch.bool, device=device)
                                   for key in ("done", "terminated", "truncated")}, shape=(N, k))
        if self.with_state:
            obs["state"] = Bounded(-1.0, 1.0, (N, b.state_size), dtype=torch.float32, device=device)
        self.observation_spec = Composite(obs, shape=(N,))
        self.action_spec = Composite(act, shape=(N,))
        self.reward_spec = Composite(rew, shape=(N,))
        self.done_spec = Composite(done, **{key: Categorical(2, (N, 1), dtype=torch.bool, device=device)
                                            for key in ("done", "terminated", "truncated")}, shape=(N,))

    # ------------------------------------------------------------------ TorchRL hooks
    def _set_seed(self, seed):
        self._seed = seed
        self._built = False  # the next reset rebuilds the batch from this seed
        self._restored = False  # (also after a restore)
        return seed

    def _observation(self, obs) -> dict:
        out = {g: {"observation": torch.from_numpy(np.stack([obs[a] for a in agents], axis=1))}
               for g, agents in self.groups.items()}
        if self.with_state:
            out["state"] = torch.from_numpy(self.batch.state())
        return out

    def _add_flags(self, out: dict, terminated, truncated) -> dict:
        """`out` with the done flags, at the root and in every group."""
        term = torch.from_numpy(terminated)[:, None]
        trunc = torch.from_numpy(truncated)[:, None]
        flags = {"done": term | trunc, "terminated": term, "truncated": trunc}
        out.update(flags)
        for g, agents in self.groups.items():
            out[g].update({key: v[:, None].expand(-1, len(agents), 1).clone() for key, v in flags.items()})
        return out

    def _reset(self, tensordict=None, **kwargs):
        N = self.batch.num_envs
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(N).cpu().numpy()
        elif tensordict is not None:
            for g in self.groups:
                if (g, "_reset") in tensordict.keys(True):
                    mask = tensordict[g, "_reset"].reshape(N, -1).any(-1).cpu().numpy()
        if self._restored and mask is None:
            obs = self.batch.observations()
            self._restored = False
        elif not self._built or mask is None:
            obs = self.batch.reset(seed=self._seed if not self._built else None)
            self._built = True
        else:
            obs = self.batch.reset_worlds(mask)
        zeros = np.zeros(N, dtype=bool)
        return self._tensordict(self._add_flags(self._observation(obs), zeros, zeros))

    def _step(self, tensordict):
        actions = {}
        for g, agents in self.groups.items():
            a = tensordict[g, "action"].detach().cpu().numpy()
            for j, agent in enumerate(agents):
                actions[agent] = a[:, j]
        obs, rewards, terminated, truncated, _ = self.batch.step(actions)
        out = self._add_flags(self._observation(obs), terminated, truncated)
        for g, agents in self.groups.items():
            r = np.stack([rewards[a] for a in agents], axis=1).astype(np.float32)
            out[g]["reward"] = torch.from_numpy(r)[..., None]
        return self._tensordict(out)

    def _tensordict(self, out: dict) -> TensorDict:
        """A TensorDict of `out`, each group's entries with batch size [N, n_g]."""
        N = self.batch.num_envs
        for g, agents in self.groups.items():
            out[g] = TensorDict(out[g], batch_size=(N, len(agents)), device=self.device)
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    # ------------------------------------------------------------------ the runner's view
    def snapshot(self) -> bytes:
        """The worlds' state (``catmouse.envs.batched.BatchEnv.snapshot``), for checkpoints."""
        return self.batch.snapshot()

    def restore(self, blob: bytes) -> None:
        """Continue from a :meth:`snapshot`; the next ``reset()`` returns the restored worlds'
        observations instead of starting new episodes."""
        snap = _parallel_snapshot(blob)
        if snap is not None:
            raise ValueError(f"restore: a snapshot of workers={snap['workers']} (CatMouseParallelEnv); this "
                             f"env has workers=1: restore it into make_env(..., workers={snap['workers']})")
        self.batch.restore(blob)
        self._built = True
        self._restored = True

    def refresh(self) -> None:
        """A fresh Space under the same worlds (``catmouse.envs.batched.BatchEnv.refresh``)."""
        self.batch.refresh()

    def pop_episodes(self) -> list:
        """The figures of the episodes that ended since the last call (one dict each)."""
        return self.batch.pop_episodes()

    @property
    def frames(self) -> int:
        """Env steps so far, all worlds together (``catmouse.envs.batched.BatchEnv.frames``)."""
        return self.batch.frames


def worker_seeds(seed: int | None, workers: int) -> list:
    """The seed of each worker's worlds: the first 64-bit word of
    ``numpy.random.SeedSequence(seed).spawn(workers)[k]`` for worker ``k`` (fresh entropy for
    ``seed=None``)."""
    return [int(seq.generate_state(1, np.uint64)[0]) for seq in np.random.SeedSequence(seed).spawn(workers)]


def _parallel_snapshot(blob) -> dict | None:
    """A :meth:`CatMouseParallelEnv.snapshot` unpacked (``workers``, ``num_envs``, ``parts``), None
    for any other bytes."""
    try:
        s = pickle.loads(blob)
    except Exception:
        return None
    return s if isinstance(s, dict) and s.get("format") == SNAPSHOT_FORMAT else None


def _flatten_workers(data):
    """``[workers, n, ...]`` -> ``[workers * n, ...]`` (data or specs)."""
    return data.flatten(0, 1)


class _FlattenWorkers(BatchSizeTransform):
    """TorchRL's ``BatchSizeTransform`` that shows ``[workers, n]`` as ``[workers * n]``, and
    reshapes the input of a reset (the ``_reset`` mask of ended worlds) back, as it does a step's."""

    enable_inv_on_reset = True

    def __init__(self):
        super().__init__(reshape_fn=_flatten_workers)


class CatMouseParallelEnv(TransformedEnv):
    """The worlds of :class:`CatMouseTorchEnv` stepped in `workers` processes by TorchRL's
    ``ParallelEnv`` (see the module docstring): the same keys and specs, ``batch_size=[num_envs]``.

    `parallel_kwargs` go to ``ParallelEnv`` (by default ``mp_start_method="fork"`` where the
    platform has it, ``daemon=True``, and ``num_threads`` left as torch has it in this process).
    """

    def __init__(self, task: Task | str, num_envs: int, seed: int | None = 0, workers: int = 2, device="cpu",
                 state: bool | None = None, parallel_kwargs: dict | None = None, **batch_kwargs):
        check_int(None, "num_envs", num_envs, lo=1)
        check_int(None, "workers", workers, lo=2)
        if num_envs % workers:
            raise ValueError(f"workers={workers!r}: must divide num_envs={num_envs} (each worker steps "
                             "num_envs / workers worlds)")
        task = get_task(task) if isinstance(task, str) else task
        if not isinstance(task, Task):
            raise ValueError(f"task={task!r}: must be a task name or a catmouse.tasks.Task")
        # a half made here only to read its agents (it builds no worlds), and to check the options
        half_here = CatMouseTorchEnv(task, num_envs // workers, seed=None, device=device, state=state,
                                     **batch_kwargs)
        # plain attributes of this env, set before TransformedEnv (which sends unknown names to
        # the ParallelEnv, which sends them on to the workers) is initialised
        self.__dict__.update(task=task, workers=workers, num_envs=num_envs,
                             worlds_per_worker=num_envs // workers, learners=half_here.learners,
                             groups=half_here.groups, with_state=half_here.with_state)
        options = {"daemon": True, "num_threads": torch.get_num_threads()}
        if "fork" in multiprocessing.get_all_start_methods():
            options["mp_start_method"] = "fork"
        options.update(parallel_kwargs or {})
        half = functools.partial(CatMouseTorchEnv, task, num_envs // workers, device=device, state=state,
                                 **batch_kwargs)
        seeds = [{"seed": s} for s in worker_seeds(seed, workers)]
        base = ParallelEnv(workers, half, create_env_kwargs=seeds, **options)
        super().__init__(base, _FlattenWorkers())

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Ends the workers' processes (TorchRL's ``close``), and leaves torch's thread count in this
        process as it was (``ParallelEnv.close`` raises it by the number of workers)."""
        threads = torch.get_num_threads()
        try:
            super().close(raise_if_closed=raise_if_closed)
        finally:
            torch.set_num_threads(threads)

    def _started(self) -> ParallelEnv:
        """The ``ParallelEnv``, its workers started (they start at the first reset, or here)."""
        if self.base_env.is_closed:
            self.base_env.start()
        return self.base_env

    def set_seed(self, seed: int | None = None, static_seed: bool = False) -> int | None:
        """Worker ``k``'s worlds from :func:`worker_seeds` ``(seed, workers)[k]``, rebuilt at the next
        reset; returns `seed`."""
        for k, s in enumerate(worker_seeds(seed, self.workers)):
            self._started()[k].set_seed(s, static_seed=True)
        return seed

    def pop_episodes(self) -> list:
        """The figures of the episodes that ended since the last call, worker after worker, each
        ``world`` numbered in this env's batch (``k * num_envs / workers + j``)."""
        rows = []
        for k, part in enumerate(self._started().pop_episodes()):
            rows += [{**row, "world": k * self.worlds_per_worker + row["world"]} for row in part]
        return rows

    @property
    def frames(self) -> int:
        """Env steps so far, all worlds of all workers together."""
        return sum(self._started().frames)

    def snapshot(self) -> bytes:
        """The worlds of every worker (:meth:`CatMouseTorchEnv.snapshot`), as bytes."""
        return pickle.dumps({"format": SNAPSHOT_FORMAT, "workers": self.workers,
                             "num_envs": self.num_envs, "parts": self._started().snapshot()},
                            protocol=pickle.HIGHEST_PROTOCOL)

    def restore(self, blob: bytes) -> None:
        """Continue from a :meth:`snapshot` of an env with the same `workers` and `num_envs`; the
        next ``reset()`` returns the restored worlds' observations."""
        snap = _parallel_snapshot(blob)
        if snap is None:
            raise ValueError(f"restore: not a snapshot of a CatMouseParallelEnv (one of workers=1, or other "
                             f"bytes); this env has workers={self.workers}")
        if snap["workers"] != self.workers or snap["num_envs"] != self.num_envs:
            raise ValueError(f"restore: a snapshot of workers={snap['workers']}, "
                             f"num_envs={snap['num_envs']}; this env has workers={self.workers}, "
                             f"num_envs={self.num_envs}")
        env = self._started()
        for k, part in enumerate(snap["parts"]):
            env[k].restore(part)

    def refresh(self) -> None:
        """A fresh Space under the same worlds in every worker (:meth:`CatMouseTorchEnv.refresh`)."""
        self._started().refresh()


def make_env(task: Task | str, num_envs: int, seed: int | None = 0, device="cpu", workers: int = 1,
             **kwargs) -> CatMouseTorchEnv | CatMouseParallelEnv:
    """A native TorchRL env of `task` on `num_envs` batched worlds, stepped in `workers` processes
    (see the module docstring)."""
    check_int(None, "workers", workers, lo=1)
    if workers == 1:
        return CatMouseTorchEnv(task, num_envs, seed=seed, device=device, **kwargs)
    return CatMouseParallelEnv(task, num_envs, seed=seed, workers=workers, device=device, **kwargs)
