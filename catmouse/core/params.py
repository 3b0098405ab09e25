"""The numbers the rules and the observations read, derived once from an EnvConfig.

:class:`Params` is built once per env (``Params.of(config)``) and passed to every rule and
observation function; the turret's learned toy builds one for its room. The derived facts are
computed here: per-agent body values in agent order (the cats, then the toy), the scale factors
of the kinematic observations, the reward terms of each role and the order of the step's
Gaussian draws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from catmouse.core.config import CAT_TERMS, EnvConfig


@dataclass(frozen=True)
class Params:
    """Derived, read-only values of one :class:`~catmouse.core.config.EnvConfig` (see ``Params.of``).

    Per-agent tuples follow the agent order: ``cat_0 … cat_{n-1}``, then ``mouse_0`` (index n).
    """

    config: EnvConfig
    """The config these values come from."""
    n_cats: int
    agents: tuple
    dt: float
    """Seconds per env step (one control period)."""
    dt_physics: float
    substeps: int
    """Physics ticks per env step."""
    width: float
    height: float
    diagonal: float
    discrete: bool
    """``action_mode == "discrete"``."""
    dot: bool
    """``toy == "dot"``: the toy passes over furniture; furniture and the cat's head are prohibited zones."""
    kinematic: bool
    """``obs.mode == "kinematic"`` (else ``playmeow``)."""
    window: int
    radius: tuple
    v_max: tuple
    a_max: tuple
    mass: tuple
    # --- rules
    sedentary_speed: float
    proximity_cell: float
    still_rate: float
    moving_rate: float
    near_toy_rate: float
    threshold: float
    """Tiredness at which a cat is done."""
    facing_cos: float
    """cos of the facing angle of engagement."""
    approach_speed: float
    engaged_distance: float
    interested_above: float
    abandon_below: float
    catch_distance: float
    max_turn: float
    """The largest head turn in one step (rad): turn rate × dt."""
    cat_radius: float
    head_keep_out: float
    end_on_bump: bool
    max_cycles: int
    keep_out: tuple
    playmeow_rewards: bool
    """The toy has PlayMeow's reward terms."""
    complete_interest: float
    session_target_steps: int
    appropriate: tuple
    """(lo, hi) of PlayMeow's appropriate distance, m."""
    cat_terms: tuple
    """The cat's reward-term names, in order."""
    toy_terms: tuple
    """The toy's reward-term names, in order."""
    draw_mean: tuple
    """Means of one step's Gaussian samples, in draw order: each cat's terms, then the toy's."""
    draw_std: tuple
    """Their standard deviations (0: deterministic)."""
    # --- observations
    sx: float
    """2 / W: ``x · sx − 1`` scales a position to [−1, 1]."""
    sy: float
    inv_diag2: float
    """2 / diagonal, for range sensors."""
    tired2: float
    """2 / threshold, for tiredness."""
    since_engaged_max: float

    @classmethod
    def of(cls, cfg: EnvConfig) -> "Params":
        rw, en, n = cfg.rewards, cfg.energy, cfg.n_cats
        bodies = [cfg.cat_body] * n + [cfg.toy_body]
        cat_g = [rw.cat[k] for k in CAT_TERMS]
        toy_g = [rw.toy[k] for k in rw.toy_terms]
        draws = cat_g * n + toy_g
        room = cfg.room
        return cls(
            config=cfg, n_cats=n, agents=cfg.agents, dt=cfg.dt, dt_physics=cfg.dt_physics,
            substeps=cfg.substeps, width=room.width, height=room.height, diagonal=room.diagonal,
            discrete=cfg.action_mode == "discrete", dot=cfg.toy == "dot",
            kinematic=cfg.obs.mode == "kinematic", window=cfg.obs.window,
            radius=tuple(b.radius for b in bodies), v_max=tuple(b.v_max for b in bodies),
            a_max=tuple(b.a_max for b in bodies), mass=tuple(b.mass for b in bodies),
            sedentary_speed=rw.sedentary_speed, proximity_cell=rw.proximity_cell,
            still_rate=en.still_rate, moving_rate=en.moving_rate, near_toy_rate=en.near_toy_rate,
            threshold=en.threshold, facing_cos=math.cos(cfg.facing_angle), approach_speed=cfg.approach_speed,
            engaged_distance=rw.engaged_distance, interested_above=cfg.interested_above,
            abandon_below=cfg.abandon_below, catch_distance=cfg.catch_distance,
            max_turn=cfg.turn_rate * cfg.dt, cat_radius=cfg.cat_body.radius, head_keep_out=cfg.head_keep_out,
            end_on_bump=cfg.end_on_bump, max_cycles=cfg.max_cycles, keep_out=room.keep_out,
            playmeow_rewards=rw.toy_preset == "playmeow", complete_interest=rw.complete_interest,
            session_target_steps=rw.session_target_steps, appropriate=tuple(rw.appropriate_distance),
            cat_terms=CAT_TERMS, toy_terms=rw.toy_terms,
            draw_mean=tuple(g.mean for g in draws), draw_std=tuple(g.std for g in draws),
            sx=2.0 / room.width, sy=2.0 / room.height, inv_diag2=2.0 / room.diagonal,
            tired2=2.0 / en.threshold, since_engaged_max=cfg.obs.since_engaged_max)

    @property
    def n_draws(self) -> int:
        """Gaussian samples one step consumes (one per reward term of every agent)."""
        return len(self.draw_mean)
