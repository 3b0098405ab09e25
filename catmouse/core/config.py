"""Frozen configuration dataclasses for the catmouse environment.

One dataclass per concern (room, bodies, energy, rewards, observations), gathered in
:class:`EnvConfig`. Every field is checked in ``__post_init__``: a bad value raises a
``ValueError`` that names the field and the value. Derived quantities are properties,
never stored twice.

``make_config(**overrides)`` turns the public override names of
``catmouse.env.parallel_env`` into an :class:`EnvConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, is_dataclass, replace
from numbers import Real
from typing import Union

from catmouse.core.layouts import coerce_shapes
from catmouse.core.validate import check_bool as _check_bool
from catmouse.core.validate import check_choice as _check_choice
from catmouse.core.validate import check_instance as _check_instance
from catmouse.core.validate import check_int as _check_int
from catmouse.core.validate import check_real as _check_real
from catmouse.core.validate import fail as _fail
from catmouse.core.validate import is_int, is_real

ACTION_MODES = ("discrete", "continuous")
TOYS = ("mouse", "dot")
OBS_MODES = ("kinematic", "playmeow")
LAYOUTS = ("empty", "living_room", "random")
RENDER_MODES = (None, "rgb_array", "human")


# --------------------------------------------------------------------------- room
@dataclass(frozen=True)
class RoomConfig:
    """The room: a W x H rectangle in metres, origin at the lower-left corner."""

    width: float = 4.0
    """Room width (x extent), metres."""
    height: float = 3.0
    """Room height (y extent), metres."""
    keep_out: tuple = ()
    """Prohibited polygons for the dot (mirrors, glass): tuples of (x, y) vertices, metres."""
    random_count: tuple = (3, 6)
    """`random` layout: inclusive range of the number of furniture pieces."""
    random_size: tuple = (0.3, 1.0)
    """`random` layout: range of box side lengths (m); circles get half of it as radius."""
    max_coverage: float = 0.30
    """`random` layout: the largest fraction of the floor that furniture may cover."""

    def __post_init__(self):
        o = "RoomConfig"
        _check_real(o, "width", self.width, 1.0, 50.0)
        _check_real(o, "height", self.height, 1.0, 50.0)
        _check_real(o, "max_coverage", self.max_coverage, 0.0, 0.6)
        if (not isinstance(self.random_count, tuple) or len(self.random_count) != 2
                or not all(is_int(c) for c in self.random_count)
                or not 0 <= self.random_count[0] <= self.random_count[1] <= 20):
            _fail(o, "random_count", self.random_count, "must be a (min, max) pair of integers, 0 <= "
                  "min <= max <= 20")
        if (not isinstance(self.random_size, tuple) or len(self.random_size) != 2
                or not all(is_real(c) for c in self.random_size)
                or not 0.3 <= self.random_size[0] <= self.random_size[1] <= min(self.width, self.height) / 2):
            _fail(o, "random_size", self.random_size,
                  "must be a (min, max) pair with 0.3 <= min <= max <= half the shorter room side")
        polys = []
        for i, poly in enumerate(self.keep_out):
            try:
                pts = tuple((float(x), float(y)) for x, y in poly)
            except (TypeError, ValueError):
                _fail(o, f"keep_out[{i}]", poly, "must be a sequence of (x, y) vertices")
            if len(pts) < 3 or not all(math.isfinite(c) for p in pts for c in p):
                _fail(o, f"keep_out[{i}]", poly, "needs at least 3 finite vertices")
            polys.append(pts)
        object.__setattr__(self, "keep_out", tuple(polys))

    @property
    def diagonal(self) -> float:
        return math.hypot(self.width, self.height)


# --------------------------------------------------------------------------- bodies
@dataclass(frozen=True)
class BodyConfig:
    """A moving body: a disc driven by an acceleration-limited velocity controller."""

    radius: float
    """Collision radius, metres."""
    v_max: float
    """Top speed, m/s (the action's full scale)."""
    a_max: float
    """Largest acceleration the controller applies, m/s^2."""
    mass: float = 1.0
    """Mass, kg (only matters in contacts between bodies)."""

    def __post_init__(self):
        o = "BodyConfig"
        _check_real(o, "radius", self.radius, 0.005, 1.0)
        _check_real(o, "v_max", self.v_max, 0.0, 20.0, lo_open=True)
        _check_real(o, "a_max", self.a_max, 0.0, 1000.0, lo_open=True)
        _check_real(o, "mass", self.mass, 0.0, 1000.0, lo_open=True)


CAT_BODY = BodyConfig(radius=0.12, v_max=3.0, a_max=12.0, mass=4.0)
MOUSE_BODY = BodyConfig(radius=0.04, v_max=1.5, a_max=6.0, mass=0.2)
DOT_BODY = BodyConfig(radius=0.01, v_max=4.0, a_max=40.0, mass=0.01)


# --------------------------------------------------------------------------- energy
@dataclass(frozen=True)
class EnergyConfig:
    """Cat tiredness (Game of Cat and Mouse).

    The authors' code (Crista2019/Cat_And_mouse) adds +5 a turn while the cat is still, +1 while
    it moves and +0.5 while it is next to the toy, up to a threshold of 50. Here the same
    proportions are rates per second, scaled so that an idle cat tires in 30 s: still 5/3 per s
    (30 s), moving 1/3 per s (150 s), playing next to the toy 1/6 per s (300 s).
    """

    threshold: float = 50.0
    """Tiredness at which the cat is done and the episode terminates (`cat_tired`)."""
    still_rate: float = 5.0 / 3.0
    """Tiredness per second while the cat is sedentary."""
    moving_rate: float = 1.0 / 3.0
    """Tiredness per second while the cat moves and is not next to the toy."""
    near_toy_rate: float = 1.0 / 6.0
    """Tiredness per second while the toy is within proximity (one cell) of the cat."""

    def __post_init__(self):
        o = "EnergyConfig"
        _check_real(o, "threshold", self.threshold, 0.0, 1e6, lo_open=True)
        for name in ("still_rate", "moving_rate", "near_toy_rate"):
            _check_real(o, name, getattr(self, name), 0.0, 1e6)


# --------------------------------------------------------------------------- rewards
@dataclass(frozen=True)
class Gaussian:
    """A reward term drawn from N(mean, std); std 0 makes it deterministic."""

    mean: float
    std: float = 0.0

    def __post_init__(self):
        _check_real("Gaussian", "mean", self.mean)
        _check_real("Gaussian", "std", self.std, 0.0)


CAT_AND_MOUSE_CAT = {"alive": Gaussian(5, 1), "proximity": Gaussian(8, 3), "sedentary": Gaussian(-5, 1),
                     "bump": Gaussian(0, 0)}
CAT_AND_MOUSE_MOUSE = {"alive": Gaussian(1, 0.5), "proximity": Gaussian(5, 2), "sedentary": Gaussian(-10, 5),
                       "bump": Gaussian(-5, 1)}
PLAYMEOW_TOY = {"engaged": Gaussian(0.1), "disengaged": Gaussian(-0.2), "session_complete": Gaussian(0.4),
                "early_end": Gaussian(-0.3), "distance": Gaussian(0.01), "prohibited": Gaussian(-0.1)}

CAT_TERMS = ("alive", "proximity", "sedentary", "bump")
"""The cat's reward terms (Game of Cat and Mouse), and the toy's with the ``cat_and_mouse`` preset."""
TOY_TERMS_CAT_AND_MOUSE = CAT_TERMS
TOY_TERMS_PLAYMEOW = ("engaged", "disengaged", "session_complete", "early_end", "distance", "prohibited")
CATCH_TERM = "catch"
"""An optional toy term, in either preset: per catch event (see ``EnvConfig.catch_distance``)."""


@dataclass(frozen=True)
class RewardConfig:
    """Reward terms per role, each a :class:`Gaussian`.

    ``cat`` uses the Game of Cat and Mouse terms ``alive``, ``proximity``, ``sedentary``, ``bump``.
    ``toy_preset`` picks the toy's terms: ``"cat_and_mouse"`` (the same four keys) or
    ``"playmeow"`` (``engaged``, ``disengaged``, ``session_complete``, ``early_end``, ``distance``,
    ``prohibited``; PlayMeow §IV-D, thresholds from its public simulator). ``distance`` is a rate
    per second of the toy at an appropriate distance; the others are per step or per event.
    The toy's dict may also hold ``catch``: a term per catch event (a cat's paw newly on the toy;
    for a laser dot the session goes on, for a toy mouse the catch ends it). No preset has it:
    without it a catch is only counted (``infos["mouse_0"]["catches"]``) and draws no sample.
    """

    name: str = "cat_and_mouse"
    cat: dict = field(default_factory=lambda: dict(CAT_AND_MOUSE_CAT))
    toy: dict = field(default_factory=lambda: dict(CAT_AND_MOUSE_MOUSE))
    toy_preset: str = "cat_and_mouse"
    proximity_cell: float = 0.4
    """Proximity: the other agent within one cell (Chebyshev distance <= this), metres."""
    sedentary_speed: float = 0.05
    """Below this speed (m/s) an agent is sedentary (also velocity level (0, 0) in discrete mode)."""
    engaged_distance: float = 0.3
    """PlayMeow: within this distance (m) of the toy an interested cat counts as engaged."""
    appropriate_distance: tuple = (0.2, 1.0)
    """PlayMeow: the toy is at an appropriate distance from the cat inside this range (m)."""
    session_target_steps: int = 100
    """PlayMeow: steps of engaged play (with interest above `complete_interest`) that complete a session."""
    complete_interest: float = 0.6
    """PlayMeow: play counts towards completing the session only with interest above this."""

    def __post_init__(self):
        o = "RewardConfig"
        _check_choice(o, "toy_preset", self.toy_preset, ("cat_and_mouse", "playmeow"))
        for role, keys, optional in (("cat", CAT_TERMS, ()), ("toy", self.preset_toy_terms, (CATCH_TERM,))):
            terms = getattr(self, role)
            if not isinstance(terms, dict) or not set(keys) <= set(terms) <= set(keys + optional):
                _fail(o, role, terms, f"must be a dict with exactly the keys {keys}"
                      + (f" (and optionally {optional})" if optional else ""))
            for k, g in terms.items():
                if not isinstance(g, Gaussian):
                    _fail(o, f"{role}[{k!r}]", g, "must be a Gaussian(mean, std)")
        _check_real(o, "proximity_cell", self.proximity_cell, 0.0, 10.0, lo_open=True)
        _check_real(o, "sedentary_speed", self.sedentary_speed, 0.0, 10.0)
        _check_real(o, "engaged_distance", self.engaged_distance, 0.0, 10.0)
        ad = self.appropriate_distance
        if not (isinstance(ad, tuple) and len(ad) == 2 and all(isinstance(a, Real) for a in ad)
                and 0 <= ad[0] <= ad[1]):
            _fail(o, "appropriate_distance", ad, "must be a (min, max) pair with 0 <= min <= max")
        _check_int(o, "session_target_steps", self.session_target_steps, 1)
        _check_real(o, "complete_interest", self.complete_interest, 0.0, 1.0)

    @property
    def preset_toy_terms(self) -> tuple:
        """The toy's terms that its preset requires."""
        return TOY_TERMS_PLAYMEOW if self.toy_preset == "playmeow" else TOY_TERMS_CAT_AND_MOUSE

    @property
    def toy_terms(self) -> tuple:
        """The toy's terms, in order: the preset's, then ``catch`` when given."""
        return self.preset_toy_terms + ((CATCH_TERM,) if CATCH_TERM in self.toy else ())

    @classmethod
    def preset(cls, name: str) -> "RewardConfig":
        if name == "cat_and_mouse":
            return cls()
        if name == "playmeow":
            return cls(name="playmeow", toy=dict(PLAYMEOW_TOY), toy_preset="playmeow")
        if name == "cat_and_mouse_code":
            # The authors' public code: other means, and a bump that ends the mouse's episode
            # (pair it with end_on_bump=True). Kept as a preset so the code can be reproduced.
            return cls(name="cat_and_mouse_code",
                       cat={"alive": Gaussian(1, 1), "proximity": Gaussian(10, 3),
                            "sedentary": Gaussian(-5, 1), "bump": Gaussian(0, 0)},
                       toy={"alive": Gaussian(1, 0.5), "proximity": Gaussian(5, 2),
                            "sedentary": Gaussian(-10, 5), "bump": Gaussian(-20, 1)})
        raise ValueError(f"rewards={name!r}: must be 'cat_and_mouse', 'playmeow', 'cat_and_mouse_code' "
                         "or a RewardConfig")


# --------------------------------------------------------------------------- observations
@dataclass(frozen=True)
class ObsConfig:
    """Observation layout; every feature is scaled to [-1, 1]."""

    mode: str = "kinematic"
    """`kinematic` (positions, velocities, range sensors, tiredness) or `playmeow` (PlayMeow §IV-C)."""
    window: int = 1
    """Number of stacked past observations (PlayMeow uses 10), oldest first."""
    n_rays: int = 8
    """Range sensors per agent in `kinematic` mode, evenly spaced in the room frame from +x."""
    since_engaged_max: float = 10.0
    """Time since the last engagement is clipped at this many seconds before scaling."""

    def __post_init__(self):
        o = "ObsConfig"
        _check_choice(o, "mode", self.mode, OBS_MODES)
        _check_int(o, "window", self.window, 1, 1000)
        _check_int(o, "n_rays", self.n_rays, 8, 8)
        _check_real(o, "since_engaged_max", self.since_engaged_max, 0.0, 1e6, lo_open=True)


# --------------------------------------------------------------------------- the whole env
HEAD_KEEP_OUT = 0.20
"""Metres: the laser dot keeps this far from the centre of a cat's head — in the simulator a
prohibited-zone event (``EnvConfig.head_keep_out``), on the turret a hard limit
(``catmouse.turret.safety.SafetyConfig.keepout_radius``): one radius, so a dot policy trains
with the margin it runs under. Where the head is differs with what is known of the cat: the
simulator puts it ``cat_body.radius`` (0.12 m) ahead of the body's centre; the turret
``head_offset`` (0.15 m) ahead of the tracked point, and widens the zone when the heading is
unknown."""

@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an episode. Build it with :func:`make_config`."""

    action_mode: str = "discrete"
    toy: str = "mouse"
    layout: Union[str, tuple] = "random"
    n_cats: int = 1
    max_cycles: int = 1000
    control_hz: float = 10.0
    physics_hz: float = 50.0
    end_on_bump: bool = False
    turn_taking: bool = False
    render_mode: object = None
    room: RoomConfig = field(default_factory=RoomConfig)
    cat_body: BodyConfig = CAT_BODY
    toy_body: BodyConfig = None  # set from `toy` when None
    energy: EnergyConfig = field(default_factory=EnergyConfig)
    rewards: RewardConfig = field(default_factory=RewardConfig)
    obs: ObsConfig = field(default_factory=ObsConfig)
    catch_distance: float = 0.2
    """Centre distance (m) at which a cat's paw reaches the toy: cat radius + toy radius + reach.
    A toy mouse within it is caught (the episode ends); a laser dot cannot be caught, and a cat
    whose paw newly reaches it is a catch event (``infos["mouse_0"]["catches"]``)."""
    turn_rate: float = 2 * math.pi
    """The cat's largest head turn rate, rad/s."""
    facing_angle: float = math.radians(45)
    """Engagement: the cat faces the toy within this angle (rad) ..."""
    approach_speed: float = 0.2
    """... and closes on it faster than this (m/s)."""
    interested_above: float = 0.3
    """A cat with interest above this counts as interested (PlayMeow's simulator)."""
    abandon_below: float = 0.2
    """A cat whose interest falls below this walks away: the episode ends `abandoned`."""
    head_keep_out: float = HEAD_KEEP_OUT
    """Dot only: a dot within this distance (m) of the cat's head is a prohibited-zone event."""
    spawn_separation: float = 1.0
    """Cat and toy start at least this far apart (m)."""

    def __post_init__(self):
        o = "EnvConfig"
        _check_choice(o, "action_mode", self.action_mode, ACTION_MODES)
        _check_choice(o, "toy", self.toy, TOYS)
        if isinstance(self.layout, str):
            _check_choice(o, "layout", self.layout, LAYOUTS)
        else:
            try:
                shapes = coerce_shapes(self.layout)
            except ValueError as e:
                raise ValueError(f"{o}.layout={self.layout!r}: {e}") from None
            object.__setattr__(self, "layout", shapes)
        _check_int(o, "n_cats", self.n_cats, 1, 8)
        _check_int(o, "max_cycles", self.max_cycles, 1)
        _check_real(o, "control_hz", self.control_hz, 0.5, 100.0)
        _check_real(o, "physics_hz", self.physics_hz, 10.0, 1000.0)
        ratio = self.physics_hz / self.control_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            _fail(o, "physics_hz", self.physics_hz,
                  f"must be a whole multiple of control_hz={self.control_hz}")
        _check_bool(o, "end_on_bump", self.end_on_bump)
        _check_bool(o, "turn_taking", self.turn_taking)
        _check_choice(o, "render_mode", self.render_mode, RENDER_MODES)
        for name, cls in (("room", RoomConfig), ("cat_body", BodyConfig), ("energy", EnergyConfig),
                          ("rewards", RewardConfig), ("obs", ObsConfig)):
            _check_instance(o, name, getattr(self, name), cls)
        if self.toy_body is None:
            object.__setattr__(self, "toy_body", MOUSE_BODY if self.toy == "mouse" else DOT_BODY)
        else:
            _check_instance(o, "toy_body", self.toy_body, BodyConfig)
        _check_real(o, "catch_distance", self.catch_distance, 0.0, 5.0, lo_open=True)
        _check_real(o, "turn_rate", self.turn_rate, 0.0, 1e3, lo_open=True)
        _check_real(o, "facing_angle", self.facing_angle, 0.0, math.pi)
        _check_real(o, "approach_speed", self.approach_speed, 0.0, 20.0)
        _check_real(o, "interested_above", self.interested_above, 0.0, 1.0)
        _check_real(o, "abandon_below", self.abandon_below, 0.0, 1.0)
        _check_real(o, "head_keep_out", self.head_keep_out, 0.0, 5.0)
        _check_real(o, "spawn_separation", self.spawn_separation, 0.0, self.room.diagonal / 2)
        # Tunnelling guard (pymunk integrates before it resolves contacts): no body may move
        # further than its radius plus half the thinnest obstacle (0.3 m / 2) in one physics tick.
        for name, body in (("cat_body", self.cat_body), ("toy_body", self.toy_body)):
            if body.v_max * self.dt_physics > body.radius + 0.15:
                _fail(o, name, body, "v_max * dt_physics exceeds radius + 0.15 m at "
                      f"physics_hz={self.physics_hz}")
        if self.n_cats * 1.0 + 1 > self.room.width * self.room.height:
            _fail(o, "n_cats", self.n_cats, "too many cats for the room")

    # Derived values ---------------------------------------------------------
    @property
    def dt(self) -> float:
        """Seconds per env step (one control period)."""
        return 1.0 / self.control_hz

    @property
    def dt_physics(self) -> float:
        return 1.0 / self.physics_hz

    @property
    def substeps(self) -> int:
        return int(round(self.physics_hz / self.control_hz))

    @property
    def cats(self) -> tuple:
        return tuple(f"cat_{i}" for i in range(self.n_cats))

    @property
    def agents(self) -> tuple:
        return self.cats + ("mouse_0",)


def jsonable(obj):
    """`obj` with dataclasses turned into dicts, tuples into lists and non-finite floats into
    strings: what ``json.dumps`` can write (configs in result folders and session-log sidecars)."""
    if is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: jsonable(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def config_from_jsonable(d: dict) -> EnvConfig:
    """The :class:`EnvConfig` that :func:`jsonable` wrote as `d` (a run's ``config.json``, a
    policy file): ``config_from_jsonable(jsonable(cfg)) == cfg``. A missing or unknown field is a
    ``ValueError`` naming it."""
    def build(cls, doc, where, **nested):
        if not isinstance(doc, dict):
            raise ValueError(f"{where}={doc!r}: must be a dict of {cls.__name__} fields")
        names = {f.name for f in fields(cls)}
        unknown, missing = sorted(set(doc) - names), sorted(names - set(doc))
        if unknown:
            raise ValueError(f"{where}: unknown field {unknown[0]!r} of {cls.__name__}")
        if missing:  # never today's default in place of what was recorded
            raise ValueError(f"{where}: no field {missing[0]!r} of {cls.__name__}")
        kw = {}
        for k, v in doc.items():
            if k in nested:
                v = nested[k](v, f"{where}.{k}")
            elif isinstance(v, list):
                v = _tuples(v)
            kw[k] = v
        return cls(**kw)

    def gaussians(doc, where):
        if not isinstance(doc, dict):
            raise ValueError(f"{where}={doc!r}: must be a dict of reward terms")
        return {k: build(Gaussian, g, f"{where}[{k!r}]") for k, g in doc.items()}

    def layout(v, where):
        if isinstance(v, str):
            return v
        try:
            return tuple(("box", s["x"], s["y"], s["w"], s["h"]) if "w" in s
                         else ("circle", s["x"], s["y"], s["r"])
                         for s in v)
        except (TypeError, KeyError):
            raise ValueError(f"{where}={v!r}: must be a layout name or a list of box/circle dicts") from None

    return build(EnvConfig, d, "env_config", layout=layout,
                 room=lambda v, w: build(RoomConfig, v, w), energy=lambda v, w: build(EnergyConfig, v, w),
                 obs=lambda v, w: build(ObsConfig, v, w), cat_body=lambda v, w: build(BodyConfig, v, w),
                 toy_body=lambda v, w: build(BodyConfig, v, w),
                 rewards=lambda v, w: build(RewardConfig, v, w, cat=gaussians, toy=gaussians))


def _tuples(v):
    """JSON lists back to the tuples they were."""
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v


OVERRIDES = ("action_mode", "toy", "obs_mode", "window", "rewards", "layout", "n_cats", "max_cycles",
             "control_hz", "physics_hz", "render_mode", "end_on_bump", "turn_taking")
"""The public override names of ``parallel_env``; any other `EnvConfig` field is accepted too."""


def make_config(config: EnvConfig | None = None, **overrides) -> EnvConfig:
    """Build an :class:`EnvConfig` from the public override names (see ``catmouse.env``).

    ``obs_mode`` and ``window`` go to :class:`ObsConfig`; ``rewards`` is a preset name or a
    :class:`RewardConfig`; any other :class:`EnvConfig` field may be overridden by name.
    """
    base = config if config is not None else EnvConfig()
    kw = {}
    obs_kw = {}
    known = {f.name for f in fields(EnvConfig)}
    for name, value in overrides.items():
        if name == "obs_mode":
            obs_kw["mode"] = value
        elif name == "window":
            obs_kw["window"] = value
        elif name == "rewards":
            if isinstance(value, str):
                value = RewardConfig.preset(value)
            elif not isinstance(value, RewardConfig):
                raise ValueError(f"rewards={value!r}: must be a preset name or a RewardConfig")
            kw["rewards"] = value
        elif name in known:
            kw[name] = value
        else:
            raise ValueError(f"{name}={value!r}: unknown option; known: {sorted(set(OVERRIDES) | known)}")
    if obs_kw:
        kw["obs"] = replace(base.obs, **obs_kw)
    if "toy" in kw and "toy_body" not in kw and kw["toy"] != base.toy:
        kw["toy_body"] = None
    return replace(base, **kw)
