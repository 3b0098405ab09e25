"""The statistics behind every claim: the interval of a mean, of a difference, and its wording.

A claim that one thing beats, is faster than or reaches another is written only when the 95 %
interval of the difference excludes 0 on its side (:func:`claim`); on the other side the text says
the opposite is shown, and where the interval holds 0 it says "not shown"; each gives the
difference and its interval. Two intervals of a difference:

- :func:`welch` — Welch's t interval of ``mean(a) - mean(b)`` (unequal variances, the
  Welch–Satterthwaite degrees of freedom) and its two-sided p value. The unit is a run: ``a``
  and ``b`` are one number per seed (for example each seed's evaluation mean).
- :func:`bootstrap_diff` — a seeded percentile bootstrap of ``mean(a) - mean(b)``, resampling
  each sample with replacement (``paired=True``: resampling the pairs ``a[i] - b[i]``). The unit
  is what ``a`` and ``b`` hold, for example evaluation episodes on the same held-out seeds. It
  draws from its own ``np.random.default_rng(rng_seed)``, so the same call gives the same bits.

Both return a :class:`Diff`. :func:`mean_ci` is the Student-t interval of one mean.

>>> d = welch([5.0, 6.0, 7.0], [1.0, 2.0, 3.0])
>>> round(d.diff, 3), round(d.lo, 3), round(d.hi, 3)
(4.0, 1.733, 6.267)
>>> claim(d, "A beats B")
'A beats B (difference 4, 95 % interval [1.73, 6.27], Welch p = 0.008)'
>>> claim(welch([3.0, 4.0, 5.0], [1.0, 2.0, 3.0]), "A beats B")
'not shown: A beats B (difference 2, 95 % interval [-0.267, 4.27], Welch p = 0.07)'
>>> claim(welch([1.0, 2.0, 3.0], [5.0, 6.0, 7.0]), "A beats B")
'the opposite is shown, not that A beats B (difference -4, 95 % interval [-6.27, -1.73], Welch p = 0.008)'
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats as scipy_stats


@dataclass(frozen=True)
class Interval:
    """The mean of ``n`` values and its interval ``[lo, hi]`` at ``level`` (NaN bounds for n < 2)."""

    mean: float
    lo: float
    hi: float
    n: int
    level: float = 0.95


@dataclass(frozen=True)
class Diff:
    """``diff = mean_a - mean_b`` and its interval ``[lo, hi]`` at ``level``; ``p`` is the
    two-sided p value of "no difference"; ``method`` says which interval ("welch",
    "bootstrap", "paired bootstrap"); ``n_a`` and ``n_b`` count the values."""

    mean_a: float
    mean_b: float
    diff: float
    lo: float
    hi: float
    p: float
    level: float
    method: str
    n_a: int
    n_b: int

    @property
    def excludes_zero(self) -> bool:
        """True when the whole interval lies on one side of 0."""
        return self.lo > 0 or self.hi < 0


def _level(level) -> float:
    if not (isinstance(level, (int, float)) and 0 < level < 1):
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    return float(level)


def _sample(name: str, values, at_least: int) -> np.ndarray:
    """`values` as a 1-D float array of finite numbers (None and NaN dropped)."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size < at_least:
        raise ValueError(f"{name} needs at least {at_least} finite values, got {a.size}")
    return a


def mean_ci(values, level: float = 0.95) -> Interval:
    """The mean of the finite `values` and its Student-t interval
    ``mean ± t(1/2 + level/2, n−1) · sd / √n``; NaN bounds with fewer than two values (NaN
    mean with none)."""
    level = _level(level)
    a = _sample("values", values, 0)
    n = int(a.size)
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0, level)
    m = float(a.mean())
    if n < 2:
        return Interval(m, math.nan, math.nan, n, level)
    half = float(scipy_stats.t.ppf(0.5 + level / 2, n - 1) * a.std(ddof=1) / math.sqrt(n))
    return Interval(m, m - half, m + half, n, level)


def welch(a, b, level: float = 0.95) -> Diff:
    """Welch's t interval of ``mean(a) - mean(b)`` and its two-sided p value (the same as
    ``scipy.stats.ttest_ind(a, b, equal_var=False)``). Each sample needs two finite values.
    Two samples without spread give the exact difference as a zero-width interval."""
    level = _level(level)
    x, y = _sample("a", a, 2), _sample("b", b, 2)
    d = float(x.mean() - y.mean())
    vx, vy = x.var(ddof=1) / x.size, y.var(ddof=1) / y.size
    se = math.sqrt(vx + vy)
    if se == 0:
        return Diff(float(x.mean()), float(y.mean()), d, d, d, 0.0 if d else 1.0, level, "welch",
                    x.size, y.size)
    df = (vx + vy) ** 2 / (vx**2 / (x.size - 1) + vy**2 / (y.size - 1))
    half = float(scipy_stats.t.ppf(0.5 + level / 2, df) * se)
    p = float(2 * scipy_stats.t.sf(abs(d) / se, df))
    return Diff(float(x.mean()), float(y.mean()), d, d - half, d + half, p, level, "welch",
                int(x.size), int(y.size))


