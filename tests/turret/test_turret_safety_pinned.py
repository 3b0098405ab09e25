"""Pinned decisions of :meth:`SafetyLayer.step`: a fixed list of inputs and the exact outputs
(angles, laser, target, dot, reasons, home) that the layer gave for them before ``step`` was split
into named stages (issue 23). A refactor must not change any of them; a change of the safety rules
that does must say so by updating ``EXPECTED``.

Every bool, reason and ``None`` is compared exactly, the floats within 1e-9 relative (recorded bit
for bit here; another platform's libm may move one by an ulp). ``outside`` was re-recorded when
the nearest allowed point moved a hair inside the arena margin (a target past a wall had the dot
exactly on the margin, which the beam's round trip put 1e-15 m outside it: the laser went off).
"""
import math
from dataclasses import replace

import pytest

from catmouse.turret.calibration import Arena, FitReport, simulated_calibration
from catmouse.turret.safety import CatFix, SafetyConfig, SafetyLayer, SessionBudget

CAL = simulated_calibration()
TABLE = ((0.4, 1.8), (1.2, 1.8), (1.2, 2.5), (0.4, 2.5))
FIT = FitReport("full", 8, 0.01, 0.02, 0.1, 0.2, floor_error_m=0.06, floor_error_at=(4.0, 3.0), sigma_deg=0.2)
ZONED_FIT = replace(CAL, arena=Arena(4.0, 3.0, (TABLE,)), fit=FIT)


def fix(t, x, y, heading=None, received=None, cid="cat_0"):
    return CatFix(cid, t, x, y, t if received is None else received, heading)


def scenarios():
    """name -> (layer, [(action, kwargs)]): action "step" records a decision; "estop", "reset" act."""
    cat = (3.0, 2.0)

    def ticks(n, target, t0=0.0, cat=cat, heading=None, **kw):
        return [("step", dict(now=t0 + k * 0.02, target=target, fixes=[fix(t0 + k * 0.02, *cat, heading)],
                              **kw))
                for k in range(n)]

    out = {}
    # nominal: large move dark and slew-limited, then on target
    out["nominal"] = (SafetyLayer(CAL), ticks(12, (1.0, 1.5))[::1])
    # the target on the cat's head: nearest allowed point, heading known
    out["keepout"] = (SafetyLayer(CAL, SafetyConfig(max_slew_dps=5000.0, large_move_deg=180.0)),
                      ticks(3, (3.0, 2.1), heading=math.pi / 2))
    # a zone with the calibration's floor error: margins grown
    out["zone_floor_error"] = (SafetyLayer(ZONED_FIT,
                                           SafetyConfig(max_slew_dps=5000.0, large_move_deg=180.0)),
                               ticks(3, (0.8, 1.85), cat=(3.2, 0.8)))
    # below the turret: the pan is held
    out["hold_pan"] = (SafetyLayer(CAL, SafetyConfig(max_slew_dps=5000.0, large_move_deg=180.0)),
                       ticks(2, (2.0, 1.0)) + ticks(2, (2.0, 0.05), t0=0.04))
    # the beam passes over the cat (cat between turret and target), and the sweep across it
    out["beam_over_head"] = (SafetyLayer(CAL, SafetyConfig(max_slew_dps=5000.0, large_move_deg=180.0)),
                             ticks(2, (2.0, 2.2), cat=(2.0, 1.0))
                             + ticks(2, (1.0, 0.6), t0=0.04, cat=(2.0, 1.0))
                             + ticks(2, (3.0, 0.6), t0=0.08, cat=(2.0, 1.0)))
    # out of range, outside the arena
    out["outside"] = (SafetyLayer(CAL, SafetyConfig(max_slew_dps=5000.0, large_move_deg=180.0)),
                      ticks(2, (5.0, 1.0)) + ticks(2, (2.0, 4.5), t0=0.04))
    # watchdog, bad feedback, a non-bool laser request, a clock going back
    lay = SafetyLayer(CAL)
    out["inputs"] = (lay, ticks(2, (1.5, 1.5))
                     + [("step", dict(now=0.04, target=(1.5, 1.5),
                                      fixes=[fix(0.04, *cat)], command_time=-0.6)),
                        ("step", dict(now=0.06, target=(1.5, 1.5),
                                      fixes=[fix(0.06, *cat)], current=("a", 1))),
                        ("step", dict(now=0.08, target=(1.5, 1.5), fixes=[fix(0.08, *cat)], laser="yes")),
                        ("step", dict(now=0.07, target=(1.5, 1.5), fixes=[fix(0.09, *cat, received=0.07)])),
                        ("step", dict(now=0.10, target=None, fixes=[fix(0.10, *cat)])),
                        ("step", dict(now=0.12, target=(1e3, 1.0), fixes=[fix(0.12, *cat)]))])
    # latches: a NaN target, reset; a tracker jump; an e-stop; a lost cat
    out["latches"] = (SafetyLayer(CAL), ticks(2, (1.5, 1.5))
                      + [("step", dict(now=0.04, target=(math.nan, 1.0), fixes=[fix(0.04, *cat)]))]
                      + ticks(1, (1.5, 1.5), t0=0.06) + [("reset", {})] + ticks(1, (1.5, 1.5), t0=0.08)
                      + [("step", dict(now=0.10, target=(1.5, 1.5), fixes=[fix(0.10, 0.5, 0.5)]))]
                      + [("reset", {})] + ticks(1, (1.5, 1.5), t0=0.12, cat=(0.5, 0.5))
                      + [("estop", {})] + ticks(1, (1.5, 1.5), t0=0.14, cat=(0.5, 0.5)) + [("reset", {})]
                      + [("step", dict(now=6.0, target=(1.5, 1.5), fixes=[]))])
    # the session budget: limit, then rest
    out["budget"] = (SafetyLayer(CAL, budget=SessionBudget(limit_s=0.05, rest_s=0.04)),
                     ticks(6, (1.5, 1.5)))
    return out


