"""PlayMeow's data processing (SPEC §6; PlayMeow §IV-B and §IV-F2) as plain numpy functions.

One session at a time (:func:`session_features` chains steps 1-5):

1. :func:`as_track`: the numeric columns of a :class:`~catmouse.data.sessionlog.SessionLog` (text dropped).
2. :func:`split_at_gaps`: check ``t`` and every value; raise on a gap in time or a non-finite value,
   or (``on_gap="split"``) cut the session at its gaps.
3. :func:`hampel_filter` / :func:`filter_jitter`: replace tracking spikes in positions, at the logged rate.
4. :func:`resample`: block mean from the logged rate (50 Hz) to ``rate_hz`` (5 Hz).
5. :func:`velocity_acceleration`: backward (causal) finite differences of the positions.

Across sessions:

* :func:`holdout_split`, :func:`kfold_by_session`: splits by session, never by window.
* :class:`Scaler`: per-feature min/max to [-1, 1], fitted on training sessions only.
* :func:`window_starts`, :func:`make_windows`: sliding windows, targets ``horizon`` steps ahead.
* :func:`build_dataset`: all of the above; torch tensors for train / val / hold-out and the scaler.

:class:`ProcessingConfig` holds every choice, with PlayMeow's values as defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Hashable, Mapping, Sequence

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from catmouse.data.sessionlog import SessionLog

__all__ = [
    "ProcessingConfig", "Track", "Scaler", "WindowedDataset",
    "as_track", "split_at_gaps", "hampel_filter", "filter_jitter", "resample", "velocity_acceleration",
    "feature_matrix", "session_features", "window_starts", "make_windows",
    "holdout_split", "kfold_by_session", "build_dataset",
]

_SUFFIXES = ("x", "y", "vx", "vy", "ax", "ay")


@dataclass(frozen=True)
class ProcessingConfig:
    """How sessions become windows; the defaults are PlayMeow's (§IV-B, §IV-F)."""

    rate_hz: float = 5.0
    """Rate after resampling (Hz); must split the logged rate into whole blocks (50 Hz / 5 Hz = 10)."""
    jitter_window: int = 7
    """Hampel filter window in logged rows (odd, >= 3), or 0 for no jitter filter."""
    jitter_sigmas: float = 3.0
    """A position further than this many robust standard deviations from its window's median is a spike."""
    window: int = 10
    """Steps (at ``rate_hz``) per input window."""
    overlap: float = 0.8
    """Fraction of a window shared with the next one; ``window * (1 - overlap)`` must be a whole stride."""
    horizon: int = 5
    """The target is the agent's position this many steps after the window's last step."""
    agent: str = "cat_0"
    """The agent whose motion is predicted; its features come first, x and y leading."""
    toy: str | None = None
    """An agent (e.g. ``"mouse_0"``, the dot) whose six features are appended, or None."""
    on_gap: str = "raise"
    """``"raise"``: a gap in ``t`` is an error; ``"split"``: window each gap-free piece on its own."""
    gap_factor: float = 1.5
    """A step of ``t`` larger than this many nominal periods is a gap."""

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> ValueError:
            return ValueError(f"ProcessingConfig.{name}={getattr(self, name)!r}: {why}")

        if not (isinstance(self.rate_hz, (int, float)) and math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise bad("rate_hz", "must be a positive number of Hz")
        if self.jitter_window != 0 and (self.jitter_window < 3 or self.jitter_window % 2 == 0):
            raise bad("jitter_window", "must be 0 (no filter) or an odd integer >= 3")
        if not self.jitter_sigmas > 0:
            raise bad("jitter_sigmas", "must be > 0")
        if isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < 2:
            raise bad("window", "must be an integer >= 2")
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 1:
            raise bad("horizon", "must be an integer >= 1")
        step = self.window * (1.0 - self.overlap)
        if not 0 <= self.overlap < 1 or abs(step - round(step)) > 1e-9 or round(step) < 1:
            raise bad("overlap", "must be in [0, 1) and leave a whole stride >= 1 (window * (1 - "
                      f"overlap) = {step:g})")
        if self.on_gap not in ("raise", "split"):
            raise bad("on_gap", "must be 'raise' or 'split'")
        if not self.gap_factor > 1:
            raise bad("gap_factor", "must be > 1")

    @property
    def stride(self) -> int:
        """Steps between the starts of consecutive windows: ``window * (1 - overlap)`` (10 * 0.2 = 2)."""
        return int(round(self.window * (1.0 - self.overlap)))

    @property
    def feature_names(self) -> tuple[str, ...]:
        """``<agent>_x, _y, _vx, _vy, _ax, _ay`` (then the toy's); v and a are derived, not the logged
        columns."""
        agents = [self.agent] + ([self.toy] if self.toy else [])
        return tuple(f"{a}_{s}" for a in agents for s in _SUFFIXES)


@dataclass(frozen=True)
class Track:
    """Numeric columns of (a piece of) a session at one rate: ``columns[name]`` has shape ``(n_rows,)``.

    ``name`` names the session in error messages (its file path if it has one); ``first_row`` is the
    1-based row of the source file where this track begins (> 1 for a piece after a gap).
    """

    columns: dict[str, np.ndarray]
    rate_hz: float
    name: str
    first_row: int = 1

    @property
    def n_rows(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0


def as_track(session: SessionLog | Track, name: str = "<unnamed session>") -> Track:
    """The numeric columns of ``session`` as float64 at its physics rate; text columns are dropped.

    The track is named by the session's file path, else ``meta["name"]``, else ``name``.
    """
    if isinstance(session, Track):
        return session
    if not isinstance(session, SessionLog):
        raise TypeError(f"expected a SessionLog or a Track, got {type(session).__name__}")
    label = str(session.path) if session.path is not None else str(session.meta.get("name") or name)
    try:
        rate = float(session.meta["rates"]["physics_hz"])
    except (KeyError, TypeError):
        raise ValueError(f"{label}: meta['rates']['physics_hz'] is missing") from None
    cols = {c: np.asarray(a, dtype=np.float64) for c, a in session.columns.items()
            if np.issubdtype(np.asarray(a).dtype, np.number)}
    return Track(cols, rate, label)


def split_at_gaps(track: Track, on_gap: str = "raise", gap_factor: float = 1.5) -> list[Track]:
    """Check ``track`` and return its gap-free pieces (one piece when there is no gap).

    Raises ``ValueError`` naming the session and the 1-based row for: a non-finite value (and its column),
    a ``t`` that does not increase, and, with ``on_gap="raise"``, a gap: a step of ``t`` larger than
    ``gap_factor / rate_hz``. With ``on_gap="split"`` the track is cut before each such step.
    """
    if "t" not in track.columns:
        raise ValueError(f"{track.name}: no column 't' (seconds); columns are {list(track.columns)}")
    bad = [(int(np.flatnonzero(~np.isfinite(a))[0]), c) for c, a in track.columns.items()
           if not np.isfinite(a).all()]
    if bad:
        i, c = min(bad)
        raise ValueError(f"{track.name}: row {track.first_row + i}, column {c!r}: "
                         f"value {track.columns[c][i]!r} is not finite")
    t, period = track.columns["t"], 1.0 / track.rate_hz
    dt = np.diff(t)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        i = int(back[0])
        raise ValueError(f"{track.name}: row {track.first_row + i + 1}: t = {t[i + 1]!r} s does not increase "
                         f"(previous row: {t[i]!r} s)")
    gaps = np.flatnonzero(dt > gap_factor * period)
    if gaps.size and on_gap != "split":
        i = int(gaps[0])
        raise ValueError(f"{track.name}: row {track.first_row + i + 1}: gap in time, t jumps from "
                         f"{t[i]!r} s to {t[i + 1]!r} s (step {dt[i]:.6g} s > {gap_factor:g} x the nominal "
                         f"period {period:g} s); use on_gap='split' to window each side separately")
    bounds = [0, *(int(g) + 1 for g in gaps), track.n_rows]
    return [Track({c: a[s:e] for c, a in track.columns.items()}, track.rate_hz, track.name,
                  track.first_row + s)
            for s, e in zip(bounds[:-1], bounds[1:])]


def hampel_filter(x: np.ndarray, window: int = 7, n_sigmas: float = 3.0) -> np.ndarray:
    """Hampel filter: replace ``x[i]`` by ``m_i``, the median of the centred ``window`` around ``i``, where
    ``|x[i] - m_i| > n_sigmas * 1.4826 * MAD_i`` (MAD_i: the median of ``|x[j] - m_i|`` over that window).

    Near the ends the window is cut to the samples that exist. A smooth signal (a ramp, a slow sine) and a
    step are left unchanged; an isolated spike is replaced by its neighbourhood's median. The threshold
    follows the local motion: on a ramp of ``s`` per row the MAD of a 7-row window is ``2 s``, so with
    ``n_sigmas=3`` only deviations above about ``9 s`` count as spikes. Returns a new array.
    """
    x = np.asarray(x, dtype=np.float64)
    if window < 3 or window % 2 == 0:
        raise ValueError(f"window={window!r}: must be an odd integer >= 3")
    if x.size == 0:
        return x.copy()
    half = window // 2
    view = sliding_window_view(np.pad(x, half, constant_values=np.nan), window)
    med = np.nanmedian(view, axis=1)
    mad = np.nanmedian(np.abs(view - med[:, None]), axis=1)
    return np.where(np.abs(x - med) > n_sigmas * 1.4826 * mad, med, x)


def filter_jitter(track: Track, columns: Sequence[str] | None = None, window: int = 7,
                  n_sigmas: float = 3.0) -> Track:
    """``track`` with :func:`hampel_filter` applied to ``columns`` (default: every position,
    ``*_x``/``*_y``)."""
    names = [c for c in track.columns if c.endswith(("_x", "_y"))] if columns is None else list(columns)
    cols = dict(track.columns)
    for c in names:
        if c not in cols:
            raise ValueError(f"{track.name}: no column {c!r} to filter")
        cols[c] = hampel_filter(cols[c], window, n_sigmas)
    return Track(cols, track.rate_hz, track.name, track.first_row)


def resample(session: SessionLog | Track, rate_hz: float = 5.0) -> Track:
    """Resample every numeric column from the session's rate to ``rate_hz`` by block mean.

    With ``r = source_hz / rate_hz`` (must be a whole number: 50 / 5 = 10, else ``ValueError``), output row
    ``k`` is the mean of input rows ``k*r … k*r + r - 1``: an anti-aliasing box filter. ``t`` is averaged
    too, so it is the block's centre (0.09 s for the first block at 50 -> 5 Hz), where a linear signal's block
    mean is exact. A trailing incomplete block (``n_rows % r`` rows) is dropped.
    """
    track = as_track(session)
    ratio = track.rate_hz / float(rate_hz)
    r = int(round(ratio))
    if r < 1 or abs(ratio - r) > 1e-9 * ratio:
        raise ValueError(f"{track.name}: cannot resample {track.rate_hz:g} Hz to {rate_hz:g} Hz by "
                         f"block mean: the ratio {ratio:g} is not a whole number (choose e.g. "
                         f"{track.rate_hz / 10:g} Hz)")
    m = track.n_rows // r
    cols = {c: a[: m * r].reshape(m, r).mean(axis=1) for c, a in track.columns.items()}
    return Track(cols, float(rate_hz), track.name, track.first_row)


def velocity_acceleration(pos: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Backward (causal) differences of positions sampled at ``rate_hz`` along the last axis (a 1-D
    array, or one row per world); ``dt = 1 / rate_hz``.

    ``v[i] = (p[i] - p[i-1]) / dt`` for ``i >= 1`` and ``v[0] = v[1]``;
    ``a[i] = (p[i] - 2 p[i-1] + p[i-2]) / dt**2`` for ``i >= 2`` and ``a[0] = a[1] = a[2]``.
    Row ``i`` uses no position after ``i`` (the first rows borrow rows 1-2, inside any window), so a window's
    features never see the future. For a quadratic, ``v[i]`` is the exact velocity at ``t[i] - dt/2`` and
    ``a`` is exact. Needs at least 3 samples.
    """
    p = np.asarray(pos, dtype=np.float64)
    if p.ndim < 1 or p.shape[-1] < 3:
        raise ValueError("velocity_acceleration needs >= 3 positions along the last axis, got "
                         f"shape {p.shape}")
    v = np.empty_like(p)
    a = np.empty_like(p)
    v[..., 1:] = np.diff(p) * rate_hz
    v[..., 0] = v[..., 1]
    a[..., 2:] = np.diff(p, n=2) * rate_hz**2
    a[..., :2] = a[..., 2:3]
    return v, a


def feature_matrix(track: Track, config: ProcessingConfig) -> np.ndarray:
    """The ``(n_rows, len(config.feature_names))`` matrix of a resampled track: x, y, vx, vy, ax, ay per
    agent.

    Columns of shape ``(worlds, n_rows)`` (the batched predicted cat's) give
    ``(worlds, n_rows, features)``."""
    cols: list[np.ndarray] = []
    for agent in [config.agent] + ([config.toy] if config.toy else []):
        for col in (f"{agent}_x", f"{agent}_y"):
            if col not in track.columns:
                raise ValueError(f"{track.name}: no column {col!r}; columns are {list(track.columns)}")
        x, y = track.columns[f"{agent}_x"], track.columns[f"{agent}_y"]
        (vx, ax), (vy, ay) = velocity_acceleration(x, track.rate_hz), velocity_acceleration(y, track.rate_hz)
        cols += [x, y, vx, vy, ax, ay]
    return np.stack(cols, axis=-1)


def session_features(session: SessionLog | Track, config: ProcessingConfig | None = None,
                     name: str = "<unnamed session>") -> list[np.ndarray]:
    """Check, split at gaps, filter jitter (at the logged rate), resample and differentiate one session.

    Returns one :func:`feature_matrix` per gap-free piece long enough for a window (``window + horizon``
    steps at ``rate_hz``). With ``on_gap="split"`` shorter pieces are dropped; if no piece is long enough
    (or the session itself is too short), ``ValueError`` names the session, its length and what is needed.
    """
    cfg = config or ProcessingConfig()
    track = as_track(session, name)
    need = cfg.window + cfg.horizon
    pieces, lengths = [], []
    for piece in split_at_gaps(track, cfg.on_gap, cfg.gap_factor):
        if cfg.jitter_window:
            piece = filter_jitter(piece, window=cfg.jitter_window, n_sigmas=cfg.jitter_sigmas)
        piece = resample(piece, cfg.rate_hz)
        lengths.append(piece.n_rows)
        if piece.n_rows >= need:
            pieces.append(feature_matrix(piece, cfg))
    if not pieces:
        what = f"{track.n_rows} rows at {track.rate_hz:g} Hz give {max(lengths)} steps at {cfg.rate_hz:g} Hz"
        if len(lengths) > 1:
            what = (f"its longest gap-free piece of {len(lengths)} gives {max(lengths)} steps at "
                    f"{cfg.rate_hz:g} Hz")
        raise ValueError(f"{track.name}: session too short: {what}; a window of {cfg.window} steps "
                         f"and a target {cfg.horizon} steps ahead need at least {need} steps "
                         f"({math.ceil(need * track.rate_hz / cfg.rate_hz)} rows at {track.rate_hz:g} Hz)")
    return pieces


def window_starts(n_steps: int, window: int = 10, stride: int = 2,
                  horizon: int = 5, name: str = "") -> np.ndarray:
    """Start steps ``0, stride, 2*stride, …`` of every window whose target step
    ``start + window - 1 + horizon`` exists: ``floor((n_steps - window - horizon) / stride) + 1`` of them.

    ``ValueError`` (naming ``name``, the length and what is needed) if ``n_steps < window + horizon``.
    """
    if n_steps < window + horizon:
        raise ValueError(f"{name or 'session'}: {n_steps} steps is too short for a window of "
                         f"{window} steps and a target {horizon} steps ahead (needs at least "
                         f"{window + horizon})")
    return np.arange(0, n_steps - window - horizon + 1, stride)


def make_windows(features: np.ndarray, window: int = 10, stride: int = 2, horizon: int = 5,
                 target_columns: Sequence[int] = (0, 1), name: str = "") -> tuple[np.ndarray, np.ndarray]:
    """Sliding windows over a ``(n_steps, n_features)`` matrix.

    Returns ``X`` of shape ``(count, window, n_features)`` with ``X[k] = features[s_k : s_k + window]`` and
    ``y`` of shape ``(count, len(target_columns))`` with ``y[k] = features[s_k + window - 1 + horizon,
    target_columns]`` (by default the agent's x, y ``horizon`` steps after the window's last step); ``s_k``
    from :func:`window_starts`.
    """
    f = np.asarray(features)
    starts = window_starts(len(f), window, stride, horizon, name)
    X = f[starts[:, None] + np.arange(window)]
    y = f[starts + window - 1 + horizon][:, list(target_columns)]
    return X, y


def _session_ids(sessions: int | Sequence[Hashable]) -> list:
    ids = list(range(sessions)) if isinstance(sessions, (int, np.integer)) else list(sessions)
    if len(set(ids)) != len(ids):
        raise ValueError("session ids must be unique")
    return ids


def holdout_split(sessions: int | Sequence[Hashable],
                  fraction: float = 0.2, seed: int = 0) -> tuple[list, list]:
    """``(train, holdout)`` session ids: ``floor(fraction * n + 0.5)`` held out (at least 1 when
    ``fraction > 0``), drawn by ``numpy.random.default_rng(seed)``; both lists keep the input order.
    ``sessions``: a count ``n`` (ids ``0 … n-1``) or a sequence of unique ids. Deterministic for a seed; no
    global RNG is touched.
    """
    ids = _session_ids(sessions)
    if not 0 <= fraction < 1:
        raise ValueError(f"fraction={fraction!r}: must be in [0, 1)")
    n_hold = math.floor(fraction * len(ids) + 0.5)
    n_hold = max(n_hold, 1) if fraction > 0 else 0
    if n_hold >= len(ids):
        raise ValueError(f"holding out {n_hold} of {len(ids)} sessions leaves none to train on")
    hold = set(np.random.default_rng(seed).permutation(len(ids))[:n_hold].tolist())
    return [s for i, s in enumerate(ids) if i not in hold], [s for i, s in enumerate(ids) if i in hold]


def kfold_by_session(sessions: int | Sequence[Hashable],
                     k: int = 5, seed: int = 0) -> list[tuple[list, list]]:
    """``k`` folds ``(train, val)`` of session ids: the sessions, shuffled by ``default_rng(seed)``, cut into
    ``k`` groups whose sizes differ by at most one; fold ``i`` validates on group ``i`` and trains on the
    rest. Every session is in exactly one validation group. Apply it to the ``train`` part of
    :func:`holdout_split`.
    """
    ids = _session_ids(sessions)
    if isinstance(k, bool) or not isinstance(k, int) or not 2 <= k <= len(ids):
        raise ValueError(f"k={k!r}: must be an integer between 2 and the number of sessions ({len(ids)})")
    groups = np.array_split(np.random.default_rng(seed).permutation(len(ids)), k)
    folds = []
    for g in groups:
        val = set(g.tolist())
        folds.append(([s for i, s in enumerate(ids) if i not in val],
                      [s for i, s in enumerate(ids) if i in val]))
    return folds


class Scaler:
    """Per-feature min/max scaling to [-1, 1]: ``z = (x - c) / h``, ``c = (max + min) / 2``,
    ``h = (max - min) / 2``.

    Fit it on training sessions only. Values outside the fitted range map outside [-1, 1]: nothing is clipped.
    A constant feature (``max == min``) gets ``h = 1``, so ``z = x - min``: 0 on the training data, no
    division by zero, and :meth:`inverse_transform` stays exact. ``to_dict``/``from_dict`` give a JSON-safe
    form.
    """

    def __init__(self, feature_names: Sequence[str] | None = None) -> None:
        self.feature_names = tuple(feature_names) if feature_names is not None else None
        self.min_: np.ndarray | None = None
        self.max_: np.ndarray | None = None

    def fit(self, data: np.ndarray | Sequence[np.ndarray]) -> "Scaler":
        """Per-column min and max of a ``(rows, features)`` array or a list of them (stacked); returns
        self."""
        rows = np.concatenate([np.asarray(d, dtype=np.float64) for d in data]) \
            if isinstance(data, (list, tuple)) \
            else np.asarray(data, dtype=np.float64)
        if rows.ndim != 2 or rows.shape[0] == 0:
            raise ValueError(f"Scaler.fit needs a non-empty (rows, features) array, got shape {rows.shape}")
        if self.feature_names is not None and rows.shape[1] != len(self.feature_names):
            raise ValueError(f"Scaler.fit: {rows.shape[1]} columns but {len(self.feature_names)} "
                             "feature names")
        if not np.isfinite(rows).all():
            raise ValueError("Scaler.fit: data contains non-finite values")
        self.min_, self.max_ = rows.min(axis=0), rows.max(axis=0)
        return self

    def _centre_half(self, columns: Sequence[str | int] | None) -> tuple[np.ndarray, np.ndarray]:
        if self.min_ is None or self.max_ is None:
            raise ValueError("Scaler is not fitted: call fit() first")
        names = self.feature_names or ()
        for c in columns or ():
            if isinstance(c, str) and c not in names:
                raise ValueError(f"Scaler has no feature {c!r}; its features are {list(names)}")
        idx = list(range(len(self.min_))) if columns is None else [
            names.index(c) if isinstance(c, str) else int(c) for c in columns]
        lo, hi = self.min_[idx], self.max_[idx]
        half = (hi - lo) / 2.0
        return (hi + lo) / 2.0, np.where(half > 0, half, 1.0)

    def transform(self, x: np.ndarray, columns: Sequence[str | int] | None = None) -> np.ndarray:
        """Scale ``x`` (last axis: all features, or those named/indexed by ``columns``); not clipped."""
        c, h = self._centre_half(columns)
        return (np.asarray(x, dtype=np.float64) - c) / h

    def inverse_transform(self, z: np.ndarray, columns: Sequence[str | int] | None = None) -> np.ndarray:
        """Undo :meth:`transform`: ``x = z * h + c``."""
        c, h = self._centre_half(columns)
        return np.asarray(z, dtype=np.float64) * h + c

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": "minmax", "range": [-1, 1], "feature_names": [...] | None, "min": [...], "max":
        [...]}``."""
        self._centre_half(None)
        return {"kind": "minmax", "range": [-1.0, 1.0],
                "feature_names": list(self.feature_names) if self.feature_names is not None else None,
                "min": [float(v) for v in self.min_], "max": [float(v) for v in self.max_]}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Scaler":
        """The scaler that :meth:`to_dict` wrote."""
        if d.get("kind") != "minmax" or list(d.get("range", [])) != [-1.0, 1.0]:
            raise ValueError(f"not a min/max [-1, 1] scaler: kind={d.get('kind')!r}, "
                             f"range={d.get('range')!r}")
        s = cls(d.get("feature_names"))
        lo, hi = np.asarray(d["min"], dtype=np.float64), np.asarray(d["max"], dtype=np.float64)
        if lo.shape != hi.shape or lo.ndim != 1 or (s.feature_names is not None
                                                    and len(lo) != len(s.feature_names)):
            raise ValueError("scaler 'min', 'max' and 'feature_names' must have the same length")
        if not (np.isfinite(lo).all() and np.isfinite(hi).all() and (hi >= lo).all()):
            raise ValueError("scaler 'min' and 'max' must be finite with min <= max")
        s.min_, s.max_ = lo, hi
        return s


@dataclass
class WindowedDataset:
    """What :func:`build_dataset` returns: ``(X, y)`` float32 tensors per split, X
    ``(windows, window, features)``, y ``(windows, 2)``, plus the scaler fitted on the training sessions."""

    train: tuple[Any, Any]
    val: tuple[Any, Any]
    holdout: tuple[Any, Any]
    scaler: Scaler
    feature_names: tuple[str, ...]
    target_names: tuple[str, str]
    config: ProcessingConfig


def build_dataset(sessions: Sequence[SessionLog | Track] | Mapping[Hashable, SessionLog | Track],
                  train: Sequence[Hashable], val: Sequence[Hashable] = (), holdout: Sequence[Hashable] = (),
                  config: ProcessingConfig | None = None, scale_target: bool = True) -> WindowedDataset:
    """Windows for the train / val / hold-out sessions (ids: indices into ``sessions``, or its keys).

    Each session goes through :func:`session_features`; the :class:`Scaler` is fitted on every feature row of
    the training sessions only and applied to all three splits. Features (``config.feature_names``): the
    agent's x, y, vx, vy, ax, ay (then the toy's, if ``config.toy``). ``y`` is the agent's x, y ``horizon``
    steps after each window, scaled with the x, y features' min/max when ``scale_target`` (undo it with
    ``scaler.inverse_transform(y, target_names)``). An id in two splits, or an unknown id, is a
    ``ValueError``.
    """
    import torch

    cfg = config or ProcessingConfig()
    items = dict(sessions.items()) if isinstance(sessions, Mapping) else dict(enumerate(sessions))
    groups = {"train": list(train), "val": list(val), "holdout": list(holdout)}
    if not groups["train"]:
        raise ValueError("build_dataset: no training sessions")
    seen: dict[Hashable, str] = {}
    for g, ids in groups.items():
        for sid in ids:
            if sid not in items:
                raise ValueError(f"build_dataset: session id {sid!r} in {g} is not one of the sessions")
            if sid in seen:
                raise ValueError(f"build_dataset: session {sid!r} is in both {seen[sid]} and {g}")
            seen[sid] = g
    feats = {g: [p for sid in ids for p in session_features(items[sid], cfg, name=f"session {sid!r}")]
             for g, ids in groups.items()}
    names = cfg.feature_names
    scaler = Scaler(names).fit(feats["train"])
    out = {}
    for g, pieces in feats.items():
        Xs, ys = [np.zeros((0, cfg.window, len(names)))], [np.zeros((0, 2))]
        for f in pieces:
            X, y = make_windows(f, cfg.window, cfg.stride, cfg.horizon)
            Xs.append(scaler.transform(X))
            ys.append(scaler.transform(y, names[:2]) if scale_target else y)
        out[g] = (torch.as_tensor(np.concatenate(Xs), dtype=torch.float32),
                  torch.as_tensor(np.concatenate(ys), dtype=torch.float32))
    return WindowedDataset(out["train"], out["val"], out["holdout"], scaler, names, (names[0], names[1]), cfg)
