"""A population of cats, and days of play with one of them (issue 24).

Every cat here is a :class:`~catmouse.behaviours.stalking.StalkingCat` with its own personality:
a :class:`~catmouse.behaviours.stalking.StalkingParams` and the rates of its
:class:`~catmouse.behaviours.stalking.Habituation`. :data:`POPULATION_V0` names 16 of them,
split once into a fixed **train** set (12) and a fixed **held-out** set (4): learners train on
the train cats and are scored on the held-out ones, which they never met. A changed table is a
new version (``POPULATION_V1``); a published one never changes.

The personality axes, their ranges and where the ranges come from (SPEC §3; "popular" = a
non-scientific page, a rough range only; "assumed" = no source, a spread around the default):

| axis | field | range | source |
|---|---|---|---|
| walking speed | ``walk_speed`` | 0.5–0.9 m/s | BMC Vet Res 9:129 (2013) |
| stalking speed | ``stalk_speed`` | 0.2–0.4 m/s | assumed: slower than walking, low and slow (Bradshaw et al. 2012) |
| sprint speed | ``sprint_speed`` | 2.0–3.0 m/s | several m/s indoors (popular), capped at the body's 3 m/s |
| reaction | ``reaction_time`` | 0.10–0.20 s | eye reaction ~125 ms (Baro et al. 1995) |
| crouch and tread | ``crouch_time`` | 0.3–1.0 s | assumed around the default 0.6 s |
| launch | ``launch_time`` | 0.10–0.25 s | ~150 ms from a crouch (Zajac et al. 1981) |
| pounce reach | ``pounce_reach`` | 0.4–0.8 m | a leap of up to ~2 m (popular), at a small toy indoors |
| pounce aim | ``pounce_error`` | 0.08–0.25 m | ~13 % of attempts succeed (Kays & DeWan 2004) |
| rest after a miss | ``recover_time`` | 0.5–2.0 s | assumed |
| initial interest | ``initial_interest`` | 0.6–0.95 | assumed |
| interest gains | ``gain_prey_motion``, ``gain_hiding``, ``gain_stop_and_go`` | 0.04–0.14, 0.05–0.15, 0.02–0.10 | prey-like motion, cover, stop-and-go (practitioners, SPEC §3) |
| interest losses | ``loss_still``, ``loss_predictable``, ``loss_too_fast``, ``loss_toward`` | 0.03–0.08, 0.04–0.14, 0.06–0.14, 0.03–0.10 | ibid.; toward the cat turns play into defence |
| too fast for prey | ``prey_speed[1]`` | 1.2–2.0 m/s | assumed around the default 1.6 |
| attention | ``attention_span`` | 3–8 s | assumed |
| boredom, walk-away | ``walk_away_below`` | 0.22–0.40 | above the env's ``abandon_below`` (0.2) |
| perception noise | ``perception_noise`` | 0–0.08 m | assumed; slowest motion noticed ~1–3 °/s |
| erratic motion | ``erratic`` | 0–0.5 rad | assumed: 0 goes straight, 0.5 meanders |
| habituation rate | ``Habituation.rate`` | 0.015–0.05 /s | three back-to-back sessions leave little play (Hall, Bradshaw & Robinson 2002): here a session holds 10–30 s of engaged play, so two to three of one trick bring its appetite to 0.1–0.5 |
| habituated boredom | ``Habituation.boredom`` | 0.05–0.20 /s | ibid. |
| rest need | ``Habituation.short`` | 0.5–0.85 | how much a 5-minute break restores (ibid.) |

The other fields keep their defaults (``predict_horizon`` must be the same for every cat of a
batch). The env's own tiredness (``EnergyConfig``) is one per env config, the same for every cat.

How the table was drawn (once; the numbers are literal rows below, nothing is drawn at import):
``rng = np.random.default_rng(24)``; each train cat draws every axis uniformly in the central
70 % of its range (``lo + (hi − lo)·U(0.15, 0.85)``), in the order of the table above. Each
held-out cat draws the same way and then takes four *signature* axes to the outer 15 % of their
ranges, beyond every train cat, so it lies outside the train cats' box (and so their convex
hull) on those axes — a generalisation test, not an interpolation:

* **Miso** bores fast: habituation rate and boredom high, walks away early, hates predictable toys.
* **Nox** is old and slow: slow walk and sprint, slow reaction, long rests after a miss.
* **Olive** is jittery: erratic motion, noisy perception, a poor aim, a short attention span.
* **Pip** is a keen kitten: big gains from prey motion, high initial interest, slow to habituate,
  rebounds strongly after a rest.

| name | set | walk | sprint | react s | reach | aim m | init | gain prey | loss pred | walk away | noise m | erratic | hab rate | boredom | rest |
|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|
| Ada | train | 0.652 | 2.55 | 0.150 | 0.705 | 0.116 | 0.853 | 0.105 | 0.111 | 0.269 | 0.048 | 0.229 | 0.0378 | 0.112 | 0.566 |
| Bart | train | 0.760 | 2.21 | 0.148 | 0.627 | 0.142 | 0.732 | 0.106 | 0.112 | 0.310 | 0.024 | 0.392 | 0.0402 | 0.105 | 0.634 |
| Cleo | train | 0.589 | 2.65 | 0.173 | 0.698 | 0.134 | 0.815 | 0.072 | 0.115 | 0.283 | 0.056 | 0.125 | 0.0381 | 0.130 | 0.561 |
| Dora | train | 0.619 | 2.31 | 0.163 | 0.710 | 0.180 | 0.826 | 0.063 | 0.086 | 0.324 | 0.035 | 0.229 | 0.0308 | 0.103 | 0.703 |
| Eli | train | 0.707 | 2.68 | 0.172 | 0.653 | 0.177 | 0.750 | 0.080 | 0.060 | 0.359 | 0.033 | 0.217 | 0.0260 | 0.085 | 0.686 |
| Fig | train | 0.803 | 2.45 | 0.148 | 0.466 | 0.174 | 0.691 | 0.061 | 0.057 | 0.275 | 0.065 | 0.192 | 0.0232 | 0.076 | 0.596 |
| Gus | train | 0.758 | 2.45 | 0.139 | 0.566 | 0.148 | 0.878 | 0.117 | 0.099 | 0.323 | 0.054 | 0.303 | 0.0253 | 0.116 | 0.743 |
| Hazel | train | 0.652 | 2.42 | 0.119 | 0.538 | 0.216 | 0.734 | 0.062 | 0.104 | 0.249 | 0.013 | 0.342 | 0.0404 | 0.104 | 0.692 |
| Iggy | train | 0.600 | 2.74 | 0.165 | 0.640 | 0.220 | 0.881 | 0.082 | 0.081 | 0.357 | 0.021 | 0.409 | 0.0345 | 0.164 | 0.776 |
| Juno | train | 0.794 | 2.22 | 0.120 | 0.527 | 0.111 | 0.776 | 0.070 | 0.115 | 0.272 | 0.058 | 0.408 | 0.0272 | 0.153 | 0.615 |
| Kit | train | 0.828 | 2.22 | 0.159 | 0.715 | 0.183 | 0.803 | 0.064 | 0.092 | 0.319 | 0.041 | 0.261 | 0.0366 | 0.085 | 0.762 |
| Luna | train | 0.646 | 2.47 | 0.179 | 0.739 | 0.130 | 0.655 | 0.058 | 0.058 | 0.292 | 0.014 | 0.303 | 0.0253 | 0.079 | 0.618 |
| Miso | heldout | 0.593 | 2.31 | 0.163 | 0.567 | 0.167 | 0.879 | 0.086 | **0.131** | **0.376** | 0.017 | 0.160 | **0.0450** | **0.190** | 0.558 |
| Nox | heldout | **0.512** | **2.11** | **0.186** | 0.666 | 0.207 | 0.821 | 0.103 | 0.100 | 0.341 | 0.064 | 0.347 | 0.0308 | 0.149 | 0.739 |
| Olive | heldout | 0.734 | 2.21 | 0.138 | 0.512 | **0.230** | 0.802 | 0.104 | 0.066 | 0.277 | **0.075** | **0.475** | 0.0434 | 0.149 | 0.593 |
| Pip | heldout | 0.771 | 2.18 | 0.184 | 0.717 | 0.208 | **0.937** | **0.134** | 0.090 | 0.315 | 0.021 | 0.282 | **0.0164** | 0.128 | **0.818** |

(**bold**: a signature axis, outside the train cats' range; Nox's ``recover_time`` 1.95 s and
Olive's ``attention_span`` 3.26 s are the others.) ``python -m benchmarks.run --help`` points here.

Days of play (:class:`PopulationCat`; its batched twin is
:class:`catmouse.behaviours.batched.BatchPopulationCat`): each episode is one session. At a day's
start the cat draws one of its set's cats with the episode's generator (``draw="random"``; or
``"cycle"``: day d plays cat d mod len(set), the batched world w cat (w + d) mod len(set)) and a
fresh habituation; it plays ``sessions`` sessions, resting ``rest_s`` seconds between two, its
habituation carried over; then the next day starts. Both register as ``"population"``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from catmouse.behaviours.base import ScriptedPolicy
from catmouse.behaviours.stalking import Habituation, StalkingCat, StalkingParams
from catmouse.core.validate import check_bool, check_choice, fail, is_int, is_real

__all__ = ["NamedCat", "Population", "POPULATION_V0", "POPULATIONS", "get_population", "PopulationCat",
           "check_day"]

SETS = ("train", "heldout")

_COLUMNS = ("walk_speed", "stalk_speed", "sprint_speed", "reaction_time", "crouch_time", "launch_time",
            "pounce_reach", "pounce_error", "recover_time", "initial_interest", "gain_prey_motion",
            "gain_hiding", "gain_stop_and_go", "loss_still", "loss_predictable", "loss_too_fast",
            "loss_toward", "prey_speed_max", "attention_span", "walk_away_below", "perception_noise",
            "erratic", "rate", "boredom", "short")
"""The columns of the rows below, after name and set (``rate``, ``boredom``, ``short``: the
cat's :class:`Habituation`; ``prey_speed_max``: ``prey_speed[1]``)."""

_ROWS_V0 = (
    ("Ada", "train", 0.652, 0.287, 2.55, 0.15, 0.681, 0.182, 0.705, 0.116, 1.5, 0.853, 0.105, 0.0937, 0.0848,
     0.0386, 0.111, 0.106, 0.0425, 1.51, 5.07, 0.269, 0.048, 0.229, 0.0378, 0.112, 0.566),
    ("Bart", "train", 0.76, 0.333, 2.21, 0.148, 0.628, 0.219, 0.627, 0.142, 1.65, 0.732, 0.106, 0.0782, 0.044,
     0.0426, 0.112, 0.0827, 0.0535, 1.43, 6.56, 0.31, 0.0237, 0.392, 0.0402, 0.105, 0.634),
    ("Cleo", "train", 0.589, 0.243, 2.65, 0.173, 0.742, 0.149, 0.698, 0.134, 0.994, 0.815, 0.0722, 0.12,
     0.0502, 0.0673, 0.115, 0.105, 0.0834, 1.68, 4.95, 0.283, 0.0557, 0.125, 0.0381, 0.13, 0.561),
    ("Dora", "train", 0.619, 0.3, 2.31, 0.163, 0.765, 0.225, 0.71, 0.18, 1.42, 0.826, 0.0629, 0.0709, 0.0817,
     0.0666, 0.0863, 0.0847, 0.0449, 1.75, 4.84, 0.324, 0.0345, 0.229, 0.0308, 0.103, 0.703),
    ("Eli", "train", 0.707, 0.25, 2.68, 0.172, 0.667, 0.197, 0.653, 0.177, 1.02, 0.75, 0.0796, 0.0909, 0.0562,
     0.0491, 0.0602, 0.0876, 0.0727, 1.53, 6.39, 0.359, 0.0333, 0.217, 0.026, 0.0853, 0.686),
    ("Fig", "train", 0.803, 0.339, 2.45, 0.148, 0.629, 0.18, 0.466, 0.174, 0.974, 0.691, 0.0609, 0.134,
     0.0801, 0.0596, 0.0568, 0.0931, 0.0719, 1.38, 5.85, 0.275, 0.0645, 0.192, 0.0232, 0.0758, 0.596),
    ("Gus", "train", 0.758, 0.252, 2.45, 0.139, 0.859, 0.217, 0.566, 0.148, 1.28, 0.878, 0.117, 0.0756,
     0.0791, 0.0643, 0.099, 0.112, 0.0653, 1.7, 5.8, 0.323, 0.0536, 0.303, 0.0253, 0.116, 0.743),
    ("Hazel", "train", 0.652, 0.283, 2.42, 0.119, 0.635, 0.213, 0.538, 0.216, 1.1, 0.734, 0.0623, 0.0759,
     0.0397, 0.05, 0.104, 0.0864, 0.0546, 1.33, 5.33, 0.249, 0.013, 0.342, 0.0404, 0.104, 0.692),
    ("Iggy", "train", 0.6, 0.351, 2.74, 0.165, 0.556, 0.183, 0.64, 0.22, 0.843, 0.881, 0.0818, 0.113, 0.0377,
     0.0516, 0.0813, 0.128, 0.0427, 1.45, 7.08, 0.357, 0.0206, 0.409, 0.0345, 0.164, 0.776),
    ("Juno", "train", 0.794, 0.301, 2.22, 0.12, 0.735, 0.176, 0.527, 0.111, 0.941, 0.776, 0.07, 0.107, 0.068,
     0.0417, 0.115, 0.12, 0.0851, 1.86, 5.89, 0.272, 0.0584, 0.408, 0.0272, 0.153, 0.615),
    ("Kit", "train", 0.828, 0.334, 2.22, 0.159, 0.826, 0.22, 0.715, 0.183, 1.05, 0.803, 0.0639, 0.0982,
     0.0471, 0.0439, 0.0916, 0.126, 0.0683, 1.39, 5.77, 0.319, 0.0407, 0.261, 0.0366, 0.085, 0.762),
    ("Luna", "train", 0.646, 0.329, 2.47, 0.179, 0.444, 0.211, 0.739, 0.13, 1.46, 0.655, 0.0582, 0.0997,
     0.0692, 0.0424, 0.0582, 0.097, 0.0863, 1.7, 4.35, 0.292, 0.0136, 0.303, 0.0253, 0.0791, 0.618),
    ("Miso", "heldout", 0.593, 0.345, 2.31, 0.163, 0.524, 0.136, 0.567, 0.167, 1.41, 0.879, 0.0857, 0.0919,
     0.0745, 0.0446, 0.131, 0.0872, 0.0552, 1.8, 6.11, 0.376, 0.0169, 0.16, 0.045, 0.19, 0.558),
    ("Nox", "heldout", 0.512, 0.343, 2.11, 0.186, 0.78, 0.127, 0.666, 0.207, 1.95, 0.821, 0.103, 0.0718,
     0.0466, 0.0527, 0.0998, 0.0763, 0.0613, 1.84, 4.99, 0.341, 0.0642, 0.347, 0.0308, 0.149, 0.739),
    ("Olive", "heldout", 0.734, 0.333, 2.21, 0.138, 0.434, 0.201, 0.512, 0.23, 1.15, 0.802, 0.104, 0.0712,
     0.0679, 0.0557, 0.0657, 0.106, 0.055, 1.63, 3.26, 0.277, 0.075, 0.475, 0.0434, 0.149, 0.593),
    ("Pip", "heldout", 0.771, 0.324, 2.18, 0.184, 0.853, 0.166, 0.717, 0.208, 1.16, 0.937, 0.134, 0.0778,
     0.032, 0.0535, 0.0897, 0.124, 0.0617, 1.61, 5.68, 0.315, 0.0209, 0.282, 0.0164, 0.128, 0.818),
)
"""POPULATION_V0's rows: name, set, then :data:`_COLUMNS` (drawn as the module docstring says)."""


@dataclass(frozen=True)
class NamedCat:
    """One cat of a population: its name, its set, its stalking parameters and habituation rates."""

    name: str
    set: str
    """``"train"`` or ``"heldout"``."""
    params: StalkingParams
    habituation: tuple
    """``(rate, boredom, short)`` of its :class:`Habituation` (the time constants are the defaults)."""

    def new_habituation(self, per_motif: bool = True) -> Habituation:
        """A fresh :class:`Habituation` with this cat's rates (the start of a day)."""
        rate, boredom, short = self.habituation
        return Habituation(rate=rate, boredom=boredom, short=short, per_motif=per_motif)

    @classmethod
    def from_row(cls, row) -> "NamedCat":
        name, which, *values = row
        v = dict(zip(_COLUMNS, values))
        hab = (v.pop("rate"), v.pop("boredom"), v.pop("short"))
        v["prey_speed"] = (StalkingParams.prey_speed[0], v.pop("prey_speed_max"))
        return cls(name, which, StalkingParams(**v), hab)


@dataclass(frozen=True)
class Population:
    """A versioned, named set of cats with its fixed train / held-out split."""

    version: str
    cats: tuple

    def __post_init__(self):
        names = [c.name for c in self.cats]
        if len(set(names)) != len(names):
            raise ValueError(f"Population {self.version}: names must be unique, got {names}")
        for c in self.cats:
            if c.set not in SETS:
                raise ValueError(f"Population {self.version}: cat {c.name!r} has set={c.set!r}, "
                                 f"not one of {SETS}")

    def __getitem__(self, name: str) -> NamedCat:
        for c in self.cats:
            if c.name == name:
                return c
        raise ValueError(f"cat {name!r}: not a cat of population {self.version} ({', '.join(self.all)})")

    @property
    def all(self) -> tuple:
        return tuple(c.name for c in self.cats)

    @property
    def train(self) -> tuple:
        return tuple(c.name for c in self.cats if c.set == "train")

    @property
    def heldout(self) -> tuple:
        return tuple(c.name for c in self.cats if c.set == "heldout")

    def names(self, cats) -> tuple:
        """The names `cats` stands for: ``"train"``, ``"heldout"``, ``"all"`` or a list of names
        (ValueError naming an unknown set or cat)."""
        if isinstance(cats, str):
            if cats in ("train", "heldout", "all"):
                return getattr(self, cats)
            raise ValueError(f"cats={cats!r}: must be 'train', 'heldout', 'all' or a list of names of "
                             f"population {self.version}")
        try:
            names = tuple(cats)
        except TypeError:
            raise ValueError(f"cats={cats!r}: must be 'train', 'heldout', 'all' or a list of names") from None
        if not names:
            raise ValueError("cats=[]: name at least one cat")
        for n in names:
            if not isinstance(n, str):
                raise ValueError(f"cats: {n!r} is not a cat's name")
            self[n]
        return names


POPULATION_V0 = Population("v0", tuple(NamedCat.from_row(r) for r in _ROWS_V0))
"""16 cats: 12 train, 4 held-out (the table in the module docstring)."""

POPULATIONS = {"v0": POPULATION_V0}


def get_population(version: str) -> Population:
    """The population `version` (a key of :data:`POPULATIONS`); ValueError naming the known ones."""
    if version not in POPULATIONS:
        raise ValueError(f"population={version!r}: not one of {sorted(POPULATIONS)}")
    return POPULATIONS[version]


DRAWS = ("random", "cycle")


def check_day(sessions, rest_s, draw, per_motif) -> tuple:
    """The day's arguments checked (ValueError naming the bad one): ``(sessions, rest_s, draw,
    per_motif)``."""
    if not is_int(sessions, lo=1):
        fail(None, "sessions", sessions, "must be a positive integer")
    if not is_real(rest_s, lo=0.0):
        fail(None, "rest_s", rest_s, "must be a non-negative number of seconds")
    check_choice(None, "draw", draw, DRAWS)
    check_bool(None, "per_motif", per_motif)
    return int(sessions), float(rest_s), draw, per_motif


class PopulationCat(ScriptedPolicy):
    """A cat of the population playing days of sessions (the module docstring says how).

    ``PopulationCat(config, agent="cat_0", cats="train", sessions=5, rest_s=300, draw="random",
    per_motif=True, population="v0")``; each :meth:`reset` starts the next session. ``cat`` is
    the current :class:`StalkingCat` (its ``habituation`` the day's), ``name`` its name,
    ``day`` and ``session`` count from 0 (-1 before the first reset). ``per_motif``: the
    habituation is per motion motif (:data:`catmouse.behaviours.stalking.MOTIFS`).
    """

    role = "cat"

    def __init__(self, config, agent="cat_0", cats="train", sessions=5, rest_s=300.0, draw="random",
                 per_motif=True, population="v0"):
        super().__init__(config, agent)
        self.population = get_population(population)
        self.names = self.population.names(cats)
        self.sessions, self.rest_s, self.draw, self.per_motif = check_day(sessions, rest_s, draw, per_motif)
        self.cat = None
        self.name = None
        self.day = -1
        self.session = -1
        self._cats = {}  # one StalkingCat per name (its planner is kept from day to day)

    @property
    def interest(self) -> float:
        return 1.0 if self.cat is None else self.cat.interest

    def reset(self, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"PopulationCat.reset(rng={rng!r}): rng must be a numpy Generator")
        self.rng = rng
        self.session += 1
        if self.day < 0 or self.session >= self.sessions:
            self.day += 1
            self.session = 0
            k = int(rng.integers(len(self.names))) if self.draw == "random" else self.day % len(self.names)
            member = self.population[self.names[k]]
            self.name = member.name
            if member.name not in self._cats:
                self._cats[member.name] = StalkingCat(self.config, self.agent, params=member.params)
            self.cat = self._cats[member.name]
            self.cat.habituation = member.new_habituation(self.per_motif)
        else:
            self.cat.habituation.rest(self.rest_s)
        self.cat.reset(rng)

    def act(self, x):
        if self.cat is None:
            raise ValueError("PopulationCat: call reset(rng) before act()")
        return self.cat.act(x)

    def desired_velocity(self, world) -> tuple:
        return self.cat.desired_velocity(world)

    def episode_columns(self) -> dict:
        """The columns this cat adds to an episode's metrics row: which cat, day and session."""
        return {"cat": self.name, "day": self.day, "session": self.session}
