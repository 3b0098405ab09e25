"""The safety layer: limits, keep-outs, zones, watchdog, e-stop, session budget, anomalies.

Property tests (hypothesis) drive it with random poses, targets, cats and garbage input and check
the invariants: commanded angles never leave the limits; with the laser on, the dot is inside the
arena, outside every prohibited polygon and every keep-out disc, and the beam clears every head
sphere; the laser is off in any tick with an invalid input.
"""

import json
import math
from dataclasses import replace

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from catmouse.turret.calibration import Arena, Calibration, FitReport, simulated_calibration
from catmouse.turret.geometry import ServoMap, TurretPose, beam
from catmouse.turret.safety import (
    CatFix,
    SafetyConfig,
    SafetyLayer,
    SessionBudget,
    point_in_polygon,
    segment_sphere_distance,
)

CAL = simulated_calibration()  # pivot (2, 0) at 1.2 m facing +y, arena 4 x 3 m
TABLE = ((0.4, 1.8), (1.2, 1.8), (1.2, 2.5), (0.4, 2.5))
MIRROR = ((3.0, 2.2), (3.8, 2.9), (3.0, 2.9))
ZONED = replace(CAL, arena=Arena(4.0, 3.0, (TABLE, MIRROR)))
DT = 0.02


def fix(t, x, y, cid="cat_0", heading=None, received=None):
    return CatFix(cid, t, x, y, t if received is None else received, heading)


def run(layer, seconds, target, cat=(3.0, 2.0), t0=0.0, **kw):
    d = None
    n = int(round(seconds / DT))
    for k in range(n + 1):
        t = t0 + k * DT
        d = layer.step(t, target, [fix(t, *cat)], **kw)
    return d


# ---- invariants, checked independently of the layer's own code ------------------------------


def check_invariants(cal, cfg, d, cats):
    s = cal.servos
    assert s.pan_min <= d.pan <= s.pan_max and s.tilt_min <= d.tilt <= s.tilt_max
    if not d.laser_on:
        return
    dot = cal.floor_point(d.pan, d.tilt)
    assert dot is not None
    m = cfg.arena_margin
    assert (m - 1e-9 <= dot[0] <= cal.arena.width - m + 1e-9
            and m - 1e-9 <= dot[1] <= cal.arena.height - m + 1e-9)
    for poly in cal.arena.prohibited:
        assert not point_in_polygon(dot[0], dot[1], poly)
    bp, bd = cal.servos.to_beam(d.pan, d.tilt)
    origin, _ = beam(cal.pose, bp, bd)
    for (cx, cy, heading) in cats:
        if heading is None:
            hx, hy, extra = cx, cy, cfg.head_offset
        else:
            hx, hy, extra = (cx + cfg.head_offset * math.cos(heading),
                             cy + cfg.head_offset * math.sin(heading), 0.0)
        assert math.hypot(dot[0] - hx, dot[1] - hy) >= cfg.keepout_radius + extra - 1e-9
        assert segment_sphere_distance(origin, (dot[0], dot[1], 0.0),
                                       (hx, hy, cfg.head_height)) >= cfg.head_radius + extra - 1e-9


coords = st.floats(-0.5, 4.5)
garbage = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e6, -1e9, 1e300, float("nan"), float("inf")]),
)
poses = st.builds(TurretPose, x=st.floats(0.0, 4.0), y=st.sampled_from([0.0, 3.0]),
                  height=st.floats(0.8, 2.0), yaw=st.floats(-180, 180), pitch=st.floats(-10, 10),
                  roll=st.floats(-10, 10), lateral_offset=st.floats(-0.03, 0.03),
                  vertical_offset=st.floats(-0.03, 0.03))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(
    pose=poses,
    zones=st.booleans(),
    cats=st.lists(st.tuples(st.floats(0.2, 3.8), st.floats(0.2, 2.8),
                            st.one_of(st.none(), st.floats(-3.2, 3.2))),
                  min_size=1, max_size=2),
    targets=st.lists(st.tuples(coords, coords), min_size=3, max_size=12),
)
def test_property_valid_inputs_never_break_the_invariants(pose, zones, cats, targets):
    cal = Calibration(pose=pose, servos=ServoMap(pan_zero=90.0, tilt_zero=0.0, pan_min=0.0, pan_max=180.0,
                                                 tilt_min=5.0, tilt_max=88.0, home_pan=90.0, home_tilt=60.0),
                      max_range=3.8, min_range=0.25, arena=ZONED.arena if zones else CAL.arena,
                      fit=FitReport("simulated", 0, 0.0, 0.0, 0.0, 0.0))
    cfg = SafetyConfig()
    ids = [f"cat_{i}" for i in range(len(cats))]
    layer = SafetyLayer(cal, cfg, ids)
    t = 0.0
    for tgt in targets:
        for _ in range(3):  # a few ticks per target so the servos get there
            fixes = [fix(t, x, y, cid, h) for cid, (x, y, h) in zip(ids, cats)]
            d = layer.step(t, tgt, fixes)
            check_invariants(cal, cfg, d, cats)
            t += DT
    assert layer.latched is None