def bootstrap_diff(a, b, rng_seed: int = 0, n: int = 10000, paired: bool = False,
                   level: float = 0.95) -> Diff:
    """A percentile bootstrap of ``mean(a) - mean(b)`` with `n` resamples drawn from
    ``np.random.default_rng(rng_seed)``. Unpaired, each sample is resampled on its own;
    ``paired=True`` needs ``len(a) == len(b)`` and resamples the differences ``a[i] - b[i]``
    (pairs with a non-finite member are dropped). ``p`` is the two-sided bootstrap p value,
    ``min(1, 2 · min(P(d* ≤ 0), P(d* ≥ 0)))`` over the resampled differences ``d*``."""
    level = _level(level)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 100:
        raise ValueError(f"n must be an integer >= 100, got {n!r}")
    rng = np.random.default_rng(rng_seed)
    if paired:
        a, b = list(a), list(b)
        if len(a) != len(b):
            raise ValueError(f"paired needs len(a) == len(b), got {len(a)} and {len(b)}")
        keep = [i for i in range(len(a)) if a[i] is not None and b[i] is not None
                and math.isfinite(a[i]) and math.isfinite(b[i])]
        x = _sample("a", [a[i] for i in keep], 2)
        y = _sample("b", [b[i] for i in keep], 2)
        dd = x - y
        boot = dd[rng.integers(0, dd.size, size=(n, dd.size))].mean(axis=1)
        method = "paired bootstrap"
    else:
        x, y = _sample("a", a, 2), _sample("b", b, 2)
        boot = (x[rng.integers(0, x.size, size=(n, x.size))].mean(axis=1)
                - y[rng.integers(0, y.size, size=(n, y.size))].mean(axis=1))
        method = "bootstrap"
    lo, hi = np.quantile(boot, [0.5 - level / 2, 0.5 + level / 2])
    p = min(1.0, 2 * min(float(np.mean(boot <= 0)), float(np.mean(boot >= 0))))
    return Diff(float(x.mean()), float(y.mean()), float(x.mean() - y.mean()), float(lo), float(hi),
                p, level, method, int(x.size), int(y.size))


def _num(v: float, digits: int) -> str:
    """`v` to `digits` significant figures; from 1,000 up with thousands separators and no exponent."""
    if math.isfinite(v) and abs(v) >= 1000:
        return f"{float(f'{v:.{digits}g}'):,.0f}"
    return f"{v:.{digits}g}"


def interval_text(d: Diff, unit: str = "", digits: int = 3) -> str:
    """``difference 1.8 s, 95 % interval [-0.1, 3.7], Welch p = 0.06``."""
    u = f" {unit}" if unit else ""
    name = {"welch": "Welch p", "bootstrap": "bootstrap p", "paired bootstrap": "paired bootstrap p"}
    return (f"difference {_num(d.diff, digits)}{u}, {_num(100 * d.level, 3)} % interval "
            f"[{_num(d.lo, digits)}, {_num(d.hi, digits)}], {name[d.method]} = {_num(d.p, 2)}")


def shown(d: Diff, higher_is_better: bool = True) -> bool:
    """True when the interval shows ``a`` better than ``b``: above 0 (below 0 with
    ``higher_is_better=False``, for steps or seconds to reach a level)."""
    return d.lo > 0 if higher_is_better else d.hi < 0


def claim(d: Diff, sentence: str, unit: str = "", higher_is_better: bool = True, digits: int = 3,
          opposite: str | None = None) -> str:
    """`sentence` (e.g. ``"BC→PPO reaches 95 s faster than PPO"``) followed by the difference and
    its interval when :func:`shown`; when the interval excludes 0 on the other side, the opposite
    is shown: `opposite` (e.g. ``"PPO reaches it faster than BC→PPO"``) followed by the same, or
    without it ``"the opposite is shown, not that <sentence> (difference ...)"``; otherwise (the
    interval holds 0) ``"not shown: <sentence> (difference ...)"``."""
    text = interval_text(d, unit, digits)
    if shown(d, higher_is_better):
        return f"{sentence} ({text})"
    if shown(d, not higher_is_better):
        return f"{opposite} ({text})" if opposite else f"the opposite is shown, not that {sentence} ({text})"
    return f"not shown: {sentence} ({text})"
