"""What a speed figure was measured on: one block for every speed JSON (issue 25).

A figure from a shared 2-core VM means little without the day, the processor and how busy the
machine was, so every speed benchmark (``benchmarks.speed``, ``batch_speed``, ``runner_speed``,
``train_speed``) calls :func:`machine_info` before it measures anything and writes the block
under the key ``"measured_on"``, with :func:`load_at_end` added when it is done:

* ``date``: when the measurement started, UTC, ISO 8601 (seconds);
* ``cpu_model`` (``/proc/cpuinfo``'s ``model name``, else ``platform.processor()``),
  ``cpu_count`` (``os.cpu_count()``: the machine's logical processors) and ``cpu_affinity``
  (the processors this process may run on);
* ``load_average``: the 1, 5 and 15-minute load averages at the start (``os.getloadavg()``;
  above ``cpu_affinity`` the processors were shared and the figures are low);
* the run's provenance as every run folder has it (:func:`benchmarks.experiment.spec.provenance`:
  ``git_commit``, ``git_dirty``, ``packages``, ``python``, ``platform``, ``command``), with the
  versions of the peers the speed benchmarks compare with (:data:`PEERS`) added to ``packages``.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import sys
from importlib import metadata

PEERS = ("vmas", "mpe2", "stable-baselines3", "jaxmarl", "jax")
"""Packages a speed benchmark may measure beside catmouse (their versions go in ``packages``)."""
KEYS = ("date", "cpu_model", "cpu_count", "cpu_affinity", "load_average", "git_commit", "git_dirty",
        "packages", "python", "platform", "command")
"""The keys of :func:`machine_info`'s block."""


def cpu_model() -> str:
    """The processor's name: the first ``model name`` of ``/proc/cpuinfo``, else
    ``platform.processor()``, else ``"unknown"``."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _affinity() -> int | None:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count()


def _load() -> list | None:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except (AttributeError, OSError):  # not on Unix
        return None


def machine_info(command) -> dict:
    """The ``measured_on`` block (:data:`KEYS`; see the module's docstring) for a benchmark
    started as `command` (a list of words). Call it before measuring: the load is the start's."""
    from benchmarks.experiment.spec import provenance

    date = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    load = _load()
    prov = provenance(command)
    packages = dict(prov["packages"])
    for name in PEERS:
        try:
            packages[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return {"date": date, "cpu_model": cpu_model(), "cpu_count": os.cpu_count(), "cpu_affinity": _affinity(),
            "load_average": load, "git_commit": prov["git_commit"], "git_dirty": prov["git_dirty"],
            "packages": packages, "python": prov["python"], "platform": prov["platform"],
            "command": prov["command"]}


def peak_rss_mib() -> float | None:
    """This process's peak resident memory so far, MiB (``getrusage``'s ``ru_maxrss``: KiB on
    Linux, bytes on macOS); None where the ``resource`` module is missing (Windows)."""
    try:
        import resource
    except ImportError:
        return None
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return round(peak / (2**20 if sys.platform == "darwin" else 2**10), 1)


def load_at_end(info: dict) -> dict:
    """`info` with ``load_average_end``, the load averages now (call it when the measuring is done)."""
    return {**info, "load_average_end": _load()}


def describe(info: dict) -> str:
    """One line for a benchmark's printout: the date, the processor, the cores and the load."""
    load = info["load_average"]
    busy = "" if load is None else f", load {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1/5/15 min)"
    return (f"measured {info['date']} on {info['cpu_model']}, {info['cpu_affinity']} of {info['cpu_count']} "
            f"cores{busy}")