INVALID = ["nan_target", "inf_target", "huge_target", "text_target", "none_target", "nan_fix", "inf_fix",
           "stale_fix_t", "stale_received", "outside_fix", "garbage_fix", "unknown_cat", "stale_command",
           "nan_now", "backwards_now", "laser_not_bool", "nan_feedback", "no_fix_for_a_while"]


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(
    cat=st.tuples(st.floats(0.3, 3.7), st.floats(0.3, 2.7)),
    target=st.tuples(st.floats(0.1, 3.9), st.floats(0.1, 2.9)),
    plan=st.lists(st.one_of(st.none(), st.sampled_from(INVALID)), min_size=4, max_size=25),
    junk=garbage,
)
def test_property_laser_is_off_whenever_an_input_is_invalid(cat, target, plan, junk):
    cfg = SafetyConfig()
    layer = SafetyLayer(ZONED, cfg)
    t = 0.0
    last_fix_t = None
    for kind in plan:
        t += DT
        now, tgt, laser, cmd_t, current = t, target, True, t, None
        fixes = [fix(t, *cat)]
        if kind == "nan_target":
            tgt = (float("nan"), target[1])
        elif kind == "inf_target":
            tgt = (target[0], float("-inf"))
        elif kind == "huge_target":
            tgt = (1e6 if not (isinstance(junk, float) and math.isfinite(junk) and abs(junk) > 200) else junk,
                   1.0)
        elif kind == "text_target":
            tgt = ("1.0", 2.0)
        elif kind == "none_target":
            tgt = None
        elif kind == "nan_fix":
            fixes = [fix(t, float("nan"), cat[1])]
        elif kind == "inf_fix":
            fixes = [fix(t, cat[0], float("inf"))]
        elif kind == "stale_fix_t":
            if last_fix_t is None:
                continue
            fixes = [fix(last_fix_t, *cat, received=t)]
        elif kind == "stale_received":
            fixes = [fix(t, *cat, received=t - 1.0)]
        elif kind == "outside_fix":
            fixes = [fix(t, 50.0, cat[1])]
        elif kind == "garbage_fix":
            fixes = [CatFix("cat_0", math.nan, math.nan, math.nan, t, problem="not a JSON datagram")]
        elif kind == "unknown_cat":
            fixes = [fix(t, *cat), fix(t, *cat, cid="cat_7")]
        elif kind == "stale_command":
            cmd_t = t - 0.6
        elif kind == "nan_now":
            now = float("nan")
        elif kind == "backwards_now":
            now = t - 1.0
        elif kind == "laser_not_bool":
            laser = "yes"
        elif kind == "nan_feedback":
            current = (float("nan"), 40.0)
        elif kind == "no_fix_for_a_while":
            t += 0.3  # longer than fix_fresh_s without a fix
            fixes = []
            now, cmd_t = t, t
        d = layer.step(now, tgt, fixes, laser=laser, command_time=cmd_t, current=current)
        s = ZONED.servos
        assert s.pan_min <= d.pan <= s.pan_max and s.tilt_min <= d.tilt <= s.tilt_max
        if kind is not None:
            assert not d.laser_on, (kind, d)
            assert d.reasons, kind
        else:
            last_fix_t = t
        check_invariants(ZONED, cfg, d, [(cat[0], cat[1], None)])


# ---- examples ----------------------------------------------------------------------------------


def test_nominal_dot_reaches_the_target_exactly():
    layer = SafetyLayer(CAL)
    d = run(layer, 1.0, (1.0, 1.0))
    assert d.laser_on and d.reasons == ()
    assert d.dot == pytest.approx((1.0, 1.0), abs=1e-9)
    # from home: a move larger than large_move_deg (dark), slew-limited; then lit on the target
    assert [i.reason for i in layer.interventions] == ["large_move", "slew_limit"]


