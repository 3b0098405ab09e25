"""The session budget: at most 20 minutes of play, then 10 minutes of rest (PlayMeow §IV-F).

:class:`SessionBudget` is the clock the safety layer (:class:`~catmouse.turret.safety.SafetyLayer`)
consults once per tick: :meth:`SessionBudget.tick` names the reason the laser must be off
(``session_limit`` on the tick the session runs out, ``resting`` during the rest), or ``None``.
Time is the caller's; with a state file the budget survives restarts. Imports nothing of the project.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Callable

__all__ = ["SessionBudget"]


class SessionBudget:
    """At most ``limit_s`` of session, then ``rest_s`` of rest (PlayMeow §IV-F).

    Time is the caller's ``now`` (s). With ``state_path`` the budget survives restarts: a run that
    starts less than ``rest_s`` after the previous one ended continues its session time, and a rest
    in progress is kept (restarting the program does not skip it). ``wall_clock`` is only used to
    measure the time between runs.
    """

    def __init__(self, limit_s: float = 1200.0, rest_s: float = 600.0,
                 state_path: str | os.PathLike | None = None, wall_clock: Callable[[], float] = time.time,
                 save_every_s: float = 5.0) -> None:
        self.limit_s, self.rest_s = float(limit_s), float(rest_s)
        self.state_path = None if state_path is None else Path(state_path)
        self.wall_clock = wall_clock
        self.save_every_s = save_every_s
        self.active_s = 0.0
        self._rest_left_at_start = 0.0
        self._rest_until: float | None = None
        self._last_now: float | None = None
        self._last_save = -math.inf
        if self.state_path is not None and self.state_path.exists():
            try:
                st = json.loads(self.state_path.read_text())
                elapsed = max(0.0, self.wall_clock() - float(st["saved_wall"]))
                rest_left = float(st.get("rest_left_s", 0.0)) - elapsed
                if rest_left > 0:
                    self._rest_left_at_start = rest_left
                elif float(st.get("rest_left_s", 0.0)) > 0 or elapsed >= self.rest_s:
                    self.active_s = 0.0
                else:
                    self.active_s = float(st.get("active_s", 0.0))
            except (ValueError, KeyError, TypeError, OSError) as e:
                raise ValueError(f"session state file {self.state_path} is unreadable ({e}); delete it "
                                 "to start afresh") from None

    @property
    def resting(self) -> bool:
        return self._rest_until is not None

    def rest_left(self, now: float) -> float:
        """Seconds of the rest in force still to go at ``now`` (0 when not resting)."""
        return 0.0 if self._rest_until is None else max(0.0, self._rest_until - now)

    def tick(self, now: float) -> str | None:
        """Advance to ``now``; the reason the laser must be off, or ``None``."""
        if self._last_now is None:
            self._last_now = now
            if self._rest_left_at_start > 0:
                self._rest_until = now + self._rest_left_at_start
        dt = min(max(now - self._last_now, 0.0), 1.0)
        self._last_now = now
        if self._rest_until is not None:
            if now >= self._rest_until:
                self._rest_until = None
                self.active_s = 0.0
                self._save(now, force=True)
            else:
                self._save(now)
                return "resting"
        self.active_s += dt
        if self.active_s >= self.limit_s:
            self._rest_until = now + self.rest_s
            self._save(now, force=True)
            return "session_limit"
        self._save(now)
        return None

    def _save(self, now: float, force: bool = False) -> None:
        if self.state_path is None or (not force and now - self._last_save < self.save_every_s):
            return
        self._last_save = now
        rest_left = 0.0 if self._rest_until is None else max(0.0, self._rest_until - now)
        st = {"saved_wall": self.wall_clock(), "active_s": self.active_s, "rest_left_s": rest_left}
        tmp = self.state_path.with_name(self.state_path.name + ".tmp")
        tmp.write_text(json.dumps(st))
        os.replace(tmp, self.state_path)

    def close(self) -> None:
        if self._last_now is not None:
            self._save(self._last_now, force=True)
