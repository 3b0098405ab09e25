"""Reference firmware for the turret's microcontroller: MicroPython on an ESP32.

Copy this file to the board as ``main.py`` (e.g. ``mpremote cp main.py :main.py``). It speaks the
host's framed, checksummed protocol (``catmouse/turret/protocol.py``; the small parts are repeated
here because the board cannot import catmouse) on UART 1 and drives:

* the pan and tilt servos with 50 Hz PWM on ``PAN_PIN`` and ``TILT_PIN``;
* the laser through a transistor on ``LASER_PIN`` (add a pull-down resistor so that the laser is
  off while the board boots or resets).

Safety on the board, independent of the host:

* a command watchdog: no valid frame for ``WATCHDOG_MS`` (500 ms) → laser off and servos home,
  until the next valid frame;
* an e-stop latched by an ESTOP frame, cleared only by a RESET frame;
* the chip's hardware watchdog (``machine.WDT``, 2 s): if this loop ever hangs, the chip resets
  and boots with the laser off;
* angles outside ``[ANGLE_MIN, ANGLE_MAX]`` are refused (the frame is dropped, laser off).

Every ``STATUS_MS`` the board sends a STATUS frame (commanded angles, flags, last sequence number).
Under CPython the module only defines its functions (the tests import it with a stub ``machine``).
"""

import struct
import sys

try:
    import time

    ticks_ms = time.ticks_ms
    ticks_diff = time.ticks_diff
except AttributeError:  # CPython (tests)
    import time

    def ticks_ms():
        return int(time.monotonic() * 1000)

    def ticks_diff(a, b):
        return a - b

PAN_PIN = 25
TILT_PIN = 26
LASER_PIN = 27
UART_ID = 1
UART_TX, UART_RX = 17, 16
BAUD = 115200
WATCHDOG_MS = 500
STATUS_MS = 100
HOME = (90.0, 80.0)
ANGLE_MIN, ANGLE_MAX = 0.0, 180.0
MIN_US, MAX_US = 500, 2500

SYNC0, SYNC1 = 0xA5, 0x5A
SET, LASER, HOME_CMD, PING, ESTOP, RESET = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
STATUS = 0x81
LENGTHS = {SET: 5, LASER: 1, HOME_CMD: 0, PING: 0, ESTOP: 0, RESET: 0}
MAX_PAYLOAD = 32


def crc16(data, crc=0xFFFF):
    """CRC-16/CCITT-FALSE, bit by bit (MicroPython's binascii may lack crc_hqx)."""
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def frame(ftype, seq, payload=b""):
    body = bytes((ftype, seq & 0xFF, len(payload))) + payload
    return bytes((SYNC0, SYNC1)) + body + struct.pack(">H", crc16(body))


def pulse_ns(angle):
    return int((MIN_US + (MAX_US - MIN_US) * angle / ANGLE_MAX) * 1000)


class Parser:
    """Byte-at-a-time frame parser; returns (type, seq, payload) for each valid frame."""

    def __init__(self):
        self.buf = bytearray()
        self.errors = 0

    def feed(self, data):
        out = []
        for b in data:
            buf = self.buf
            buf.append(b)
            if len(buf) == 1 and buf[0] != SYNC0:
                buf[:] = b""
            elif len(buf) == 2 and buf[1] != SYNC1:
                buf[:] = b"" if b != SYNC0 else bytes((SYNC0,))
            elif len(buf) == 5:
                ftype, n = buf[2], buf[4]
                if n > MAX_PAYLOAD or LENGTHS.get(ftype, -1) != n:
                    self.errors += 1
                    buf[:] = b""
            elif len(buf) >= 5 and len(buf) == 5 + buf[4] + 2:
                body = bytes(buf[2:-2])
                crc = (buf[-2] << 8) | buf[-1]
                if crc == crc16(body):
                    out.append((buf[2], buf[3], bytes(buf[5:-2])))
                else:
                    self.errors += 1
                buf[:] = b""
        return out


class Turret:
    """The board's state machine, independent of the pins (``out`` does the I/O)."""

    def __init__(self, out, now_ms):
        self.out = out  # object with servo(pan, tilt) and laser(on)
        self.pan, self.tilt = HOME
        self.laser_on = False
        self.estop = False
        self.tripped = False
        self.last_seq = 0
        self.last_frame = now_ms
        out.laser(False)
        out.servo(self.pan, self.tilt)

    def _laser(self, on):
        on = bool(on) and not self.estop and not self.tripped
        self.laser_on = on
        self.out.laser(on)

    def _home(self):
        self._laser(False)
        self.pan, self.tilt = HOME
        self.out.servo(self.pan, self.tilt)

    def handle(self, ftype, seq, payload, now_ms):
        self.last_frame = now_ms
        self.last_seq = seq
        self.tripped = False
        if ftype == SET:
            pan, tilt, laser = struct.unpack(">HHB", payload)
            pan, tilt = pan / 100, tilt / 100
            if not (ANGLE_MIN <= pan <= ANGLE_MAX and ANGLE_MIN <= tilt <= ANGLE_MAX):
                self._laser(False)
                return
            if self.estop:
                return
            self.pan, self.tilt = pan, tilt
            self.out.servo(pan, tilt)
            self._laser(laser)
        elif ftype == LASER:
            self._laser(payload[0] == 1)
        elif ftype == HOME_CMD:
            self._home()
        elif ftype == ESTOP:
            self.estop = True
            self._home()
        elif ftype == RESET:
            self.estop = False

    def tick(self, now_ms):
        """Call often: the command watchdog."""
        if not self.tripped and ticks_diff(now_ms, self.last_frame) > WATCHDOG_MS:
            self.tripped = True
            self._home()

    def status(self):
        flags = (1 if self.laser_on else 0) | (2 if self.tripped else 0) | (4 if self.estop else 0)
        payload = struct.pack(">HHBB", int(round(self.pan * 100)), int(round(self.tilt * 100)),
                              flags, self.last_seq)
        return frame(STATUS, self.last_seq, payload)


def main():  # pragma: no cover - runs on the board
    import machine

    laser_pin = machine.Pin(LASER_PIN, machine.Pin.OUT, value=0)
    pwm_pan = machine.PWM(machine.Pin(PAN_PIN), freq=50)
    pwm_tilt = machine.PWM(machine.Pin(TILT_PIN), freq=50)

    class Out:
        def servo(self, pan, tilt):
            pwm_pan.duty_ns(pulse_ns(pan))
            pwm_tilt.duty_ns(pulse_ns(tilt))

        def laser(self, on):
            laser_pin.value(1 if on else 0)

    uart = machine.UART(UART_ID, baudrate=BAUD, tx=UART_TX, rx=UART_RX, timeout=0)
    wdt = machine.WDT(timeout=2000)
    parser = Parser()
    turret = Turret(Out(), ticks_ms())
    last_status = ticks_ms()
    try:
        while True:
            wdt.feed()
            n = uart.any()
            if n:
                for ftype, seq, payload in parser.feed(uart.read(n)):
                    turret.handle(ftype, seq, payload, ticks_ms())
            now = ticks_ms()
            turret.tick(now)
            if ticks_diff(now, last_status) >= STATUS_MS:
                last_status = now
                uart.write(turret.status())
            time.sleep_ms(2)
    finally:
        laser_pin.value(0)


if sys.implementation.name == "micropython":  # pragma: no cover
    main()