def test_keepout_moves_the_dot_to_the_nearest_allowed_point():
    cfg = SafetyConfig()
    layer = SafetyLayer(CAL, cfg)
    d = run(layer, 1.0, (2.1, 1.5), cat=(2.0, 1.5))
    r = cfg.keepout_radius + cfg.head_offset  # heading unknown
    assert "keepout" in d.reasons and d.laser_on
    assert d.target == pytest.approx((2.0 + r, 1.5), abs=1e-4)
    assert math.hypot(d.dot[0] - 2.0, d.dot[1] - 1.5) >= r
    # with the heading known the keep-out is centred on the head, with the plain radius
    layer2 = SafetyLayer(CAL, cfg)
    t = 0.0
    for k in range(60):
        t = k * DT
        d2 = layer2.step(t, (2.0, 1.5), [fix(t, 2.0, 1.5, heading=math.pi)])
    head = (2.0 - cfg.head_offset, 1.5)
    assert math.hypot(d2.target[0] - head[0],
                      d2.target[1] - head[1]) == pytest.approx(cfg.keepout_radius, abs=1e-4)


def test_beam_passes_over_the_cat():
    cfg = SafetyConfig()
    layer = SafetyLayer(CAL, cfg)
    # the cat at (2, 1) sits between the turret at (2, 0) and the target (2, 1.5)
    d = run(layer, 1.0, (2.0, 1.5), cat=(2.0, 1.0))
    assert "beam_over_head" in d.reasons and d.laser_on
    assert d.target != (2.0, 1.5)
    check_invariants(CAL, cfg, d, [(2.0, 1.0, None)])
    # a target far enough behind the cat is fine: the beam clears the head sphere
    d = run(SafetyLayer(CAL, cfg), 1.0, (2.0, 2.2), cat=(2.0, 1.0))
    assert d.reasons == () and d.dot == pytest.approx((2.0, 2.2), abs=1e-9)


def test_prohibited_polygon_and_arena():
    cfg = SafetyConfig()
    d = run(SafetyLayer(ZONED, cfg), 1.0, (0.8, 1.85))  # just inside the table top
    assert "prohibited_zone" in d.reasons and d.laser_on
    assert d.target == pytest.approx((0.8, 1.8 - cfg.zone_margin), abs=1e-4)
    d = run(SafetyLayer(CAL, cfg), 1.5, (5.0, 1.0))
    assert "outside_arena" in d.reasons and d.laser_on  # the dot at the wall, lit
    assert d.target == pytest.approx((4.0 - cfg.arena_margin, 1.0), abs=2e-6)


def test_out_of_range_is_clamped_not_passed_through():
    cal = replace(CAL, max_range=2.0)
    d = run(SafetyLayer(cal), 1.5, (2.0, 2.9), cat=(0.5, 0.5))
    assert "out_of_range" in d.reasons and d.laser_on
    assert math.hypot(d.target[0] - 2.0, d.target[1]) <= 2.0
    assert d.target == pytest.approx((2.0, 2.0), abs=1e-3)


def test_pan_is_held_below_the_turret():
    layer = SafetyLayer(CAL)
    before = run(layer, 1.0, (2.5, 1.0), cat=(0.5, 2.5))
    d = run(layer, 0.5, (2.0, 0.1), cat=(0.5, 2.5), t0=1.02)  # the target passes below the turret
    assert "hold_pan" in d.reasons and d.laser_on
    assert d.pan == pytest.approx(before.pan, abs=1e-9)  # pan held, only the tilt moved
    assert math.hypot(d.target[0] - 2.0, d.target[1] - 0.0) == pytest.approx(CAL.min_range + 1e-4, abs=1e-12)
    assert d.dot == pytest.approx(d.target, abs=1e-9)


def test_no_safe_point_turns_the_laser_off():
    whole = ((-1, -1), (5, -1), (5, 4), (-1, 4))
    cal = replace(CAL, arena=Arena(4.0, 3.0, (whole,)))
    d = run(SafetyLayer(cal), 0.2, (1.0, 1.0))
    assert not d.laser_on and "no_safe_point" in d.reasons


