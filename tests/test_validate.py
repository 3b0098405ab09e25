"""catmouse.core.validate, the one home of the validators: each message names the owner, the
field and the value; the configs, the toys and the baselines' configs use these very functions."""

import math

import pytest

from catmouse.core import config, validate
from catmouse.core.validate import (check_bool, check_choice, check_int, check_number, check_real,
                                    positive_number)


def _msg(fn, *args, **kw):
    with pytest.raises(ValueError) as e:
        fn(*args, **kw)
    return str(e.value)


def test_callers_use_the_one_home():
    from catmouse.behaviours import toys
    assert (config._check_real is check_real and config._check_int is check_int
            and config._fail is validate.fail)
    assert config._check_choice is check_choice and config._check_bool is check_bool
    assert toys._positive is positive_number
    pytest.importorskip("torch")
    from agents import nets, tabular
    assert nets.check_number is check_number and tabular._check is check_number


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
