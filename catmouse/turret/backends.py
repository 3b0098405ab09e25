"""Servo backends behind one interface: ``set_angles(pan, tilt)``, ``laser(on)``, ``home()``, ``close()``.

Every backend is a thin class over one library; angles are servo degrees in
``[0, actuation_range]``, mapped linearly onto pulse widths ``[min_us, max_us]``. Each one imports
its library inside its constructor and turns a missing library or device into a
:class:`BackendError` with a message that says what to do, never a stack trace from deep inside.
Tests inject fakes through the ``kit=`` / ``pi=`` / ``pin_factory=`` / ``port=`` arguments.

Every backend has one lock, :attr:`ServoBackend.lock` (a :class:`BackendLock`), that every thread
talking to it holds, and one gate every laser-on write passes: :meth:`ServoBackend.laser` asks the
backend's interlocks (:meth:`ServoBackend.add_interlock`: the runtime's e-stop latch and its late-loop
watchdog) under that lock, and a refused laser-on is written as laser off. So a thread that sets a
latch and then takes the lock knows that no laser-on write can follow once it has the lock.

==============  ====================================================================
``sim``         :class:`SimulatedServos`: speed (0.1 s per 60°), deadband, 50 Hz updates
``servokit``    :class:`ServoKitBackend`: a PCA9685 board through adafruit-circuitpython-servokit
``pigpio``      :class:`PigpioBackend`: Raspberry Pi GPIO through the pigpio daemon
``gpiozero``    :class:`GpiozeroBackend`: ``AngularServo`` + ``DigitalOutputDevice``
``serial``      :class:`SerialBackend`: a microcontroller over pyserial (``protocol.py``)
==============  ====================================================================
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import threading
from typing import Any, Callable

from catmouse.core.extras import install_hint
from catmouse.turret import protocol

__all__ = [
    "BackendError",
    "BackendLock",
    "ServoBackend",
    "SimulatedServos",
    "ServoKitBackend",
    "PigpioBackend",
    "GpiozeroBackend",
    "SerialBackend",
    "pulse_width_us",
    "check_pulse_width",
    "BACKENDS",
]

_INSTALL = f"install the turret extra: {install_hint('turret')}"

log = logging.getLogger("catmouse.turret.backends")


class BackendError(RuntimeError):
    """A backend that cannot run here: its library or its device is missing."""


def pulse_width_us(angle: float, actuation_range: float = 180.0, min_us: float = 500.0,
                   max_us: float = 2500.0) -> float:
    """The pulse width (µs) for a servo angle, linear over the actuation range."""
    return min_us + (max_us - min_us) * angle / actuation_range


def check_pulse_width(us: float) -> int:
    """pigpio's rule: 0 (pulses off) or 500–2500 µs; anything else is a ``ValueError``."""
    if isinstance(us, bool) or not isinstance(us, (int, float)) or not math.isfinite(us):
        raise ValueError(f"pulse width must be a number of microseconds, got {us!r}")
    r = int(round(us))
    if r != 0 and not 500 <= r <= 2500:
        raise ValueError(f"pulse width {us!r} us refused: only 0 (off) or 500-2500 us are allowed")
    return r


