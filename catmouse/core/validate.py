"""The one home of the small validators of configs and parameters.

Each ``check_*`` raises a ``ValueError`` that names the owner (a config class or a scripted agent),
the field and the value, ``"{owner}.{name}={value!r}: {why}"`` (``"{name}={value!r}: {why}"`` with
no owner), and returns nothing (or the checked value as a float, :func:`positive_number`). Where a
caller's message says more than theirs (``must be a finite non-negative number``), it tests with
the predicates :func:`is_real` / :func:`is_int` and raises with :func:`fail`. The env's configs
(:mod:`catmouse.core.config`), the scripted cats and toys (:mod:`catmouse.behaviours.stalking`,
:mod:`~catmouse.behaviours.population`, :mod:`~catmouse.behaviours.toys`) and the baselines'
configs (``agents/``) use these.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

__all__ = ["fail", "is_real", "is_int", "check_real", "check_int", "check_choice", "check_bool",
           "check_instance", "check_number", "positive_number"]


def fail(owner: str | None, name: str, value, why: str):
    """Raise ``ValueError("{owner}.{name}={value!r}: {why}")`` (``"{name}={value!r}: {why}"`` when
    `owner` is None or empty: a function's argument)."""
    raise ValueError(f"{owner + '.' if owner else ''}{name}={value!r}: {why}")


def is_real(value, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False) -> bool:
    """Whether `value` is a finite real number (any ``numbers.Real`` but a bool) in [lo, hi] (open
    ends as asked)."""
    if isinstance(value, bool) or not isinstance(value, Real):
        return False
    v = float(value)
    return math.isfinite(v) and (lo < v if lo_open else lo <= v) and (v < hi if hi_open else v <= hi)


def is_int(value, lo=None, hi=None) -> bool:
    """Whether `value` is an integer (any ``numbers.Integral`` but a bool), >= lo and <= hi when given."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        return False
    return (lo is None or value >= lo) and (hi is None or value <= hi)


def check_real(owner, name, value, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False):
    """A finite real number (any ``numbers.Real`` but a bool) in [lo, hi] (open ends as asked)."""
    if isinstance(value, bool) or not isinstance(value, Real):
        fail(owner, name, value, "must be a real number")
    v = float(value)
    if not math.isfinite(v):
        fail(owner, name, value, "must be finite")
    if v < lo or (lo_open and v == lo):
        fail(owner, name, value, f"must be {'>' if lo_open else '>='} {lo}")
    if v > hi or (hi_open and v == hi):
        fail(owner, name, value, f"must be {'<' if hi_open else '<='} {hi}")


def check_int(owner, name, value, lo=None, hi=None):
    """An integer (any ``numbers.Integral`` but a bool), >= lo and <= hi when given."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        fail(owner, name, value, "must be an integer")
    if lo is not None and value < lo:
        fail(owner, name, value, f"must be >= {lo}")
    if hi is not None and value > hi:
        fail(owner, name, value, f"must be <= {hi}")


def check_choice(owner, name, value, choices):
    """One of `choices`."""
    if value not in choices:
        fail(owner, name, value, f"must be one of {choices}")


def check_bool(owner, name, value):
    """True or False itself."""
    if not isinstance(value, bool):
        fail(owner, name, value, "must be True or False")


def check_instance(owner, name, value, cls):
    """An instance of `cls`; the message names the class, ``must be a StalkingParams``."""
    if not isinstance(value, cls):
        fail(owner, name, value, f"must be a {cls.__name__}")


def check_number(owner, name, value, lo, hi, lo_open=False, hi_open=False, integer=False):
    """An int or float (not a bool, not NaN; an int when `integer`) with lo <= value <= hi, the ends
    open when `lo_open` / `hi_open`; the message gives the interval, ``must be in (0.0, 1.0]``."""
    if isinstance(value, bool) or not isinstance(value, int if integer else (int, float)) or value != value:
        fail(owner, name, value, f"must be {'an integer' if integer else 'a number'}")
    if value < lo or (lo_open and value == lo) or value > hi or (hi_open and value == hi):
        fail(owner, name, value, f"must be in {'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}")


def positive_number(owner, name, value, allow_zero=False) -> float:
    """``float(value)`` of a real number (not a bool, not a string), which must be finite and > 0
    (>= 0 when `allow_zero`)."""
    if not is_real(value, 0.0, lo_open=not allow_zero):
        fail(owner, name, value, f"must be a {'non-negative' if allow_zero else 'positive'} number")
    return float(value)
