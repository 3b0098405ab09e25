"""A cat-motion predictor (PlayMeow §IV-F2): the cat's position ``horizon`` steps ahead from a window.

The input is a window of :mod:`catmouse.data.processing` features (by default 10 steps at 5 Hz of
the cat's x, y, vx, vy, ax, ay, and the toy's), scaled to [-1, 1] by the scaler fitted on the
training sessions; the output is the cat's x, y ``horizon`` steps (5: one second) after the
window's last step, in the same scaled units. The network is PlayMeow's (hidden layers 128, 256,
128, ReLU) on the flattened window, and predicts the *displacement* from the window's last
position: ``output = last position + net(window)`` (so it starts from the last-position guess
and learns the motion).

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

__all__ = ["PredictorTraining", "CatMotionPredictor", "Predictor", "train_predictor", "guesses", "errors_m",
           "save_predictor", "load_predictor"]

FORMAT = "catmouse-cat-motion-predictor"
VERSION = 1


@dataclass
class PredictorTraining(EarlyStopping):
    """How the predictor is trained: PlayMeow's settings (:class:`catmouse.learning.supervised.EarlyStopping`),
    the network and the seed."""

    hidden: tuple = (128, 256, 128)
    """Hidden layer sizes (ReLU after each)."""
    seed: int = 0

    def __post_init__(self):
        self.check("PredictorTraining")
        if not all(isinstance(h, int) and h > 0 for h in self.hidden):
            raise ValueError(f"PredictorTraining.hidden={self.hidden!r}: must be positive integers")


class CatMotionPredictor(nn.Module):
    """``(batch, window, features)`` scaled windows -> ``(batch, 2)`` scaled positions (see the module)."""

    def __init__(self, window: int, n_features: int, hidden=(128, 256, 128), seed: int = 0):
        super().__init__()
        self.window, self.n_features, self.hidden = int(window), int(n_features), tuple(int(h) for h in hidden)
        g = torch.Generator().manual_seed(int(seed))
        layers, last = [], self.window * self.n_features
        for h in [*self.hidden, 2]:
            lin = nn.utils.skip_init(nn.Linear, last, h)  # initialised below from g, not the global RNG
            bound = 1.0 / math.sqrt(last)  # torch's default for nn.Linear
            with torch.no_grad():
                lin.weight.uniform_(-bound, bound, generator=g)
                lin.bias.uniform_(-bound, bound, generator=g)
            layers += [lin, nn.ReLU()]
            last = h
        self.net = nn.Sequential(*layers[:-1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 3 or x.shape[1:] != (self.window, self.n_features):
            raise ValueError(f"CatMotionPredictor: input of shape {tuple(x.shape)}, expected "
                             f"(batch, {self.window}, {self.n_features})")
        return x[:, -1, :2] + self.net(x.flatten(1))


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
        return float(sum(((model(X[i:i + batch]) - y[i:i + batch]) ** 2).sum() for i in range(0, len(X), batch))
                     / max(1, y.numel()))


def train_predictor(ds: WindowedDataset, training: PredictorTraining | None = None, log=None):
    """Train on ``ds.train``, early-stopped on ``ds.val``; returns ``(model, history)`` with the best
    epoch's weights. ``history``: one dict per epoch (train and validation loss, learning rate).
    `log`, if given, is called with each epoch's dict."""
    tr = training or PredictorTraining()
    X, y = ds.train
    Xv, yv = ds.val
    if len(X) == 0 or len(Xv) == 0:
        raise ValueError(f"train_predictor: {len(X)} training and {len(Xv)} validation windows; both need some")
    model = CatMotionPredictor(X.shape[1], X.shape[2], tr.hidden, tr.seed)
    history = train_early_stopping(model, lambda m, xb, yb: ((m(xb) - yb) ** 2).mean(), X, y,
                                   lambda m: _loss(m, Xv, yv), tr, tr.seed + 1, "train_predictor", log)
    return model, history


def guesses(X_scaled, scaler: Scaler, config: ProcessingConfig) -> dict:
    """The two baselines' positions (metres) for scaled windows: ``last_position`` and
    ``constant_velocity`` (the last step's velocity kept for ``horizon / rate_hz`` seconds)."""
    X = scaler.inverse_transform(np.asarray(X_scaled, dtype=np.float64))
    last = X[:, -1, :2]
    return {"last_position": last, "constant_velocity": last + X[:, -1, 2:4] * (config.horizon / config.rate_hz)}


def errors_m(pred_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """Euclidean distance (metres) between predicted and true positions, one per window."""
    return np.hypot(*(np.asarray(pred_m) - np.asarray(y_m)).T)


def save_predictor(path, model: CatMotionPredictor, ds: WindowedDataset, info: dict | None = None) -> Path:
    """One file (torch's format, plain types only: loads with ``weights_only=True``), atomically."""
    import io

    blob = {"format": FORMAT, "version": VERSION, "window": model.window, "n_features": model.n_features,
            "hidden": list(model.hidden), "state_dict": model.state_dict(), "processing": asdict(ds.config),
            "scaler": ds.scaler.to_dict(), "info": dict(info or {})}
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
    if blob.get("version") != VERSION:
        raise ValueError(f"{path}: predictor file version {blob.get('version')!r}, this code reads {VERSION}")
    model = CatMotionPredictor(blob["window"], blob["n_features"], blob["hidden"])
    model.load_state_dict(blob["state_dict"])
    model.eval()
    cfg = ProcessingConfig(**blob["processing"])
    return Predictor(model, cfg, Scaler.from_dict(blob["scaler"]), blob.get("info", {}))