class BackendLock:
    """A non-reentrant lock that knows which thread holds it (:meth:`held`).

    Used like :class:`threading.Lock` (``with``, ``acquire(blocking, timeout)``, ``release``,
    ``locked``). It is not reentrant on purpose: a signal handler runs on the main thread between
    two bytecodes, possibly while that thread is inside a backend call, and must not write into the
    middle of it, so it takes the lock with ``acquire(blocking=False)``, which fails then."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._owner: int | None = None

    def acquire(self, blocking: bool = True, timeout: float = -1) -> bool:
        ok = self._lock.acquire(blocking, timeout)
        if ok:
            self._owner = threading.get_ident()
        return ok

    def release(self) -> None:
        self._owner = None
        self._lock.release()

    def locked(self) -> bool:
        return self._lock.locked()

    def held(self) -> bool:
        """Whether the calling thread holds the lock."""
        return self._owner == threading.get_ident() and self._lock.locked()

    def __enter__(self) -> "BackendLock":
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()


class ServoBackend:
    """The interface. Subclasses implement ``_write_angles``, ``_write_laser`` and ``_release``.

    :meth:`laser` is the one place a laser write passes: a laser-on is written only while every
    interlock (:meth:`add_interlock`) allows it, checked under :attr:`lock` (taken here when the
    caller does not hold it); a refused laser-on is written as laser off and counted in
    :attr:`laser_refusals`.

    Args:
        home: (pan, tilt) servo degrees to park at with the laser off.
        actuation_range: the servos' travel (deg) for pulses ``min_us``–``max_us``.
    """

    name = "base"

    def __init__(self, home: tuple[float, float] = (90.0, 80.0), actuation_range: float = 180.0,
                 min_us: float = 500.0, max_us: float = 2500.0) -> None:
        if not (isinstance(actuation_range, (int, float)) and 0 < actuation_range <= 270):
            raise ValueError(f"actuation_range must be in (0, 270] deg, got {actuation_range!r}")
        if not (500 <= min_us < max_us <= 2500):
            raise ValueError("pulse range must satisfy 500 <= min_us < max_us <= 2500, got "
                             f"{min_us!r}, {max_us!r}")
        self.actuation_range = float(actuation_range)
        self.min_us, self.max_us = float(min_us), float(max_us)
        self.home_angles = self._check(*home)
        self.laser_state = False
        self.commanded: tuple[float, float] | None = None
        self.closed = False
        self.lock = BackendLock()
        self._interlocks: dict[str, Callable[[], str | None]] = {}
        self.laser_refusals = 0
        self.last_refusal: str | None = None

    def _check(self, pan: float, tilt: float) -> tuple[float, float]:
        for name, v in (("pan", pan), ("tilt", tilt)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{self.name}: {name} angle must be a finite number, got {v!r}")
            if not 0.0 <= v <= self.actuation_range:
                raise ValueError(f"{self.name}: {name} angle {v!r} is outside "
                                 f"0–{self.actuation_range:g} deg")
        return float(pan), float(tilt)

    def pulse_us(self, angle: float) -> float:
        return pulse_width_us(angle, self.actuation_range, self.min_us, self.max_us)

    # -- the interface ---------------------------------------------------------------------------
    def set_angles(self, pan: float, tilt: float) -> None:
        if self.closed:
            raise BackendError(f"{self.name}: set_angles() after close()")
        pan, tilt = self._check(pan, tilt)
        self._write_angles(pan, tilt)
        self.commanded = (pan, tilt)

    def add_interlock(self, name: str, check: Callable[[], str | None]) -> None:
        """Register ``check``: while it returns a reason (a non-empty string) every laser-on write
        is refused (written as laser off). ``check`` is called under :attr:`lock` on every laser-on
        write; it must be quick and must not take locks. Replaces an interlock of the same name."""
        self._interlocks = {**self._interlocks, name: check}

    def remove_interlock(self, name: str) -> None:
        self._interlocks = {k: v for k, v in self._interlocks.items() if k != name}

    def laser_refused(self) -> str | None:
        """The first interlock's reason to refuse a laser-on now (``None``: allowed)."""
        for name, check in self._interlocks.items():
            try:
                why = check()
            except Exception as e:  # an interlock that cannot answer refuses
                why = f"interlock {name} failed: {type(e).__name__}: {e}"
            if why:
                return f"{name}: {why}"
        return None

    def laser(self, on: bool) -> None:
        """Switch the laser; a laser-on is checked against the interlocks under :attr:`lock`."""
        if self.closed:
            if on:
                raise BackendError(f"{self.name}: laser(True) after close()")
            return
        if not on:
            self._write_laser(False)
            self.laser_state = False
            return
        if self.lock.held():
            self._laser_on_locked()
        else:
            with self.lock:
                self._laser_on_locked()

    def _laser_on_locked(self) -> None:
        why = self.laser_refused()
        if why is not None:
            if why != self.last_refusal:
                log.warning("%s: laser-on refused (%s)", self.name, why)
            self.laser_refusals += 1
            self.last_refusal = why
            self._write_laser(False)
            self.laser_state = False
            return
        self.last_refusal = None
        self._write_laser(True)
        self.laser_state = True

    def home(self) -> None:
        """Laser off, then park the servos."""
        self.laser(False)
        self.set_angles(*self.home_angles)

    def angles(self) -> tuple[float, float] | None:
        """Where the servos are, for backends that know (else ``None``)."""
        return None

    def close(self) -> None:
        """Laser off, servos home, release the hardware. Safe to call twice."""
        if self.closed:
            return
        try:
            self.laser(False)
        finally:
            try:
                self.set_angles(*self.home_angles)
            finally:
                self.closed = True
                self._release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- for subclasses --------------------------------------------------------------------------
    def _write_angles(self, pan: float, tilt: float) -> None:
        raise NotImplementedError

    def _write_laser(self, on: bool) -> None:
        raise NotImplementedError

    def _release(self) -> None:
        pass


