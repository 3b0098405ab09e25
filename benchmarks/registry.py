"""The algorithm registry: ``--algo NAME`` -> a learner class, imported only when used.

Adding an algorithm (a TorchRL PPO, say) is one entry in :data:`ALGORITHMS` and a module under
``agents/`` that defines a class following the protocol below; the runner's core does not change.

The learner protocol
--------------------
``Learner(task, config, seed)`` with

* ``Config`` (class attribute): a dataclass, one documented field per argument (the string
  under the field is its ``--algo NAME --help`` line: :func:`arguments`), with ``validate()``
  raising ``ValueError`` that names the field and the value. ``--set k=v`` on the command line
  overrides a field.
* ``check_task(task)`` (classmethod): raise ``ValueError`` when the algorithm cannot run `task`.
* ``check_run(task, config)`` (optional classmethod): raise ``ValueError`` when a new run of this
  config cannot start for a reason its ``validate()`` cannot see (cloning's demonstrations must
  replay on the task): called before the run folder is made, so bad input ends as the runner's
  ``error:`` line, exit 2.
* ``default_steps(task)`` (classmethod): the training budget when ``--steps`` is not given.
* ``scripted_agents()``: agent -> (behaviour, params) that the learner adds to the task's scripted
  agents (``scripted`` uses it for its toy; ``{}`` for learners).
* ``train(session)``: step the env until ``session.done`` and call ``session.end_steps(extras)``
  after each episode (or each batch: below), with the values of ``csv_extras``: the one call into
  the runner (a single env's checkpoints fall between episodes, where a resumed run starts). The
  session reads the env's ledger (``pop_episodes()``, the figures of the episodes that ended since
  the last call, and ``frames``, the env steps so far: the recorder around the stepper,
  :class:`catmouse.core.metrics.RecordEpisodeStatistics`, or the batched env), logs a row of
  ``episodes.csv`` for each episode that ended, counts the env steps, draws the progress bar,
  writes checkpoints and tells when to stop. ``session.stepper`` is what to step,
  ``session.env_seed(k)`` the seed of episode k, ``session.episodes`` the episodes logged and
  ``session.steps`` the env steps counted so far. A learner imports nothing from ``benchmarks``:
  the session is all it sees of the runner.
* ``state_dict() -> dict`` / ``load_state_dict(d)``: everything needed to continue exactly
  (arrays as numpy, the rest JSON-able), for checkpoints and ``--resume``.
* ``save(run_dir)``: the final policy artefacts; ``load_policy(run_dir, task)`` (classmethod):
  an evaluation policy rebuilt from those files, with ``reset(seed)`` and ``act(obs) -> actions``
  for the task's learners.
* ``csv_extras``: names of extra per-episode columns the learner passes to ``end_steps``.
* ``run_name(config)`` (optional, static): the run folder's name when ``--name`` is not given
  (default: the algorithm's name; ``scripted`` gives ``scripted_<toy>``).

Batched learners (``batched = True``: the deep-RL baselines) train on many worlds at once
instead of the stepper, in batches of ``Config.frames_per_batch`` env steps (a property: the
budget is rounded up to whole batches). ``env = session.make_env(num_envs)`` gives the task's
native TorchRL env (:mod:`catmouse.torchrl`), seeded by the run's seed, or on ``--resume``
restored from the checkpoint mid-episode (its ``reset()`` then returns the restored
observations). While it collects a batch the learner may call ``session.collected(frames)``
after each step of its worlds (``frames``: ``num_envs``): the progress bar moves, nothing else
does. After each batch and its update it calls ``session.end_steps(extras)`` (``extras`` as
above, the batch's values), as a single-world learner does after each episode: the session
logs the episodes that ended in the batch, counts its frames (all worlds together) and, when a
checkpoint is due, saves the learner's ``state_dict`` and the env's worlds (``env.snapshot()``),
then gives the env a fresh Space (``env.refresh()``), which is what a resumed run starts from:
so a resumed run equals an uninterrupted one. The final evaluation is the same as for every
learner: ``load_policy`` on the single pymunk env, on held-out seeds.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import io
import json
import textwrap
import tokenize
from dataclasses import dataclass


@dataclass(frozen=True)
class AlgoEntry:
    name: str
    module: str
    cls: str
    summary: str

    def load(self):
        return getattr(importlib.import_module(self.module), self.cls)


ALGORITHMS = {e.name: e for e in (
    AlgoEntry("qlearning", "agents.qlearning", "QLearning",
              "tabular Q-learning, Game of Cat and Mouse §3.3, epsilon-greedy with a decay, every "
              "learner independent"),
    AlgoEntry("mc_control", "agents.mc_control", "MCControl",
              "every-visit Monte Carlo control, epsilon-soft (0.1), gamma 0.99: the authors' code (main.py)"),
    AlgoEntry("ppo", "agents.ppo", "PPO",
              "PPO (clip, GAE) with PlayMeow's network on the batched env: the toy against the "
              "task's scripted cat"),
    AlgoEntry("ippo", "agents.ppo", "IPPO",
              "independent PPO: cat and toy each learn with their own actor and critic (cat_and_mouse-v0)"),
    AlgoEntry("mappo", "agents.ppo", "MAPPO",
              "PPO with centralised critics on the global state: cat and toy both learn (cat_and_mouse-v0)"),
    AlgoEntry("dqn", "agents.dqn", "DQN",
              "DQN (replay, target network) on the discrete tasks: the paper's neural net on top "
              "of Q-learning"),
    AlgoEntry("ppo_memory", "agents.ppo_memory", "PPOMemory",
              "PPO whose networks read the last 5 observations, 1 s apart: the memory-based baseline"),
    AlgoEntry("bc", "agents.bc", "BC",
              "behavioural cloning of the toy from demonstrations (--set demos=DIR), PlayMeow's phase 1"),
    AlgoEntry("bc_ppo", "agents.bc_ppo", "BCPPO",
              "behavioural cloning (--set demos=DIR), then PPO fine-tuning from the cloned actor, "
              "critic warmed up"),
    AlgoEntry("scripted", "agents.scripted", "Scripted",
              "a scripted toy from catmouse.behaviours (--set "
              "toy=random_walk|still|circle|figure8|run_away)"),
)}


def get_algorithm(name: str):
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; known algorithms: {', '.join(ALGORITHMS)}")
    try:
        return ALGORITHMS[name].load()
    except ModuleNotFoundError as e:
        if (e.name or "").partition(".")[0] not in ("torch", "torchrl", "tensordict"):
            raise
        raise ValueError(f"--algo {name}: {e}") from None  # the message names the extra that installs it


# --------------------------------------------------------------------------- arguments
@dataclass(frozen=True)
class Argument:
    """One ``--set`` argument of an algorithm: a field of its config dataclass."""

    name: str
    type: str
    """The field's annotation, as written (``int``, ``tuple``...)."""
    default: object
    doc: str
    """The field's docstring on one line ("" when it has none)."""

    @property
    def default_text(self) -> str:
        """The default as ``--set`` reads it: JSON (a tuple as a list)."""
        return json.dumps(self.default, ensure_ascii=False)


