"""catmouse.core.validate, the one home of the validators: each message names the owner, the
field and the value; the configs, the toys and the baselines' configs use these very functions."""

import math

import numpy as np
import pytest

from catmouse.behaviours.population import check_day
from catmouse.behaviours.stalking import Habituation, StalkingCat, StalkingParams
from catmouse.behaviours.toys import CircleToy, RandomWalkToy, RunAwayToy
from catmouse.core import config, validate
from catmouse.core.validate import (check_bool, check_choice, check_instance, check_int, check_number,
                                    check_real, fail, is_int, is_real, positive_number)


def _msg(fn, *args, **kw):
    with pytest.raises(ValueError) as e:
        fn(*args, **kw)
    return str(e.value)


def test_callers_use_the_one_home():
    from catmouse.behaviours import toys
    assert (config._check_real is check_real and config._check_int is check_int
            and config._fail is validate.fail)
    assert config._check_choice is check_choice and config._check_bool is check_bool
    assert toys._positive is positive_number and toys.is_real is is_real and toys.fail is fail
    from catmouse.behaviours import population, stalking
    assert stalking.is_real is is_real and stalking.check_instance is check_instance
    assert population.is_int is is_int and population.check_choice is check_choice
    assert config.is_int is is_int and config._check_instance is check_instance
    pytest.importorskip("torch")
    from agents import nets, tabular
    assert nets.check_number is check_number and tabular._check is check_number
    assert nets.is_int is is_int and tabular.is_int is is_int


def test_check_real_and_int():
    check_real("C", "x", 0.5, 0.0, 1.0)
    assert _msg(check_real, "C", "x", True) == "C.x=True: must be a real number"
    assert _msg(check_real, "C", "x", math.nan) == "C.x=nan: must be finite"
    assert _msg(check_real, "C", "x", 0.0, 0.0, lo_open=True) == "C.x=0.0: must be > 0.0"
    assert _msg(check_real, "C", "x", 2, hi=1.0) == "C.x=2: must be <= 1.0"
    assert _msg(check_int, "C", "n", 1.0) == "C.n=1.0: must be an integer"
    assert _msg(check_int, "C", "n", 0, lo=1) == "C.n=0: must be >= 1"
    assert _msg(check_choice, "C", "m", "x", ("a", "b")) == "C.m='x': must be one of ('a', 'b')"
    assert _msg(check_bool, "C", "b", 1) == "C.b=1: must be True or False"


def test_check_number():
    check_number("C", "lr", 1.0, 0.0, 1.0, lo_open=True)
    assert _msg(check_number, "C", "lr", 0.0, 0.0, 1.0, lo_open=True) == "C.lr=0.0: must be in (0.0, 1.0]"
    assert _msg(check_number, "C", "lr", 1.0, 0.0, 1.0, hi_open=True) == "C.lr=1.0: must be in [0.0, 1.0)"
    assert _msg(check_number, "C", "n", 2.0, 1, 9, integer=True) == "C.n=2.0: must be an integer"
    assert _msg(check_number, "C", "g", math.nan, 0.0, 1.0) == "C.g=nan: must be a number"
    assert _msg(check_number, "C", "g", "0.5", 0.0, 1.0) == "C.g='0.5': must be a number"


def test_positive_number():
    assert positive_number("T", "speed", 2) == 2.0 and positive_number("T", "p", 0, allow_zero=True) == 0.0
    assert _msg(positive_number, "T", "speed", 0) == "T.speed=0: must be a positive number"
    assert _msg(positive_number, "T", "p", -1.0, allow_zero=True) == "T.p=-1.0: must be a non-negative number"
    # a string or a bool is no number, even where float() would take it
    assert _msg(positive_number, "T", "speed", "2") == "T.speed='2': must be a positive number"
    assert _msg(positive_number, "T", "speed", True) == "T.speed=True: must be a positive number"
    assert _msg(positive_number, "T", "speed", float("inf")) == "T.speed=inf: must be a positive number"
    assert positive_number("T", "speed", np.float32(0.5)) == 0.5


def test_predicates_and_fail():
    assert is_real(0.0) and is_real(np.float32(0.5), 0.0, 1.0) and is_real(3, lo=3)
    assert not is_real(3, lo=3, lo_open=True) and not is_real(1.0, hi=1.0, hi_open=True)
    assert not any(is_real(v) for v in (True, math.nan, math.inf, "1", None, (1.0,)))
    assert is_int(0) and is_int(np.int64(5), lo=1, hi=5) and not is_int(6, hi=5) and not is_int(0, lo=1)
    assert not any(is_int(v) for v in (True, 1.0, "1", None))
    assert _msg(fail, "C", "x", 2, "why") == "C.x=2: why"
    assert _msg(fail, None, "x", 2, "why") == "x=2: why" == _msg(fail, "", "x", 2, "why")
    check_instance("C", "cfg", config.ObsConfig(), config.ObsConfig)
    assert _msg(check_instance, "C", "cfg", {}, config.ObsConfig) == "C.cfg={}: must be a ObsConfig"