class SimulatedServos(ServoBackend):
    """Two hobby servos in simulation, reporting where they really are.

    A command is latched at the next 50 Hz pulse (``update_hz``); a command within ``deadband``
    degrees of the servo's position does not move it; the servo then turns toward the latched
    command at ``speed_dps`` (default 600 °/s: 0.1 s per 60°, an SG90/MG90S class servo).

    Args:
        clock: a callable returning the time in seconds (the runtime's clock).
    """

    name = "sim"

    def __init__(self, clock: Callable[[], float], home: tuple[float, float] = (90.0, 80.0),
                 speed_dps: float = 600.0, deadband: float = 0.3, update_hz: float = 50.0,
                 actuation_range: float = 180.0) -> None:
        super().__init__(home, actuation_range)
        if not (speed_dps > 0 and deadband >= 0 and update_hz > 0):
            raise ValueError(f"SimulatedServos: bad speed/deadband/update rate {speed_dps!r}, {deadband!r}, "
                             f"{update_hz!r}")
        self.clock = clock
        self.speed_dps, self.deadband, self.period = float(speed_dps), float(deadband), 1.0 / update_hz
        self._pos = list(self.home_angles)
        self._goal = list(self.home_angles)
        self._pending: tuple[float, float] | None = None
        self._t = clock()
        self._next_pulse = self._t

    def _move(self, t_to: float) -> None:
        dt = t_to - self._t
        if dt > 0:
            step = self.speed_dps * dt
            for i in range(2):
                err = self._goal[i] - self._pos[i]
                self._pos[i] = self._goal[i] if abs(err) <= step else self._pos[i] + math.copysign(step, err)
            self._t = t_to

    def _advance(self, now: float) -> None:
        while self._next_pulse <= now:
            self._move(self._next_pulse)
            if self._pending is not None:  # a pulse edge latches the last command
                for i in range(2):
                    if abs(self._pending[i] - self._pos[i]) > self.deadband:
                        self._goal[i] = self._pending[i]
                self._pending = None
            self._next_pulse += self.period
        self._move(now)

    def _write_angles(self, pan: float, tilt: float) -> None:
        self._advance(self.clock())
        self._pending = (pan, tilt)
        self._advance(self.clock())

    def _write_laser(self, on: bool) -> None:
        pass

    def angles(self) -> tuple[float, float]:
        self._advance(self.clock())
        return self._pos[0], self._pos[1]


