"""The plain world state that the rules, the observations and the renderer read.

Per-agent lists follow the env's agent order: ``cat_0 … cat_{n-1}``, then ``mouse_0`` (index n).
Per-cat lists have n entries. Units: metres, m/s, radians, seconds; room frame with the origin at
the lower-left corner, x along the width, angles from +x counter-clockwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class WorldState:
    x: list            # (n+1,) positions, m
    y: list
    vx: list           # (n+1,) velocities, m/s
    vy: list
    level_x: list      # (n+1,) discrete velocity levels in -2..2 (0 in continuous mode)
    level_y: list
    heading: list      # (n,) where each cat's head points, rad
    tiredness: list    # (n,) 0 … EnergyConfig.threshold
    interest: list     # (n,) 0 … 1; 1 unless a cat model sets it (env.set_interest)
    engaged: list      # (n,) bool, engagement indicator of the last step
    since_engaged: list  # (n,) seconds since each cat was last engaged
    shapes: tuple      # furniture: Box / Circle
    # (n,) bool: each cat's paw reached the toy at the last step (none at reset)
    paw_on_toy: list = field(default_factory=list)
    step: int = 0      # env steps taken this episode
    engaged_steps: int = 0      # PlayMeow: steps of play counted towards completing the session
    session_complete: bool = False
    toy_contact: bool = False   # the toy touched a wall or furniture during the last step
    bumps: int = 0              # new toy contacts during the last step
    prohibited: int = 0         # prohibited-zone events during the last step
    catches: int = 0            # catch events during the last step: cats whose paw newly reached the toy
    trail: list = field(default_factory=list)  # recent positions for rendering: list of (n+1) tuples

    def __post_init__(self):
        if not self.paw_on_toy:
            self.paw_on_toy = [False] * len(self.heading)

    @property
    def n_cats(self) -> int:
        return len(self.heading)