@pytest.mark.parametrize("make, message", [
    (lambda: StalkingParams(walk_speed=-1),
     "StalkingParams.walk_speed=-1: must be a finite non-negative number"),
    (lambda: StalkingParams(walk_speed=True),
     "StalkingParams.walk_speed=True: must be a finite non-negative number"),
    (lambda: StalkingParams(prey_speed=(0.1, math.nan)),
     "StalkingParams.prey_speed=(0.1, nan): must be a finite non-negative number"),
    (lambda: StalkingParams(prey_speed=(2.0, 1.0)),
     "StalkingParams.prey_speed=(2.0, 1.0): must be a (min, max) pair, min < max"),
    (lambda: StalkingParams(initial_interest=1.5), "StalkingParams.initial_interest=1.5: must be in [0, 1]"),
    (lambda: StalkingParams(crouch_distance=3.0, stalk_distance=1.0),
     "StalkingParams.crouch_distance=3.0: must not exceed stalk_distance=1.0"),
    (lambda: StalkingParams(pounce_time=0), "StalkingParams.pounce_time=0: must be positive"),
    (lambda: Habituation(rate=0.0), "Habituation.rate=0.0: must be a positive number"),
    (lambda: Habituation(per_motif=1), "Habituation.per_motif=1: must be True or False"),
    (lambda: Habituation().rest(-1), "Habituation.rest(seconds=-1): must be a non-negative number"),
    (lambda: check_day(0, 300.0, "random", True), "sessions=0: must be a positive integer"),
    (lambda: check_day(1, -1, "random", True), "rest_s=-1: must be a non-negative number of seconds"),
    (lambda: check_day(1, 0, "sometimes", True), "draw='sometimes': must be one of ('random', 'cycle')"),
    (lambda: check_day(1, 0, "cycle", 1), "per_motif=1: must be True or False"),
])
def test_the_cats_messages(make, message):
    assert _msg(make) == message


def test_the_cats_accept_numpy_numbers():
    assert StalkingParams(walk_speed=np.float32(0.5)).walk_speed == np.float32(0.5)
    assert check_day(np.int64(3), np.float32(60), "cycle", False) == (3, 60.0, "cycle", False)
    assert Habituation().rebound(np.float64(0.0)) == 0.0


def test_the_cat_and_toy_objects_are_checked():
    cfg = config.make_config()
    assert _msg(StalkingCat, cfg, params={}) == "StalkingCat.params={}: must be a StalkingParams"
    assert _msg(StalkingCat, cfg, habituation=0.5) == "StalkingCat.habituation=0.5: must be a Habituation"
    assert (_msg(RandomWalkToy, cfg, pause_probability=1.5)
            == "RandomWalkToy.pause_probability=1.5: must be in [0, 1]")
    assert _msg(RunAwayToy, cfg, cruise=0) == "RunAwayToy.cruise=0: must be in (0, 1]"
    assert (_msg(RunAwayToy, cfg, keep_away=1.0, alert_distance=0.5)
            == "RunAwayToy.alert_distance=0.5: must exceed keep_away=1.0")
    assert _msg(CircleToy, cfg, centre=(9.0, 1.0)) == "CircleToy.centre=(9.0, 1.0): must lie inside the room"
    assert RandomWalkToy(cfg, pause_probability=np.float32(0.25)).pause_probability == 0.25


def test_the_baselines_messages():
    pytest.importorskip("torch")
    from agents.nets import check_hidden
    from agents.tabular import TabularConfig
    sequence = "must be a non-empty sequence of integers >= 1"
    assert _msg(check_hidden, "P", [64, 0], "relu") == f"P.hidden=[64, 0]: {sequence}"
    assert _msg(check_hidden, "P", (), "relu") == f"P.hidden=(): {sequence}"
    assert (_msg(check_hidden, "P", [8], "gelu")
            == "P.activation='gelu': must be one of ['elu', 'relu', 'tanh']")
    check_hidden("P", (8, 8), "tanh")
    assert _msg(TabularConfig(sectors=0).validate) == "TabularConfig.sectors=0: must be an integer >= 1"