class ServoKitBackend(ServoBackend):
    """A PCA9685 16-channel PWM board (Adafruit Servo HAT/Bonnet/FeatherWing) via ServoKit.

    Args:
        pan_channel, tilt_channel: PCA9685 channels of the servos.
        laser_channel: PCA9685 channel switching the laser (full on / off, through a transistor),
            or ``None`` with ``laser_switch`` given instead.
        laser_switch: an object with ``on()``/``off()`` (e.g. a gpiozero ``DigitalOutputDevice``).
        kit: an existing ``ServoKit`` (tests inject a fake); default ``ServoKit(channels=16,
            address=address)``.
    """

    name = "servokit"

    def __init__(self, pan_channel: int = 0, tilt_channel: int = 1, laser_channel: int | None = 2, *,
                 laser_switch: Any = None, channels: int = 16, address: int = 0x40, kit: Any = None,
                 home: tuple[float, float] = (90.0, 80.0), actuation_range: float = 180.0,
                 min_us: float = 500.0, max_us: float = 2500.0) -> None:
        super().__init__(home, actuation_range, min_us, max_us)
        chans = [c for c in (pan_channel, tilt_channel, laser_channel) if c is not None]
        if len(set(chans)) != len(chans) or not all(isinstance(c, int) and 0 <= c < channels for c in chans):
            raise ValueError(f"servokit: channels must be distinct integers in 0..{channels - 1}, "
                             f"got {chans!r}")
        if laser_channel is None and laser_switch is None:
            raise ValueError("servokit: give laser_channel or laser_switch: the laser must be switchable")
        if kit is None:
            try:
                from adafruit_servokit import ServoKit
            except ImportError as e:
                raise BackendError("servokit: adafruit-circuitpython-servokit is not installed "
                                   f"({e}); {_INSTALL}") from None
            except Exception as e:  # `import board` raises on unknown platforms
                raise BackendError("servokit: the board library cannot run on this machine "
                                   f"({type(e).__name__}: {e})") from None
            try:
                kit = ServoKit(channels=channels, address=address)
            except (AttributeError, NotImplementedError, RuntimeError, OSError, ValueError) as e:
                raise BackendError(
                    f"servokit: no PCA9685 board found: ServoKit(channels={channels}, "
                    f"address={address:#x}) failed with {type(e).__name__}: {e}. Run on a Raspberry Pi (or "
                    "other Blinka board) with I2C enabled (sudo raspi-config -> Interface Options -> I2C) "
                    "and the board wired to SDA/SCL; check it with `i2cdetect -y 1`.") from None
        self.kit = kit
        self.pan_channel, self.tilt_channel, self.laser_channel = pan_channel, tilt_channel, laser_channel
        for ch in (pan_channel, tilt_channel):
            kit.servo[ch].set_pulse_width_range(int(min_us), int(max_us))
            kit.servo[ch].actuation_range = (int(actuation_range) if float(actuation_range).is_integer()
                                             else actuation_range)
        self._laser_switch = laser_switch
        self._laser_pwm = None
        if laser_switch is None:
            pca = getattr(kit, "_pca", None)  # ServoKit exposes no public handle on its PCA9685
            if pca is None:
                raise BackendError("servokit: this ServoKit has no PCA9685 handle for the laser channel; "
                                   "pass laser_switch")
            self._laser_pwm = pca.channels[laser_channel]
        self._write_laser(False)

    def _write_angles(self, pan: float, tilt: float) -> None:
        self.kit.servo[self.pan_channel].angle = pan
        self.kit.servo[self.tilt_channel].angle = tilt

    def _write_laser(self, on: bool) -> None:
        if self._laser_pwm is not None:
            self._laser_pwm.duty_cycle = 0xFFFF if on else 0
        elif on:
            self._laser_switch.on()
        else:
            self._laser_switch.off()

    def _release(self) -> None:
        for ch in (self.pan_channel, self.tilt_channel):
            self.kit.servo[ch].angle = None  # stop the pulses: the servos go limp


