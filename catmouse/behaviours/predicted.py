"""``PredictedCat``: a simulated cat that moves by a trained cat-motion predictor (PlayMeow's phase 2).

PlayMeow refines its policy in a simulator built from the recorded cat. Here that simulator is the
env with this cat: at every control step it keeps the positions of the cat and the toy, forms the
predictor's input window from them exactly as :mod:`catmouse.data.processing` does from a session
log (samples at the predictor's rate, velocity and acceleration by backward differences, the
saved scaler), asks :class:`catmouse.learning.predictor.Predictor` where the cat will be ``horizon`` steps
ahead, and heads there: the velocity that covers the distance in that time, capped at the cat's
``v_max``.

* A sample at the predictor's rate (5 Hz) is the mean of the control steps it spans (two at
  10 Hz): the processing's block mean of physics ticks, taken over the control steps the cat sees.
* Until it has seen a whole window (2 s at the defaults, and two samples more for the
  differences), the cat stands still, watching.
* No interest model: its interest is 1, as :class:`~catmouse.behaviours.cats.ChaserCat`'s (the
  recorded cats' interest is not observed).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from catmouse.behaviours.base import _Cat
from catmouse.data.processing import Track, feature_matrix

__all__ = ["PredictedCat"]


class PredictedCat(_Cat):
    """Moves by the predictor `model` (a :class:`catmouse.learning.predictor.Predictor` or the path of one,
    relative to the working folder); `sha256`, if given, is the file's digest, checked, so that a
    task naming the file cannot change under its name when the file is retrained."""

    interest = 1.0

    def __init__(self, config, agent="cat_0", model=None, sha256=None):
        super().__init__(config, agent)
        from catmouse.learning.predictor import Predictor, load_predictor

        if model is None:
            raise ValueError("PredictedCat: needs model= (a trained predictor or the path of its file; "
                             "python -m benchmarks.predict writes one)")
        if isinstance(model, (str, Path)):
            if sha256 is not None:
                import hashlib
                try:
                    digest = hashlib.sha256(Path(model).read_bytes()).hexdigest()
                except FileNotFoundError:
                    raise ValueError(f"PredictedCat: no predictor file {model} (from {Path.cwd()}); "
                                     "run from the repository's folder, or make it with "
                                     "python -m benchmarks.predict") from None
                if digest != sha256:
                    raise ValueError(f"PredictedCat: {model} has SHA-256 {digest}, not the "
                                     f"{sha256} asked for: the predictor was retrained; a task on it needs "
                                     "a new version")
            model = load_predictor(model)
        self.predictor = model
        if not isinstance(self.predictor, Predictor):
            raise ValueError(f"PredictedCat.model={model!r}: must be a Predictor or a path")
        p = self.predictor.config
        if p.agent != "cat_0":
            raise ValueError(f"PredictedCat: the predictor predicts {p.agent!r}, not a cat's motion")
        per = config.control_hz / p.rate_hz
        self.per_sample = int(round(per))
        if self.per_sample < 1 or abs(per - self.per_sample) > 1e-9:
            raise ValueError(f"PredictedCat: the env's control rate ({config.control_hz:g} Hz) "
                             f"must be a whole multiple of the predictor's rate ({p.rate_hz:g} Hz)")
        self.samples = p.window + 2  # two more for the first rows' differences
        self.horizon_s = p.horizon / p.rate_hz
        self._history = []

    def _reset(self):
        self._history = []

    def desired_velocity(self, world):
        i, t = self.index, self.toy_index
        self._history.append((world.x[i], world.y[i], world.x[t], world.y[t]))
        need = self.samples * self.per_sample
        if len(self._history) < need:
            return 0.0, 0.0
        del self._history[:-need]
        h = np.asarray(self._history).reshape(self.samples, self.per_sample, 4).mean(axis=1)
        cfg = self.predictor.config
        cols = {"cat_0_x": h[:, 0], "cat_0_y": h[:, 1]}
        if cfg.toy:
            cols[f"{cfg.toy}_x"], cols[f"{cfg.toy}_y"] = h[:, 2], h[:, 3]
        feats = feature_matrix(Track(cols, cfg.rate_hz, "PredictedCat"), cfg)[-cfg.window:]
        gx, gy = self.predictor.predict_m(feats[None])[0]
        vx, vy = (gx - world.x[i]) / self.horizon_s, (gy - world.y[i]) / self.horizon_s
        n = math.hypot(vx, vy)
        if n > self.v_max:
            vx, vy = vx * self.v_max / n, vy * self.v_max / n
        return vx, vy