def test_slew_limit():
    cfg = SafetyConfig(max_slew_dps=100.0)
    layer = SafetyLayer(CAL, cfg)
    layer.step(0.0, (2.0, 1.0), [fix(0.0, 3, 2)])
    prev = None
    for k in range(1, 30):
        t = k * DT
        d = layer.step(t, (0.2, 2.8) if k > 5 else (2.0, 1.0), [fix(t, 3, 2)])
        if prev is not None:
            assert abs(d.pan - prev.pan) <= 100.0 * DT + 1e-9 and abs(d.tilt - prev.tilt) <= 100.0 * DT + 1e-9
        prev = d
    assert "slew_limit" in d.reasons


def test_sweep_across_the_cat_blanks_the_laser():
    # the dot jumps from one side of the cat to the other: the beam must not sweep through the head
    layer = SafetyLayer(CAL, SafetyConfig(max_slew_dps=2000.0, large_move_deg=180.0))  # the sweep check alone
    run(layer, 0.5, (1.0, 1.5), cat=(2.0, 1.5))
    blanked = False
    for k in range(30):
        t = 0.52 + k * DT
        d = layer.step(t, (3.0, 1.5), [fix(t, 2.0, 1.5)])
        blanked |= "beam_blocked" in d.reasons and not d.laser_on
        check_invariants(CAL, layer.cfg, d, [(2.0, 1.5, None)])
    assert blanked


def test_watchdog_stale_command_goes_home():
    layer = SafetyLayer(CAL)
    run(layer, 0.5, (1.0, 1.0))
    d = layer.step(0.54, (1.0, 1.0), [fix(0.54, 3.0, 2.0)], command_time=0.02)
    assert not d.laser_on and d.home and "watchdog" in d.reasons
    for k in range(1, 40):
        t = 0.54 + k * DT
        d = layer.step(t, (1.0, 1.0), [fix(t, 3.0, 2.0)], command_time=0.02)
    assert (d.pan, d.tilt) == (CAL.servos.home_pan, CAL.servos.home_tilt)
    d = layer.step(t + DT, (1.0, 1.0), [fix(t + DT, 3.0, 2.0)])  # a fresh command: not latched
    assert "watchdog" not in d.reasons


def test_estop_latches_until_reset():
    layer = SafetyLayer(CAL)
    run(layer, 0.2, (1.0, 1.0))
    layer.estop("key")
    d = run(layer, 2.0, (1.0, 1.0), t0=0.22)
    assert not d.laser_on and d.home and "estop:key" in d.reasons and layer.latched == "estop:key"
    layer.reset()
    d = run(layer, 2.0, (1.0, 1.0), t0=2.24)
    assert d.laser_on and layer.latched is None
    assert [i.reason for i in layer.interventions
            if i.reason in ("estop:key", "reset")] == ["estop:key", "reset"]


def test_tracker_jump_latches():
    layer = SafetyLayer(CAL)
    layer.step(0.0, (1.0, 1.0), [fix(0.0, 1.0, 2.0)])
    layer.step(0.02, (1.0, 1.0), [fix(0.02, 1.005, 2.0), fix(0.021, 1.01, 2.0)])  # noise 1 ms apart: fine
    assert layer.latched is None
    d = layer.step(0.04, (1.0, 1.0), [fix(0.04, 2.0, 2.0)])  # 1 m in 19 ms
    assert layer.latched == "tracker_jump" and not d.laser_on
    d = run(layer, 1.0, (1.0, 1.0), cat=(2.0, 2.0), t0=0.06)
    assert not d.laser_on and "tracker_jump" in d.reasons
    layer.reset()
    d = run(layer, 1.0, (1.0, 1.0), cat=(2.0, 2.0), t0=1.1)
    assert d.laser_on


def test_lost_cat():
    cfg = SafetyConfig()
    layer = SafetyLayer(CAL, cfg)
    run(layer, 0.5, (1.0, 1.0))
    d = layer.step(0.9, (1.0, 1.0), [])  # 0.4 s without a fix: unseen, laser off, not latched
    assert not d.laser_on and "cat_unseen" in d.reasons and layer.latched is None
    d = run(layer, 0.5, (1.0, 1.0), t0=0.92)
    assert d.laser_on
    for k in range(300):  # 6 s without a fix
        d = layer.step(1.5 + k * DT, (1.0, 1.0), [])
    assert layer.latched == "cat_lost" and not d.laser_on
    d = run(layer, 0.5, (1.0, 1.0), t0=7.6)
    assert not d.laser_on


def test_cat_never_seen_is_lost_after_five_seconds():
    layer = SafetyLayer(CAL)
    for k in range(260):
        d = layer.step(k * DT, (1.0, 1.0), [])
    assert not d.laser_on and layer.latched == "cat_lost"