class PigpioBackend(ServoBackend):
    """Raspberry Pi GPIO through the pigpio daemon (``sudo pigpiod``): hardware-timed servo pulses.

    Args:
        pan_gpio, tilt_gpio, laser_gpio: Broadcom GPIO numbers.
        host, port: where pigpiod runs.
        pi: an existing ``pigpio.pi`` (tests inject a fake).
    """

    name = "pigpio"

    def __init__(self, pan_gpio: int = 17, tilt_gpio: int = 18, laser_gpio: int = 27, *,
                 host: str = "localhost", port: int = 8888, pi: Any = None,
                 home: tuple[float, float] = (90.0, 80.0), actuation_range: float = 180.0,
                 min_us: float = 500.0, max_us: float = 2500.0) -> None:
        super().__init__(home, actuation_range, min_us, max_us)
        pins = (pan_gpio, tilt_gpio, laser_gpio)
        if len(set(pins)) != 3 or not all(isinstance(p, int) and 0 <= p <= 53 for p in pins):
            raise ValueError(f"pigpio: GPIO numbers must be distinct integers in 0..53, got {pins!r}")
        if pi is None:
            try:
                import pigpio
            except ImportError as e:
                raise BackendError(f"pigpio: the pigpio library is not installed ({e}); {_INSTALL}") from None
            with contextlib.redirect_stdout(io.StringIO()):  # pigpio prints a banner when it cannot connect
                try:
                    pi = pigpio.pi(host, port)
                except Exception as e:
                    raise BackendError(f"pigpio: cannot create a connection to {host}:{port}: {e}") from None
        if not getattr(pi, "connected", False):
            raise BackendError(
                f"pigpio: not connected to the pigpio daemon at {host}:{port}: start it with `sudo pigpiod` "
                "(on the Raspberry Pi that drives the servos)")
        self.pi = pi
        self.pan_gpio, self.tilt_gpio, self.laser_gpio = pan_gpio, tilt_gpio, laser_gpio
        pi.set_mode(laser_gpio, 1)  # pigpio.OUTPUT
        self._write_laser(False)

    def set_pulse_width(self, gpio: int, us: float) -> None:
        """``set_servo_pulsewidth`` with pigpio's rule enforced before anything is sent."""
        self.pi.set_servo_pulsewidth(gpio, check_pulse_width(us))

    def _write_angles(self, pan: float, tilt: float) -> None:
        self.set_pulse_width(self.pan_gpio, self.pulse_us(pan))
        self.set_pulse_width(self.tilt_gpio, self.pulse_us(tilt))

    def _write_laser(self, on: bool) -> None:
        self.pi.write(self.laser_gpio, 1 if on else 0)

    def _release(self) -> None:
        try:
            self.set_pulse_width(self.pan_gpio, 0)
            self.set_pulse_width(self.tilt_gpio, 0)
        finally:
            self.pi.stop()


class GpiozeroBackend(ServoBackend):
    """GPIO through gpiozero: two ``AngularServo`` and a ``DigitalOutputDevice`` for the laser.

    Software-timed PWM unless the pin factory is pigpio; fine for tests (``MockFactory`` with
    ``MockPWMPin``) and light use. ``pin_factory`` defaults to gpiozero's own choice.
    """

    name = "gpiozero"

    def __init__(self, pan_pin: int = 17, tilt_pin: int = 18, laser_pin: int = 27, *, pin_factory: Any = None,
                 home: tuple[float, float] = (90.0, 80.0), actuation_range: float = 180.0,
                 min_us: float = 500.0, max_us: float = 2500.0) -> None:
        super().__init__(home, actuation_range, min_us, max_us)
        pins = (pan_pin, tilt_pin, laser_pin)
        if len(set(pins)) != 3:
            raise ValueError(f"gpiozero: pins must be distinct, got {pins!r}")
        try:
            from gpiozero import AngularServo, DigitalOutputDevice
            from gpiozero.exc import GPIOZeroError
        except ImportError as e:
            raise BackendError(f"gpiozero: the gpiozero library is not installed ({e}); {_INSTALL}") from None
        made = []
        try:
            kw = dict(min_angle=0, max_angle=actuation_range, min_pulse_width=min_us / 1e6,
                      max_pulse_width=max_us / 1e6, frame_width=0.02, initial_angle=None,
                      pin_factory=pin_factory)
            self._laser = DigitalOutputDevice(laser_pin, initial_value=False, pin_factory=pin_factory)
            made.append(self._laser)
            self._pan = AngularServo(pan_pin, **kw)
            made.append(self._pan)
            self._tilt = AngularServo(tilt_pin, **kw)
            made.append(self._tilt)
        except (GPIOZeroError, OSError, RuntimeError, ImportError) as e:
            for dev in made:
                dev.close()
            raise BackendError(
                f"gpiozero: cannot open GPIO pins {pins} ({type(e).__name__}: {e}). On a Raspberry Pi "
                "install a pin library (lgpio or pigpio); elsewhere set "
                "GPIOZERO_PIN_FACTORY=mock to simulate.") from None

    def _write_angles(self, pan: float, tilt: float) -> None:
        self._pan.angle = pan
        self._tilt.angle = tilt

    def _write_laser(self, on: bool) -> None:
        if on:
            self._laser.on()
        else:
            self._laser.off()

    def _release(self) -> None:
        for dev in (self._pan, self._tilt, self._laser):
            dev.close()


