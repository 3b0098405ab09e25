"""Minibatch training with early stopping: PlayMeow's recipe (§IV-F), in one place.

Used by the cat-motion predictor (:func:`catmouse.learning.predictor.train_predictor`) and by behavioural
cloning (:func:`agents.bc.clone`). Each epoch: the training pairs in an order drawn from a
``torch.Generator`` seeded by `seed` (the global RNGs are left alone), Adam steps on minibatches
of ``batch_size``, then the validation loss; the learning rate is multiplied by ``lr_factor``
when the validation loss has not improved for ``plateau_patience`` epochs (``ReduceLROnPlateau``),
and training stops after ``patience`` epochs without improvement, or ``max_epochs``. The best
epoch's weights are kept. A non-finite loss raises ``FloatingPointError`` naming the epoch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

try:
    import torch
except ModuleNotFoundError as _e:  # without the 'rl' extra
    from catmouse.core.extras import missing_rl
    raise missing_rl(__name__, _e) from _e

__all__ = ["EarlyStopping", "train_early_stopping"]


@dataclass
class EarlyStopping:
    """PlayMeow's training settings (the defaults), shared by the predictor's and cloning's configs."""

    batch_size: int = 32
    """Samples per gradient step."""
    lr: float = 1e-3
    """Adam's learning rate at the start."""
    lr_factor: float = 0.1
    """The learning rate is multiplied by this on a validation plateau."""
    plateau_patience: int = 5
    """Epochs without a better validation loss before the learning rate drops."""
    patience: int = 10
    """Epochs without a better validation loss before training stops (the best epoch is kept)."""
    max_epochs: int = 200
    """Epochs at most (passes over the training samples)."""

    def check(self, owner: str) -> None:
        """``ValueError`` naming ``owner.field`` and the value for a setting out of range."""
        for name in ("batch_size", "plateau_patience", "patience", "max_epochs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{owner}.{name}={v!r}: must be a positive integer")
        for name in ("lr", "lr_factor"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < 1:
                raise ValueError(f"{owner}.{name}={v!r}: must be in (0, 1)")


def train_early_stopping(model, step_loss, X, y, val_loss, settings, seed: int, what: str, log=None) -> list:
    """Train `model` in place; returns one dict per epoch (``epoch``, ``train_loss``,
    ``val_loss``, ``lr``).

    `step_loss(model, X, y)` is a minibatch's mean loss (a tensor); `val_loss(model)` the
    validation loss (a float, without gradients); `settings` an :class:`EarlyStopping` (or a
    config that extends it); `what` names the
    training in errors; `log`, if given, is called with each epoch's dict."""
    s = settings
    opt = torch.optim.Adam(model.parameters(), lr=s.lr)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=s.lr_factor, patience=s.plateau_patience)
    g = torch.Generator().manual_seed(int(seed))
    best, best_state, since, history = math.inf, None, 0, []
    for epoch in range(1, s.max_epochs + 1):
        model.train()
        order = torch.randperm(len(X), generator=g)
        total = 0.0
        for i in range(0, len(X), s.batch_size):
            idx = order[i:i + s.batch_size]
            loss = step_loss(model, X[idx], y[idx])
            if not torch.isfinite(loss):
                raise FloatingPointError(f"{what}: loss {loss.item()} at epoch {epoch}")
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        model.eval()
        with torch.no_grad():
            val = float(val_loss(model))
        sched.step(val)
        row = {"epoch": epoch, "train_loss": total / len(X), "val_loss": val, "lr": opt.param_groups[0]["lr"]}
        history.append(row)
        if log is not None:
            log(row)
        if val < best:
            best, since = val, 0
            best_state = {k: v.clone() for k, v in model.state_dict().items()}
        else:
            since += 1
            if since >= s.patience:
                break
    model.load_state_dict(best_state)
    model.eval()
    return history