def test_keepout_grows_with_the_age_of_the_fix():
    cfg = SafetyConfig()
    layer = SafetyLayer(CAL, cfg)
    for k in range(10):  # the cat runs at 2 m/s along x
        t = k * DT
        layer.step(t, (1.0, 1.0), [fix(t, 1.0 + 2.0 * t, 2.0)])
    heads = layer._heads(0.18 + 0.1, {})
    assert heads[0].r_floor == pytest.approx(cfg.keepout_radius + cfg.head_offset + 2.0 * 0.1, abs=1e-6)


def test_session_limit_then_rest():
    cfg = SafetyConfig(session_limit_s=2.0, rest_s=1.0)
    layer = SafetyLayer(CAL, cfg)
    states = []
    for k in range(int(4.0 / DT)):
        t = k * DT
        d = layer.step(t, (1.0, 1.0), [fix(t, 3.0, 2.0)])
        states.append((round(t, 2), d.laser_on, d.reasons))
    on = {t for t, laser, _ in states if laser}
    assert 1.9 in on and 2.0 not in on and 2.5 not in on and 3.5 in on
    assert any("session_limit" in r for _, _, r in states) and any("resting" in r for _, _, r in states)


def test_session_budget_survives_restarts(tmp_path):
    wall = [1000.0]
    path = tmp_path / "budget.json"
    b = SessionBudget(10.0, 5.0, path, wall_clock=lambda: wall[0])
    for k in range(8):
        assert b.tick(float(k)) is None
    b.close()
    wall[0] += 2.0  # restarted 2 s later: less than the rest, the session goes on
    b = SessionBudget(10.0, 5.0, path, wall_clock=lambda: wall[0])
    assert b.active_s == pytest.approx(7.0)
    reasons = [b.tick(100.0 + k) for k in range(5)]
    assert reasons[:3] == [None, None, None] and reasons[3] == "session_limit"
    b.close()
    wall[0] += 1.0  # restarted during the rest: it is kept
    b = SessionBudget(10.0, 5.0, path, wall_clock=lambda: wall[0])
    # 4 s of rest were left at close (limit at 103, closed at 104, rest until 108), 1 s has passed
    assert b.tick(0.0) == "resting" and b.tick(2.9) == "resting" and b.tick(3.1) is None
    b.close()
    wall[0] += 60.0  # a long break: a fresh session
    b = SessionBudget(10.0, 5.0, path, wall_clock=lambda: wall[0])
    assert b.active_s == 0.0
    path.write_text("{bad")
    with pytest.raises(ValueError, match="session state file .* is unreadable"):
        SessionBudget(10.0, 5.0, path)


def test_every_intervention_is_recorded_with_its_reason():
    layer = SafetyLayer(ZONED)
    run(layer, 0.5, (0.8, 2.0))  # table
    run(layer, 0.5, (9.0, 1.0), t0=0.52)  # outside the arena
    layer.step(1.1, (float("nan"), 1.0), [fix(1.1, 3.0, 2.0)])
    reasons = [i.reason for i in layer.interventions]
    assert "prohibited_zone" in reasons and "outside_arena" in reasons and "non_finite_input" in reasons
    nf = [i for i in layer.interventions if i.reason == "non_finite_input"][0]
    assert nf.t == pytest.approx(1.1) and "nan" in nf.detail


@pytest.mark.parametrize("kw, match", [
    (dict(keepout_radius=-1.0), "keepout_radius must be > 0"),
    (dict(watchdog_s=float("nan")), "watchdog_s must be a finite number"),
    (dict(max_slew_dps=0.0), "max_slew_dps must be > 0"),
])
def test_config_errors(kw, match):
    with pytest.raises(ValueError, match=match):
        SafetyConfig(**kw)
    with pytest.raises(ValueError, match="unknown field 'nope'"):
        SafetyConfig.from_dict({"nope": 1})


def test_safety_config_file_round_trip():
    cfg = SafetyConfig(keepout_radius=0.3)
    assert SafetyConfig.from_dict(json.loads(json.dumps(cfg.__dict__))) == cfg


# ---- continuous aiming, large moves dark ---------------------------------------------------------


