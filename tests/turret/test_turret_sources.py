"""Cat sources: UDP JSON and Vive datagrams on loopback, replay of a session log; the firmware's
protocol and watchdog under CPython."""

import importlib.util
import json
import math
import socket
import struct
import time
from pathlib import Path

import pytest

from catmouse.data.sessionlog import SessionLogWriter, standard_columns
from catmouse.turret import protocol
from catmouse.turret.calibration import RoomTransform
from catmouse.turret.sources import ReplaySource, UdpSource, ViveSource, parse_json_fix


def _send(port, payloads):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for p in payloads:
        s.sendto(p, ("127.0.0.1", port))
    s.close()


def _read_all(src, now, n, tries=200):
    out = []
    for _ in range(tries):  # loopback delivery is immediate in practice; poll briefly to be safe
        out += src.read(now)
        if len(out) >= n:
            return out
        time.sleep(0.005)
    return out


def test_udp_json_fixes_and_garbage():
    src = UdpSource(0)
    try:
        _send(src.port, [
            json.dumps({"t": 1.5, "x": 1.0, "y": 2.0}).encode(),
            json.dumps({"t": 1.52, "x": 1.1, "y": 2.0, "id": 1, "heading": 0.5}).encode(),
            b"not json",
            b"[1, 2, 3]",
            json.dumps({"t": 1.0, "x": 1.0}).encode(),
            json.dumps({"t": 1.0, "x": "1", "y": 2}).encode(),
            json.dumps({"t": 1.0, "x": 1, "y": 2, "z": 0}).encode(),
            b'{"t": 1.0, "x": NaN, "y": 2}',
            b"\xff\xfe",
            b"x" * 5000,
        ])
        fixes = _read_all(src, 10.0, 10)
    finally:
        src.close()
    assert len(fixes) == 10
    f0, f1 = fixes[0], fixes[1]
    assert (f0.id, f0.t, f0.x, f0.y, f0.received,
            f0.heading, f0.problem) == ("cat_0", 1.5, 1.0, 2.0, 10.0, None, "")
    assert (f1.id, f1.heading) == ("cat_1", 0.5)
    problems = [f.problem for f in fixes[2:]]
    assert problems[0].startswith("not a JSON datagram")
    assert problems[1] == "JSON datagram is not an object: list"
    assert problems[2] == "missing 'y'"
    assert problems[3] == "'x' is not a number: '1'"
    assert problems[4] == "unknown key 'z' in datagram"
    assert problems[5] == "" and math.isnan(fixes[7].x)  # NaN passes through: the safety layer stops on it
    assert problems[6].startswith("not a JSON datagram")
    assert problems[7] == "datagram of 2049 bytes is too long"  # read with a 2049-byte buffer


def test_parse_json_fix_edge_cases():
    assert parse_json_fix(b'{"t": 1, "x": 1, "y": 1, "id": true}', 0.0).problem == "bad cat id True"
    assert parse_json_fix(b'{"t": 1e999, "x": 1, "y": 1}', 0.0).t == math.inf
    assert parse_json_fix(b'{"t": 1' + b"0" * 400 + b', "x": 1, "y": 1}', 0.0).problem == "'t' is too large"
    assert parse_json_fix(b'{"t": true, "x": 1, "y": 1}', 0.0).problem == "'t' is not a number: True"


def test_vive_datagrams():
    tf = RoomTransform(theta=90.0, tx=2.0, ty=1.0, floor_y=0.0)
    src = ViveSource(0, tf)
    try:
        _send(src.port, [
            struct.pack("d" * 7, 0.5, 0.3, -0.25, 1.0, 0.0, 0.0, 0.0),
            struct.pack("d" * 6, 0.5, 0.3, -0.25, 1.0, 0.0, 0.0),
            struct.pack("d" * 7, 0.5, 0.3, float("nan"), 1.0, 0.0, 0.0, 0.0),
            struct.pack("d" * 7, 0.5, 0.3, -0.25, 0.0, 0.0, 0.0, 0.0),
        ])
        fixes = _read_all(src, 5.0, 4)
    finally:
        src.close()
    ok = fixes[0]
    # (x, -z) = (0.5, 0.25) rotated by 90° → (-0.25, 0.5), plus (2, 1)
    assert (ok.x, ok.y) == pytest.approx((1.75, 1.5), abs=1e-12) and ok.t == 5.0 and ok.problem == ""
    assert fixes[1].problem == "vive datagram of 48 bytes, expected 56"
    assert math.isnan(fixes[2].x) and fixes[2].problem == ""
    assert fixes[3].problem.startswith("tracker reports no valid pose")