def decision_tuple(d):
    return (d.pan, d.tilt, d.laser_on, d.target, d.dot, d.reasons, d.home)


def run_all():
    got = {}
    for name, (layer, actions) in scenarios().items():
        rec = []
        for act, kw in actions:
            if act == "step":
                now = kw.pop("now")
                target = kw.pop("target")
                fixes = kw.pop("fixes")
                rec.append(decision_tuple(layer.step(now, target, fixes, **kw)))
            elif act == "estop":
                layer.estop("pinned")
            else:
                layer.reset()
        got[name] = rec
    return got


EXPECTED = {'beam_over_head': [(90.0, 80.0, True, (2.0, 2.2), (1.99, 0.2268237760284442),
                                ('slew_limit',), False),
                    (89.73956374175258,
                     28.953665847575145,
                     False,
                     (2.0, 2.2),
                     (2.0, 2.2),
                     ('beam_blocked',),
                     False),
                    (148.54493019074846,
                     46.333303091045,
                     True,
                     (1.0, 0.6),
                     (1.0000000000000002, 0.5999999999999998),
                     (),
                     False),
                    (148.54493019074846,
                     46.333303091045,
                     True,
                     (1.0, 0.6),
                     (1.0000000000000002, 0.5999999999999998),
                     (),
                     False),
                    (48.544930190748445,
                     46.333303091044996,
                     False,
                     (3.0, 0.6),
                     (2.7645328294742555, 0.8806188464120497),
                     ('slew_limit', 'beam_blocked'),
                     False),
                    (30.472443254895495,
                     46.333303091044996,
                     True,
                     (3.0, 0.6),
                     (3.0, 0.5999999999999999),
                     (),
                     False)],
 'budget': [(90.0, 80.0, False, (1.5, 1.5), (1.99, 0.2268237760284442), ('large_move', 'slew_limit'), False),
            (97.2,
             72.8,
             False,
             (1.5, 1.5),
             (1.9415543017512369, 0.38285804248853295),
             ('large_move', 'slew_limit'),
             False),
            (104.4,
             65.6,
             False,
             (1.5, 1.5),
             (1.8508450787121993, 0.5407093416295282),
             ('large_move', 'slew_limit'),
             False),
            (97.2,
             72.8,
             False,
             None,
             (1.9415543017512369, 0.38285804248853295),
             ('session_limit', 'slew_limit'),
             True),
            (90.0, 80.0, False, None, (1.99, 0.2268237760284442), ('resting', 'slew_limit'), True),
            (97.2,
             72.8,
             False,
             (1.5, 1.5),
             (1.9415543017512369, 0.38285804248853295),
             ('large_move', 'slew_limit'),
             False)],
 'hold_pan': [(90.0, 80.0, True, (2.0, 1.0), (1.99, 0.2268237760284442), ('slew_limit',), False),
              (89.42703265514285, 50.74605557928375, True, (2.0, 1.0), (2.0, 1.0), (), False),
              (89.42703265514287,
               78.93745942390372,
               True,
               (1.9924995000125005, 0.24998750468760936),
               (1.9924995000125005, 0.24998750468760927),
               ('out_of_range', 'hold_pan'),
               False),
              (89.42703265514287,
               78.93745942390372,
               True,
               (1.9924995000125005, 0.24998750468760936),
               (1.9924995000125005, 0.24998750468760927),
               ('out_of_range', 'hold_pan'),
               False)],
 'inputs': [(90.0, 80.0, False, (1.5, 1.5), (1.99, 0.2268237760284442), ('large_move', 'slew_limit'), False),
            (97.2,
             72.8,
             False,
             (1.5, 1.5),
             (1.9415543017512369, 0.38285804248853295),
             ('large_move', 'slew_limit'),
             False),
            (90.0, 80.0, False, None, (1.99, 0.2268237760284442), ('watchdog', 'slew_limit'), True),
            (97.2,
             72.8,
             False,
             (1.5, 1.5),
             (1.9415543017512369, 0.38285804248853295),
             ('invalid_feedback', 'large_move', 'slew_limit'),
             False),
            (104.4,
             65.6,
             False,
             (1.5, 1.5),
             (1.8508450787121993, 0.5407093416295282),
             ('large_move', 'slew_limit', 'invalid_target'),
             False),
            (104.4,
             65.6,
             False,
             (1.5, 1.5),
             (1.8508450787121993, 0.5407093416295282),
             ('invalid_clock', 'large_move', 'slew_limit'),
             False),
            (104.4, 65.6, False, None, (1.8508450787121993, 0.5407093416295282), ('no_target',), False),
            (104.4, 65.6, False, None, (1.8508450787121993, 0.5407093416295282), ('invalid_target',), False)],
 'keepout': [(90.0,
              80.0,
              True,
              (3.0, 1.949999944418335),
              (1.99, 0.2268237760284442),
              ('keepout', 'slew_limit'),
              False),
             (62.588866545567086,
              29.04846818123208,
              True,
              (3.0, 1.949999944418335),
              (3.0, 1.9499999444183347),
              ('keepout',),
              False),
             (62.588866545567086,
              29.04846818123208,
              True,
              (3.0, 1.949999944418335),
              (3.0, 1.9499999444183347),
              ('keepout',),
              False)],
 'latches': [(90.0, 80.0, False, (1.5, 1.5), (1.99, 0.2268237760284442), ('large_move', 'slew_limit'), False),
             (97.2,
              72.8,
              False,
              (1.5, 1.5),
              (1.9415543017512369, 0.38285804248853295),
              ('large_move', 'slew_limit'),
              False),
             (90.0, 80.0, False, None, (1.99, 0.2268237760284442), ('non_finite_input', 'slew_limit'), True),
             (90.0, 80.0, False, None, (1.99, 0.2268237760284442), ('non_finite_input',), True),
             (97.2,
              72.8,
              False,
              (1.5, 1.5),
              (1.9415543017512369, 0.38285804248853295),
              ('large_move', 'slew_limit'),
              False),
             (90.0, 80.0, False, None, (1.99, 0.2268237760284442), ('tracker_jump', 'slew_limit'), True),
             (97.2,
              72.8,
              False,
              (1.5, 1.5),
              (1.9415543017512369, 0.38285804248853295),
              ('large_move', 'slew_limit'),
              False),
             (90.0, 80.0, False, None, (1.99, 0.2268237760284442), ('estop:pinned',), True),
             (90.0, 80.0, False, None, (1.99, 0.2268237760284442), ('cat_unseen', 'cat_lost'), True)],
 'nominal': [(90.0, 80.0, False, (1.0, 1.5), (1.99, 0.2268237760284442), ('large_move', 'slew_limit'), False),
             (97.2,
              72.8,
              False,
              (1.0, 1.5),
              (1.9415543017512369, 0.38285804248853295),
              ('large_move', 'slew_limit'),
              False),
             (104.4,
              65.6,
              False,
              (1.0, 1.5),
              (1.8508450787121993, 0.5407093416295282),
              ('large_move', 'slew_limit'),
              False),
             (111.60000000000001,
              58.39999999999999,
              False,
              (1.0, 1.5),
              (1.7124530082023335, 0.6990960795321159),
              ('large_move', 'slew_limit'),
              False),
             (118.80000000000001,
              51.19999999999999,
              False,
              (1.0, 1.5),
              (1.5171566910787082, 0.8575312223461876),
              ('large_move', 'slew_limit'),
              False),
             (123.37224609472423,
              43.999999999999986,
              True,
              (1.0, 1.5),
              (1.2962260747515075, 1.050275706094082),
              ('slew_limit',),
              False),
             (123.37224609472423,
              36.79999999999999,
              True,
              (1.0, 1.5),
              (1.095511969318249, 1.3549957055696544),
              ('slew_limit',),
              False),
             (123.37224609472423,
              34.04659849472199,
              True,
              (1.0, 1.5),
              (1.0000000000000002, 1.5000000000000007),
              (),
              False),
             (123.37224609472423,
              34.04659849472199,
              True,
              (1.0, 1.5),
              (1.0000000000000002, 1.5000000000000007),
              (),
              False),
             (123.37224609472423,
              34.04659849472199,
              True,
              (1.0, 1.5),
              (1.0000000000000002, 1.5000000000000007),
              (),
              False),
             (123.37224609472423,
              34.04659849472199,
              True,
              (1.0, 1.5),
              (1.0000000000000002, 1.5000000000000007),
              (),
              False),
             (123.37224609472423,
              34.04659849472199,
              True,
              (1.0, 1.5),
              (1.0000000000000002, 1.5000000000000007),
              (),
              False)],
 'outside': [(90.0,
              80.0,
              True,
              (3.949999, 1.0),
              (1.99, 0.2268237760284442),
              ('outside_arena', 'slew_limit'),
              False),
             (26.888242434397704,
              29.048477538691955,
              True,
              (3.949999, 1.0),
              (3.949998999999999, 1.0),
              ('outside_arena',),
              False),
             (89.80577658079132,
              22.4054777428009,
              False,
              (2.0, 2.949999),
              (1.9999999999999996, 2.9499990000000005),
              ('outside_arena', 'beam_blocked'),
              False),
             (89.80577658079132,
              22.4054777428009,
              True,
              (2.0, 2.949999),
              (1.9999999999999996, 2.9499990000000005),
              ('outside_arena',),
              False)],
 'zone_floor_error': [(90.0,
                       80.0,
                       True,
                       (0.8, 1.689999854850769),
                       (1.99, 0.2268237760284442),
                       ('prohibited_zone', 'slew_limit'),
                       False),
                      (125.10057687280796,
                       30.428007118679247,
                       True,
                       (0.8, 1.689999854850769),
                       (0.8, 1.689999854850769),
                       ('prohibited_zone',),
                       False),
                      (125.10057687280796,
                       30.428007118679247,
                       True,
                       (0.8, 1.689999854850769),
                       (0.8, 1.689999854850769),
                       ('prohibited_zone',),
                       False)]}


def same(got, expected) -> bool:
    """Equal, floats within 1e-9 relative (a last-place difference of another libm is not a change
    of decision; every bool, reason and None must be equal)."""
    if isinstance(expected, float) and isinstance(got, float):
        return got == pytest.approx(expected, rel=1e-9, abs=1e-12)
    if isinstance(expected, tuple) and isinstance(got, tuple):
        return len(got) == len(expected) and all(same(g, e) for g, e in zip(got, expected))
    return type(got) is type(expected) and got == expected


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_step_decisions_are_pinned(name):
    got = run_all()[name]
    assert len(got) == len(EXPECTED[name])
    for k, (g, e) in enumerate(zip(got, EXPECTED[name])):
        assert same(g, e), f"{name}, step {k}: {g!r} != {e!r}"