def test_large_move_is_made_with_the_laser_off():
    layer = SafetyLayer(CAL)
    run(layer, 1.0, (1.0, 1.0), cat=(0.4, 0.4))
    want = CAL.angles_for(3.4, 2.6)
    prev = layer._cmd
    dark = 0
    for k in range(1, 60):
        t = 1.0 + k * DT
        d = layer.step(t, (3.4, 2.6), [fix(t, 0.4, 0.4)])
        togo = max(abs(want[0] - prev[0]), abs(want[1] - prev[1]))
        if togo > layer.cfg.large_move_deg:
            assert not d.laser_on and "large_move" in d.reasons
            dark += 1
        prev = (d.pan, d.tilt)
    assert dark >= 3 and d.laser_on and (d.pan, d.tilt) == pytest.approx(want, abs=1e-9)
    assert [i.reason for i in layer.interventions].count("large_move") == 2  # from home, and this move


def test_aiming_near_the_nadir_keeps_the_branch_of_the_current_angles():
    """The pose hypothesis found: the dot of pan 0°, depression 86° lies behind the pan axis, so
    the solution in front of it (the calibration's ``angles_for``) is a half-turn of the pan away.
    The layer keeps the one nearest its last command."""
    pose = TurretPose(x=2.0, y=1.5, height=0.65625, roll=17.0, vertical_offset=-0.048828125)
    servos = ServoMap(pan_zero=45.0, pan_min=0.0, pan_max=270.0, tilt_min=1.0, tilt_max=90.0,
                      home_pan=45.0, home_tilt=80.0)
    cal = Calibration(pose=pose, servos=servos, max_range=3.0, min_range=0.1, arena=Arena(4.0, 3.0),
                      fit=FitReport("simulated", 0, 0.0, 0.0, 0.0, 0.0, floor_error_m=0.0))
    hit = cal.floor_point(45.0, 86.0)
    assert cal.angles_for(*hit)[0] == pytest.approx(225.0, abs=1e-6)  # the other branch
    layer = SafetyLayer(cal)
    for k in range(40):
        t = k * DT
        d = layer.step(t, hit, [fix(t, 0.5, 2.5)])
        assert abs(d.pan - 45.0) < 1e-6  # never sets off for the other branch
    assert d.laser_on and (d.pan, d.tilt) == pytest.approx((45.0, 86.0), abs=1e-7)
    assert d.dot == pytest.approx(hit, abs=1e-9)


def test_estop_and_reset_from_another_thread_fall_between_ticks():
    """A thread latching and resetting as fast as it can while the layer ticks: every decision is
    whole (a latched tick has the laser off and the servos going home; reasons are all strings)."""
    import threading

    layer = SafetyLayer(CAL)
    run(layer, 0.5, (1.0, 1.0))
    stop = threading.Event()

    def toggle():
        while not stop.is_set():
            layer.estop("test")
            layer.reset()

    th = threading.Thread(target=toggle)
    th.start()
    try:
        for k in range(1, 400):
            t = 0.5 + k * DT
            d = layer.step(t, (1.0, 1.0), [fix(t, 3.0, 2.0)])
            assert all(isinstance(r, str) for r in d.reasons)
            if "estop:test" in d.reasons:
                assert not d.laser_on and d.home
    finally:
        stop.set()
        th.join()
    assert {i.reason for i in layer.interventions} >= {"estop:test", "reset"}


def test_margins_grow_by_the_calibrations_promised_floor_error():
    """A dot that lands up to floor_error_m from its aim keeps its margins in the room: the layer
    adds that error to the arena and zone margins and to the head keep-out."""
    cal = simulated_calibration()
    plain = SafetyLayer(cal)
    assert plain.floor_error_m == 0.0
    fit = FitReport("full", 8, 0.01, 0.02, 0.1, 0.2, floor_error_m=0.06,
                    floor_error_at=(4.0, 3.0), sigma_deg=0.2)
    wide = SafetyLayer(replace(cal, fit=fit))
    cfg = wide.cfg
    assert wide.floor_error_m == 0.06
    assert wide.zone_margin == pytest.approx(cfg.zone_margin + 0.06)
    assert wide.keepout_radius == pytest.approx(cfg.keepout_radius + 0.06)
    x, y = cal.pose.x + 0.3, cal.arena.height - 0.08  # 8 cm from a wall, in reach
    assert plain.violation(x, y, []) is None
    assert wide.violation(x, y, []) == "outside_arena"
    assert wide.violation(x, y, [], margins=False) is None  # the sweep check: 6 cm from the wall
    assert wide.violation(x, cal.arena.height - 0.05, [], margins=False) == "outside_arena"
    assert wide.violation(x, cal.arena.height - 0.12, []) is None