class SerialBackend(ServoBackend):
    """A microcontroller (e.g. an ESP32 running ``firmware/main.py``) over a serial line.

    Every command is one framed, checksummed :mod:`~catmouse.turret.protocol` frame; the device's
    own watchdog turns the laser off when frames stop. Status frames from the device are parsed
    by :meth:`poll` (the runtime polls once a tick through :meth:`angles`) into :attr:`status`.

    Args:
        port: a device path or a pyserial URL (``loop://`` in tests), or an open serial object.
        baudrate: line speed.
    """

    name = "serial"

    def __init__(self, port: Any = "/dev/ttyUSB0", baudrate: int = 115200, *,
                 home: tuple[float, float] = (90.0, 80.0), actuation_range: float = 180.0) -> None:
        super().__init__(home, actuation_range)
        if isinstance(port, str):
            try:
                import serial
            except ImportError as e:
                raise BackendError(f"serial: pyserial is not installed ({e}); {_INSTALL}") from None
            try:
                port = serial.serial_for_url(port, baudrate=baudrate, timeout=0, write_timeout=0.05)
            except (serial.SerialException, ValueError, OSError) as e:
                raise BackendError(f"serial: cannot open {port!r} ({e}); check the cable and the port name "
                                   "(ls /dev/ttyUSB* /dev/ttyACM*) and that your user is in the "
                                   "dialout group") from None
        self.ser = port
        self._seq = 0
        self._decoder = protocol.FrameDecoder()
        self.status: dict | None = None
        self.frames_sent = 0
        self._send(protocol.encode(protocol.LASER, self._next_seq(), b"\x00"))

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def _send(self, frame: bytes) -> None:
        self.ser.write(frame)
        self.frames_sent += 1

    def poll(self) -> None:
        """Read whatever the device sent; keep its last STATUS."""
        n = getattr(self.ser, "in_waiting", 0)
        if n:
            for f in self._decoder.feed(self.ser.read(n)):
                if f.type == protocol.STATUS:
                    self.status = protocol.decode_status(f.payload)

    def angles(self) -> None:
        """Polls the device's STATUS (commanded angles and flags, in :attr:`status`); the device
        cannot measure where the servos are, so this returns ``None``."""
        self.poll()
        return None

    def _write_angles(self, pan: float, tilt: float) -> None:
        # a SET frame carries the laser state too: it passes the same interlocks as laser(True)
        if self.laser_state and self.laser_refused() is not None:
            self.laser_state = False
        self._send(protocol.encode_set(self._next_seq(), pan, tilt, self.laser_state))

    def _write_laser(self, on: bool) -> None:
        self._send(protocol.encode(protocol.LASER, self._next_seq(), b"\x01" if on else b"\x00"))

    def ping(self) -> None:
        self._send(protocol.encode(protocol.PING, self._next_seq()))

    def estop(self) -> None:
        self._send(protocol.encode(protocol.ESTOP, self._next_seq()))

    def _release(self) -> None:
        try:
            self._send(protocol.encode(protocol.HOME, self._next_seq()))
            self.ser.flush()
        finally:
            self.ser.close()


BACKENDS = {
    "sim": SimulatedServos,
    "servokit": ServoKitBackend,
    "pigpio": PigpioBackend,
    "gpiozero": GpiozeroBackend,
    "serial": SerialBackend,
}
