"""A cat-motion predictor (PlayMeow §IV-F2): the cat's position ``horizon`` steps ahead from a window.

The input is a window of :mod:`catmouse.data.processing` features (by default 10 steps at 5 Hz of
the cat's x, y, vx, vy, ax, ay, and the toy's), scaled to [-1, 1] by the scaler fitted on the
training sessions; the output is the cat's x, y ``horizon`` steps (5: one second) after the
window's last step, in the same scaled units. The network is PlayMeow's (hidden layers 128, 256,
128, ReLU) on the flattened window, and predicts the *displacement* from the window's last
position: ``output = last position + net(window)`` (so it starts from the last-position guess
and learns the motion).

Options for cats that sit still (issue 24; the defaults are PlayMeow's, as above, and the model of
``results/predictor``), in :class:`PredictorTraining`: ``inputs="relative"`` (the network sees the
positions as offsets from the cat's last one, so a sitting cat looks the same wherever it sits),
``loss="distance"`` (metres, the measure itself), ``gate_m`` (a hurdle gate: a third output trained
to say "the cat stays within ``gate_m`` m"; where it says so the prediction is the last position
itself), ``shrink`` (the displacement times a factor in [0, 1] fit on the validation windows after
training: 0 is the last-position guess, 1 the network as trained) and per-window ``weights`` in
:func:`train_predictor` (e.g. every session alike).

Two guesses to beat, computed from the same windows (:func:`guesses`): the **last position**
(the cat stays where it is) and **constant velocity** (it keeps the velocity of the last step,
``p + v * horizon / rate``).

Training (:func:`train_predictor`, PlayMeow's settings, :mod:`catmouse.learning.supervised`): minibatches
of 32, Adam lr 1e-3, the learning rate ×0.1 when the validation loss has not improved for
``plateau_patience`` epochs, early stopping after ``patience`` epochs without improvement (the
best epoch's weights are kept); loss: mean squared error in scaled units. Every random draw
(initial weights, minibatch order) comes from a ``torch.Generator`` seeded by ``seed``: a run is
deterministic for its seed and the global RNGs are left alone.

A trained predictor is one file (:func:`save_predictor`, :func:`load_predictor`): the weights,
the layer sizes, the processing config and the scaler, so that :class:`~catmouse.behaviours.
predicted.PredictedCat` can move a simulated cat by it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
try:
    import torch
    from torch import nn
except ModuleNotFoundError as _e:  # without the 'rl' extra
    from catmouse.core.extras import missing_rl
    raise missing_rl(__name__, _e) from _e

from catmouse.data.atomic import write_bytes_atomic
from catmouse.data.processing import ProcessingConfig, Scaler, WindowedDataset
from catmouse.learning.supervised import EarlyStopping, train_early_stopping

__all__ = ["PredictorTraining", "CatMotionPredictor", "Predictor", "train_predictor", "fit_shrink",
           "with_shrink", "guesses", "errors_m", "save_predictor", "load_predictor"]

FORMAT = "catmouse-cat-motion-predictor"
VERSION = 3
"""Version 2 adds ``inputs`` and ``gate`` (a file without them, version 1, is an ``"absolute"`` model
without a gate); version 3 adds ``shrink`` (a model without one is still written as version 2, byte for
byte as before)."""
INPUTS = ("absolute", "relative")
LOSSES = ("mse", "distance")


@dataclass
class PredictorTraining(EarlyStopping):
    """How the predictor is trained: PlayMeow's settings
    (:class:`catmouse.learning.supervised.EarlyStopping`), the network and the seed."""

    hidden: tuple = (128, 256, 128)
    """Hidden layer sizes (ReLU after each)."""
    seed: int = 0
    inputs: str = "absolute"
    """What the network sees (:data:`INPUTS`): ``"absolute"``, the scaled window as it is (PlayMeow's, the
    model of ``results/predictor``); ``"relative"``, every position as an offset from the cat's last
    position (a cat that sits still sees zeros, wherever it sits), velocities and accelerations as
    they are."""
    loss: str = "mse"
    """What training minimises (:data:`LOSSES`): ``"mse"``, the mean squared error in scaled units
    (PlayMeow's); ``"distance"``, the mean distance in metres, the error the predictor is measured by
    (its minimiser is the spatial median of where the cat may be: a cat that stays put most of the
    time is predicted to stay)."""
    gate_m: float = 0.0
    """0: no gate. Above 0: the network has a gate, a third output trained (binary cross-entropy) to say
    whether the cat will be within ``gate_m`` metres of its last position ``horizon`` steps on; where it
    says so, the prediction is the last position itself, and the displacement is learned on the other
    windows only (a hurdle model: a sitting cat is predicted to sit, exactly)."""
    shrink: bool = False
    """False: the network's displacement as trained. True: after training, the displacement is multiplied
    by the factor ``s`` in ``SHRINK_GRID`` (0, 0.01, ..., 1) that minimises the (weighted) mean distance in
    metres on the validation windows (:func:`fit_shrink`; the first such ``s`` on a tie): where the
    network's moves do not help on sessions it was not trained on, ``s`` goes towards 0, the last-position
    guess."""

    def __post_init__(self):
        self.check("PredictorTraining")
        if not all(isinstance(h, int) and h > 0 for h in self.hidden):
            raise ValueError(f"PredictorTraining.hidden={self.hidden!r}: must be positive integers")
        if self.inputs not in INPUTS:
            raise ValueError(f"PredictorTraining.inputs={self.inputs!r}: must be one of {INPUTS}")
        if self.loss not in LOSSES:
            raise ValueError(f"PredictorTraining.loss={self.loss!r}: must be one of {LOSSES}")
        g = self.gate_m
        if isinstance(g, bool) or not isinstance(g, (int, float)) or not 0 <= g < 1:
            raise ValueError(f"PredictorTraining.gate_m={g!r}: must be a number of metres in [0, 1)")
        if not isinstance(self.shrink, bool):
            raise ValueError(f"PredictorTraining.shrink={self.shrink!r}: must be True or False")


class CatMotionPredictor(nn.Module):
    """``(batch, window, features)`` scaled windows -> ``(batch, 2)`` scaled positions (see the module).

    With ``inputs="relative"`` the network sees every position (the cat's and, if the window has
    them, the toy's x, y: columns 6, 7) as its offset from the cat's last position, in the cat's
    scaled units; `position_scale` is then the half-ranges ``(h_x, h_y)`` of the scaler's cat x and
    y (the toy's positions are unscaled by `toy_scale`, its ``(c_x, c_y, h_x, h_y)``), kept as buffers
    so that the saved file carries them.

    With ``gate=True`` the last layer has a third output, the logit of "the cat stays" (see
    :attr:`PredictorTraining.gate_m`): where it is above 0 the model returns the last position itself.

    With `shrink` (a number in [0, 1], :attr:`PredictorTraining.shrink`) the displacement is multiplied by
    it (a float, ``self.shrink``, that the saved file carries); None (the default): no factor at all."""

    def __init__(self, window: int, n_features: int, hidden=(128, 256, 128), seed: int = 0,
                 inputs: str = "absolute", scaler_xy=None, gate: bool = False, shrink=None):
        super().__init__()
        if inputs not in INPUTS:
            raise ValueError(f"CatMotionPredictor.inputs={inputs!r}: must be one of {INPUTS}")
        self.window, self.n_features, self.hidden = (int(window), int(n_features),
                                                     tuple(int(h) for h in hidden))
        self.inputs, self.gate = inputs, bool(gate)
        if inputs == "relative":
            # centre and half-range of the positions' columns (cat x, y, then toy x, y if any), to metres
            n_pos = 4 if self.n_features >= 8 else 2
            xy = (torch.zeros(2, n_pos) if scaler_xy is None
                  else torch.as_tensor(scaler_xy, dtype=torch.float32))
            if xy.shape != (2, n_pos):
                raise ValueError(f"CatMotionPredictor: scaler_xy of shape {tuple(xy.shape)}, "
                                 f"expected (2, {n_pos})")
            self.register_buffer("xy_centre", xy[0].clone())
            self.register_buffer("xy_half", xy[1].clone())
        g = torch.Generator().manual_seed(int(seed))
        layers, last = [], self.window * self.n_features
        for h in [*self.hidden, 3 if self.gate else 2]:
            lin = nn.utils.skip_init(nn.Linear, last, h)  # initialised below from g, not the global RNG
            bound = 1.0 / math.sqrt(last)  # torch's default for nn.Linear
            with torch.no_grad():
                lin.weight.uniform_(-bound, bound, generator=g)
                lin.bias.uniform_(-bound, bound, generator=g)
            layers += [lin, nn.ReLU()]
            last = h
        self.net = nn.Sequential(*layers[:-1])
        self.has_shrink = shrink is not None
        if self.has_shrink and (isinstance(shrink, bool) or not isinstance(shrink, (int, float))
                                or not 0 <= shrink <= 1):
            raise ValueError(f"CatMotionPredictor.shrink={shrink!r}: must be a number in [0, 1] or None")
        self.shrink = float(shrink) if self.has_shrink else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 3 or x.shape[1:] != (self.window, self.n_features):
            raise ValueError(f"CatMotionPredictor: input of shape {tuple(x.shape)}, expected "
                             f"(batch, {self.window}, {self.n_features})")
        move, stays = self.heads(x)
        if stays is not None:
            move = move * (stays <= 0).unsqueeze(-1)  # the gate: a cat judged to stay stays, exactly
        if self.has_shrink:
            move = move * self.shrink
        return x[:, -1, :2] + move

    def heads(self, x: torch.Tensor) -> tuple:
        """``(move, stays)``: the scaled displacement ``(batch, 2)`` and, with a gate, the logit of "the
        cat stays" ``(batch,)`` (else None)."""
        out = self.net(self.features(x).flatten(1))
        return (out[:, :2], out[:, 2]) if self.gate else (out, None)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """What the network sees of the scaled windows `x` (see ``inputs``)."""
        if self.inputs == "absolute":
            return x
        c, h = self.xy_centre, self.xy_half
        cat_m = x[..., :2] * h[:2] + c[:2]
        last = cat_m[:, -1:, :]
        parts = [(cat_m - last) / h[:2], x[..., 2:6]]
        if len(c) == 4:
            toy_m = x[..., 6:8] * h[2:] + c[2:]
            parts += [(toy_m - last) / h[:2], x[..., 8:]]
        return torch.cat(parts, dim=-1)


@dataclass
class Predictor:
    """A trained model with what it needs to be used: the processing config and the scaler."""

    model: CatMotionPredictor
    config: ProcessingConfig
    scaler: Scaler
    info: dict

    def predict_m(self, features: np.ndarray) -> np.ndarray:
        """Positions (metres) ``horizon`` steps ahead from unscaled windows ``(batch, window, features)``."""
        x = torch.as_tensor(self.scaler.transform(features), dtype=torch.float32)
        with torch.no_grad():
            z = self.model(x).double().numpy()
        return self.scaler.inverse_transform(z, self.config.feature_names[:2])


def _loss(model, X, y, batch=4096) -> float:
    with torch.no_grad():
        return float(sum(((model(X[i:i + batch]) - y[i:i + batch]) ** 2).sum()
                         for i in range(0, len(X), batch))
                     / max(1, y.numel()))


def train_predictor(ds: WindowedDataset, training: PredictorTraining | None = None, log=None, weights=None):
    """Train on ``ds.train``, early-stopped on ``ds.val``; returns ``(model, history)`` with the best
    epoch's weights. ``history``: one dict per epoch (train and validation loss, learning rate).
    `log`, if given, is called with each epoch's dict. `weights`, if given, is ``(train, val)``: one
    weight per window of ``ds.train`` and of ``ds.val`` (e.g. one over the number of windows of its
    session, so that a short session counts as much as a long one, as in a per-session comparison);
    the losses are then weighted means."""
    tr = training or PredictorTraining()
    X, y = ds.train
    Xv, yv = ds.val
    if len(X) == 0 or len(Xv) == 0:
        raise ValueError(f"train_predictor: {len(X)} training and {len(Xv)} validation windows; "
                         "both need some")
    model = CatMotionPredictor(X.shape[1], X.shape[2], tr.hidden, tr.seed, tr.inputs, _scaler_xy(ds),
                               gate=tr.gate_m > 0)
    half = torch.as_tensor(ds.scaler._centre_half(ds.target_names)[1], dtype=torch.float32)
    if tr.loss == "mse" and weights is None and not model.gate:  # PlayMeow's
        history = train_early_stopping(model, lambda m, xb, yb: ((m(xb) - yb) ** 2).mean(), X, y,
                                       lambda m: _loss(m, Xv, yv), tr, tr.seed + 1, "train_predictor", log)
        return _shrunk(model, history, tr, Xv, yv, half, None)

    def err(pred, target):  # one value per window
        if tr.loss == "mse":
            return ((pred - target) ** 2).mean(-1)
        return _distance(pred, target, half)

    w, wv = (torch.ones(len(X)), torch.ones(len(Xv))) if weights is None else (
        torch.as_tensor(np.asarray(a, dtype=np.float64), dtype=torch.float32) for a in weights)
    good = [a.shape == (n,) and bool(torch.isfinite(a).all() and (a > 0).all())
            for a, n in ((w, len(X)), (wv, len(Xv)))]
    if not all(good):
        raise ValueError(f"train_predictor: weights must be ({len(X)},) and ({len(Xv)},) positive numbers, "
                         f"got {tuple(w.shape)} and {tuple(wv.shape)}")
    w = w / w.mean()
    stays = (torch.hypot(*((y - X[:, -1, :2]) * half).T) < tr.gate_m).float()  # all 0 without a gate
    yw = torch.stack([y[:, 0], y[:, 1], w, stays], dim=1)  # each window's weight and label ride with it

    def step_loss(m, xb, yb):
        target, wb, label = yb[:, :2], yb[:, 2], yb[:, 3]
        move, logit = m.heads(xb)
        loss = (1 - label) * err(xb[:, -1, :2] + move, target)  # the displacement: where the cat moves
        if logit is not None:
            loss = loss + nn.functional.binary_cross_entropy_with_logits(logit, label, reduction="none")
        return (wb * loss).mean()

    def val_loss(m):  # the weighted mean error of the predictions themselves (the gate applied)
        with torch.no_grad():
            total = sum((wv[i:i + 4096] * err(m(Xv[i:i + 4096]), yv[i:i + 4096])).sum()
                        for i in range(0, len(Xv), 4096))
        return float(total / wv.sum())

    history = train_early_stopping(model, step_loss, X, yw, val_loss, tr, tr.seed + 1, "train_predictor", log)
    return _shrunk(model, history, tr, Xv, yv, half, wv)


def _shrunk(model, history, tr, Xv, yv, half, wv):
    """``(model, history)``, the model with its shrink factor fit on the validation windows if
    ``tr.shrink`` (then the last epoch's dict of `history` names it too)."""
    if not tr.shrink:
        return model, history
    model = with_shrink(model, fit_shrink(model, Xv, yv, half, wv))
    history[-1]["shrink"] = model.shrink
    return model, history


SHRINK_GRID = np.round(np.linspace(0.0, 1.0, 101), 2)
"""The factors :func:`fit_shrink` tries."""


def fit_shrink(model: CatMotionPredictor, X: torch.Tensor, y: torch.Tensor, half, weights=None) -> float:
    """The factor of :data:`SHRINK_GRID` by which `model`'s displacement (the gate applied) best fits the
    scaled windows `X` and targets `y`: the least (weighted by `weights`, one per window) mean distance in
    metres (`half`: the half-ranges of the scaler's x, y); the smallest such factor on a tie."""
    if model.has_shrink:
        raise ValueError("fit_shrink: the model has a shrink factor already")
    model.eval()
    with torch.no_grad():
        last = X[:, -1, :2]
        move = model(X) - last
        w = torch.ones(len(X)) if weights is None else torch.as_tensor(weights, dtype=torch.float32)
        h = torch.as_tensor(half, dtype=torch.float32)
        cost = [float((w * torch.hypot(*((last + float(s) * move - y) * h).T)).sum() / w.sum())
                for s in SHRINK_GRID]
    return float(SHRINK_GRID[int(np.argmin(cost))])


def with_shrink(model: CatMotionPredictor, shrink: float) -> CatMotionPredictor:
    """A copy of `model` (the same weights and buffers) whose displacement is multiplied by `shrink`."""
    out = CatMotionPredictor(model.window, model.n_features, model.hidden, inputs=model.inputs,
                             gate=model.gate, shrink=shrink)
    out.load_state_dict(model.state_dict())
    return out.eval()


def _scaler_xy(ds: WindowedDataset) -> np.ndarray:
    """``(2, n)``: centre and half-range of the position columns (cat x, y; the toy's if any)."""
    names = [n for n in ds.feature_names if n.endswith(("_x", "_y"))]
    return np.stack(ds.scaler._centre_half(names))


def _distance(pred: torch.Tensor, y: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
    """Distance in metres between scaled positions (a small floor keeps its gradient finite at 0)."""
    return torch.sqrt((((pred - y) * half) ** 2).sum(-1) + 1e-8)


def guesses(X_scaled, scaler: Scaler, config: ProcessingConfig) -> dict:
    """The two baselines' positions (metres) for scaled windows: ``last_position`` and
    ``constant_velocity`` (the last step's velocity kept for ``horizon / rate_hz`` seconds)."""
    X = scaler.inverse_transform(np.asarray(X_scaled, dtype=np.float64))
    last = X[:, -1, :2]
    return {"last_position": last,
            "constant_velocity": last + X[:, -1, 2:4] * (config.horizon / config.rate_hz)}


def errors_m(pred_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """Euclidean distance (metres) between predicted and true positions, one per window."""
    return np.hypot(*(np.asarray(pred_m) - np.asarray(y_m)).T)


def save_predictor(path, model: CatMotionPredictor, ds: WindowedDataset, info: dict | None = None) -> Path:
    """One file (torch's format, plain types only: loads with ``weights_only=True``), atomically."""
    import io

    blob = {"format": FORMAT, "version": VERSION if model.has_shrink else 2, "window": model.window,
            "n_features": model.n_features, "hidden": list(model.hidden), "inputs": model.inputs,
            "gate": model.gate, "state_dict": model.state_dict(), "processing": asdict(ds.config),
            "scaler": ds.scaler.to_dict(), "info": dict(info or {})}
    if model.has_shrink:
        blob["shrink"] = model.shrink
    buf = io.BytesIO()
    torch.save(blob, buf)
    return write_bytes_atomic(Path(path), buf.getvalue())


def load_predictor(path) -> Predictor:
    """The :class:`Predictor` saved at `path`; a file of another kind is a ``ValueError`` naming it."""
    path = Path(path)
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as e:
        raise ValueError(f"{path}: not a cat-motion predictor file ({type(e).__name__}: {e})") from None
    kind = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
    if kind != FORMAT:
        raise ValueError(f"{path}: not a cat-motion predictor file (format {kind!r})")
    if blob.get("version") not in range(1, VERSION + 1):
        raise ValueError(f"{path}: predictor file version {blob.get('version')!r}, "
                         f"this code reads 1 to {VERSION}")
    model = CatMotionPredictor(blob["window"], blob["n_features"], blob["hidden"],
                               inputs=blob.get("inputs", "absolute"), gate=blob.get("gate", False),
                               shrink=blob.get("shrink"))
    model.load_state_dict(blob["state_dict"])
    model.eval()
    cfg = ProcessingConfig(**blob["processing"])
    return Predictor(model, cfg, Scaler.from_dict(blob["scaler"]), blob.get("info", {}))
