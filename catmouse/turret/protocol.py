"""The serial protocol between the host and a turret microcontroller: framed and checksummed.

A frame is::

    0xA5 0x5A | type (u8) | seq (u8) | length (u8) | payload (length bytes) | CRC (u16, big-endian)

The CRC is CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, no reflection, no final
XOR; ``"123456789"`` → ``0x29B1``) over ``type, seq, length, payload``. Angles travel as unsigned
centidegrees (0–27000). The microcontroller (see ``firmware/main.py``, which repeats this small
protocol in MicroPython) acts on every valid frame and has its own watchdog: no valid frame for
500 ms → laser off and servos home.

Host → device:

========  =========  ====================================================
type      name       payload
========  =========  ====================================================
``0x01``  SET        pan u16, tilt u16 (centidegrees), laser u8 (0/1)
``0x02``  LASER      on u8 (0/1)
``0x03``  HOME       (none): laser off, servos home
``0x04``  PING       (none): keeps the watchdog fed
``0x05``  ESTOP      (none): latched on the device until RESET
``0x06``  RESET      (none)
========  =========  ====================================================

Device → host: ``0x81`` STATUS: pan u16, tilt u16, flags u8 (bit 0 laser on, bit 1 watchdog
tripped, bit 2 e-stop latched), last seq u8.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass

__all__ = [
    "SYNC",
    "SET",
    "LASER",
    "HOME",
    "PING",
    "ESTOP",
    "RESET",
    "STATUS",
    "Frame",
    "FrameDecoder",
    "crc16",
    "encode",
    "encode_set",
    "decode_set",
    "decode_status",
    "MAX_PAYLOAD",
]

SYNC = b"\xa5\x5a"
SET, LASER, HOME, PING, ESTOP, RESET = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
STATUS = 0x81
MAX_PAYLOAD = 32
_KNOWN = {SET: 5, LASER: 1, HOME: 0, PING: 0, ESTOP: 0, RESET: 0, STATUS: 6}


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data``."""
    return binascii.crc_hqx(data, 0xFFFF)


@dataclass(frozen=True)
class Frame:
    type: int
    seq: int
    payload: bytes


def encode(ftype: int, seq: int, payload: bytes = b"") -> bytes:
    if not 0 <= ftype <= 255 or not 0 <= seq <= 255:
        raise ValueError(f"frame type and seq must be bytes, got {ftype!r}, {seq!r}")
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    body = bytes((ftype, seq, len(payload))) + payload
    return SYNC + body + struct.pack(">H", crc16(body))


def _centideg(name: str, angle: float) -> int:
    c = round(angle * 100)
    if not 0 <= c <= 27000:
        raise ValueError(f"{name} angle {angle!r} deg is outside 0–270 deg")
    return c


def encode_set(seq: int, pan: float, tilt: float, laser: bool) -> bytes:
    return encode(SET, seq, struct.pack(">HHB", _centideg("pan", pan),
                                        _centideg("tilt", tilt), 1 if laser else 0))


def decode_set(payload: bytes) -> tuple[float, float, bool]:
    pan, tilt, laser = struct.unpack(">HHB", payload)
    return pan / 100, tilt / 100, bool(laser)


def decode_status(payload: bytes) -> dict:
    pan, tilt, flags, seq = struct.unpack(">HHBB", payload)
    return {"pan": pan / 100, "tilt": tilt / 100, "laser_on": bool(flags & 1),
            "watchdog_tripped": bool(flags & 2), "estop": bool(flags & 4), "seq": seq}


class FrameDecoder:
    """Turns a byte stream into frames; resynchronises after noise, drops bad frames and counts them."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.crc_errors = 0
        self.bad_frames = 0

    def feed(self, data: bytes) -> list[Frame]:
        self._buf += data
        out: list[Frame] = []
        buf = self._buf
        while True:
            i = buf.find(SYNC)
            if i < 0:
                del buf[: max(0, len(buf) - 1)]  # keep a possible first sync byte
                break
            if i:
                del buf[:i]
            if len(buf) < 5:
                break
            ftype, seq, n = buf[2], buf[3], buf[4]
            if n > MAX_PAYLOAD or (ftype in _KNOWN and _KNOWN[ftype] != n):
                self.bad_frames += 1
                del buf[:2]
                continue
            end = 5 + n + 2
            if len(buf) < end:
                break
            body = bytes(buf[2 : 5 + n])
            (crc,) = struct.unpack(">H", buf[5 + n : end])
            if crc != crc16(body):
                self.crc_errors += 1
                del buf[:2]
                continue
            if ftype not in _KNOWN:
                self.bad_frames += 1
                del buf[:end]
                continue
            out.append(Frame(ftype, seq, bytes(buf[5 : 5 + n])))
            del buf[:end]
        return out