def arguments(config_cls) -> list:
    """The ``--set`` arguments of a config dataclass, in field order, each with the docstring of
    its field (from the class's source or its bases', :func:`field_docs`)."""
    base = config_cls()
    docs = field_docs(config_cls)
    return [Argument(f.name, f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type)),
                     getattr(base, f.name), docs.get(f.name, ""))
            for f in dataclasses.fields(config_cls)]


def field_docs(cls) -> dict:
    """Field name -> its docstring, whitespace collapsed to one line: the string literal that
    follows the field in the class body (PEP 257's "attribute docstring"), in `cls` or a base
    (a subclass's own docstring wins). Read with :mod:`tokenize` from the source."""
    docs = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            source = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):  # no source (a frozen app): no docs
            continue
        docs.update(_body_docs(source))
    return docs


def _body_docs(source: str) -> dict:
    """Attribute docstrings of the one class in `source`: its body's statements are read in
    order, and a statement of string literals alone right after ``name: type ...`` documents it."""
    statements, current, depth = [], [], 0
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.INDENT:
            depth += 1
        elif tok.type == tokenize.DEDENT:
            depth -= 1
        elif depth == 1 and tok.type == tokenize.NEWLINE:
            statements.append(current)
            current = []
        elif depth == 1 and tok.type not in (tokenize.NL, tokenize.COMMENT):
            current.append(tok)
    docs, field = {}, None
    for st in statements:
        if len(st) >= 2 and st[0].type == tokenize.NAME and st[1].string == ":":
            field = st[0].string
        elif st and field is not None and all(t.type == tokenize.STRING for t in st):
            docs[field] = " ".join(" ".join(_literal(t.string) for t in st).split()).replace("``", "")
            field = None
        else:
            field = None
    return docs


def _literal(token: str) -> str:
    """The text of a plain string literal token (prefix and quotes removed; escapes kept as written)."""
    body = token.lstrip("rRuUbB")
    quote = body[:3] if body[:3] in ('"""', "'''") else body[:1]
    return body[len(quote):-len(quote)]