def test_vive_needs_a_room_transform():
    with pytest.raises(ValueError, match="no room_transform"):
        ViveSource(0, None)


def test_udp_port_errors():
    with pytest.raises(ValueError, match="UDP port must be an integer"):
        UdpSource(70000)


def _write_log(path, n=100):
    cols = standard_columns(["cat_0", "mouse_0"])
    meta = {"rates": {"physics_hz": 50, "control_hz": 10},
            "room": {"width": 4.0, "height": 3.0, "furniture": []},
            "seed": 0}
    with SessionLogWriter(path, cols, meta) as w:
        for i in range(n):
            row = dict.fromkeys(cols, 0.0)
            row.update(t=i / 50, cat_0_x=1.0 + i * 0.01, cat_0_y=2.0, cat_0_interest=0.5, events="")
            w.write(row)


def test_replay_source(tmp_path):
    _write_log(tmp_path / "s")
    src = ReplaySource(tmp_path / "s.csv")
    f = src.read(100.0)
    assert [(x.id, x.t, x.x, x.y, x.received) for x in f] == [("cat_0", 0.0, 1.0, 2.0, 100.0)]
    assert src.read(100.01) == []  # no new row yet
    f = src.read(100.5)
    assert f[0].t == pytest.approx(0.5) and f[0].x == pytest.approx(1.25)
    assert src.cat_state("cat_0") == {"tiredness": 0.0, "interest": 0.5, "engaged": 0.0}
    assert not src.finished
    src.read(102.0)
    assert src.finished
    with pytest.raises(ValueError, match="has no columns for cat 'cat_3'"):
        ReplaySource(tmp_path / "s.csv", ["cat_3"])


# ---- firmware, run under CPython ----------------------------------------------------------------


@pytest.fixture
def firmware():
    path = Path(__file__).resolve().parents[2] / "catmouse" / "turret" / "firmware" / "main.py"
    spec = importlib.util.spec_from_file_location("turret_firmware_under_test", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # defines functions only: main() runs on MicroPython alone
    return mod


class _Out:
    def __init__(self):
        self.servos, self.lasers = [], []

    def servo(self, pan, tilt):
        self.servos.append((pan, tilt))

    def laser(self, on):
        self.lasers.append(on)


def test_firmware_crc_matches_the_host(firmware):
    for data in (b"", b"123456789", bytes(range(256))):
        assert firmware.crc16(data) == protocol.crc16(data)
    assert firmware.frame(protocol.PING, 3) == protocol.encode(protocol.PING, 3)


def test_firmware_parses_host_frames_and_has_its_own_watchdog(firmware):
    out = _Out()
    tur = firmware.Turret(out, now_ms=0)
    assert out.lasers == [False] and out.servos == [firmware.HOME]
    p = firmware.Parser()
    corrupt = bytearray(protocol.encode_set(2, 10, 10, True))
    corrupt[-1] ^= 1
    stream = (b"junk" + protocol.encode_set(1, 45.5, 30.25, True) + bytes(corrupt)
              + protocol.encode(protocol.PING, 3))
    frames = p.feed(stream)
    assert [f[0] for f in frames] == [protocol.SET, protocol.PING] and p.errors == 1
    for f in frames:
        tur.handle(*f, now_ms=100)
    assert out.servos[-1] == (45.5, 30.25) and out.lasers[-1] is True and tur.laser_on
    tur.tick(500)
    assert tur.laser_on  # 400 ms since the last frame
    tur.tick(601)
    assert not tur.laser_on and out.servos[-1] == firmware.HOME and tur.tripped  # 501 ms: watchdog
    st = protocol.decode_status(protocol.FrameDecoder().feed(tur.status())[0].payload)
    assert st["watchdog_tripped"] and not st["laser_on"] and st["seq"] == 3
    # e-stop latches until RESET
    tur.handle(protocol.ESTOP, 4, b"", 700)
    tur.handle(*p.feed(protocol.encode_set(5, 50, 40, True))[0], now_ms=710)
    assert not tur.laser_on and out.servos[-1] == firmware.HOME
    tur.handle(protocol.RESET, 6, b"", 720)
    tur.handle(*p.feed(protocol.encode_set(7, 50, 40, True))[0], now_ms=730)
    assert tur.laser_on and out.servos[-1] == (50.0, 40.0)
    # out-of-range angles: the frame is refused and the laser goes off
    tur.handle(protocol.SET, 8, struct.pack(">HHB", 20000, 4000, 1), 740)
    assert not tur.laser_on and out.servos[-1] == (50.0, 40.0)
    assert firmware.pulse_ns(90.0) == 1_500_000
