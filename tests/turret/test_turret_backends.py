"""Servo backends: simulated servos' dynamics, each hardware backend through an injected fake or
mock, the clear failures of the real constructors here, and the serial protocol over loop://."""

import struct

import pytest

from catmouse.turret import protocol
from catmouse.turret.backends import (
    BackendError,
    GpiozeroBackend,
    PigpioBackend,
    SerialBackend,
    ServoKitBackend,
    SimulatedServos,
    check_pulse_width,
    pulse_width_us,
)
from catmouse.turret.runtime import FakeClock


# ---- simulated servos ------------------------------------------------------------------------


def test_sim_servo_speed_is_a_tenth_of_a_second_per_sixty_degrees():
    clock = FakeClock()
    s = SimulatedServos(clock.now, home=(90.0, 80.0))
    s.set_angles(150.0, 80.0)  # latched at the next 50 Hz pulse (t = 0.02 s)
    clock.advance(0.02)
    assert s.angles() == (90.0, 80.0)
    clock.advance(0.05)
    assert s.angles()[0] == pytest.approx(120.0, abs=1e-9)  # 600 deg/s for 0.05 s
    clock.advance(0.05)
    assert s.angles() == (150.0, 80.0)


def test_sim_servo_deadband_and_latching():
    clock = FakeClock()
    s = SimulatedServos(clock.now, home=(90.0, 80.0), deadband=0.5)
    s.set_angles(90.3, 80.0)  # inside the deadband: the servo does not move
    clock.advance(0.2)
    assert s.angles() == (90.0, 80.0)
    s.set_angles(91.0, 80.0)
    clock.advance(0.01)
    s.set_angles(95.0, 80.0)  # only the last command before a pulse counts
    clock.advance(0.01 + 0.1)
    assert s.angles() == (95.0, 80.0)


def test_angle_validation_and_close():
    clock = FakeClock()
    s = SimulatedServos(clock.now)
    with pytest.raises(ValueError, match="pan angle 181.0 is outside 0–180 deg"):
        s.set_angles(181.0, 20.0)
    with pytest.raises(ValueError, match="tilt angle must be a finite number, got nan"):
        s.set_angles(20.0, float("nan"))
    s.laser(True)
    s.close()
    assert s.laser_state is False and s.commanded == (90.0, 80.0)
    with pytest.raises(BackendError, match="after close"):
        s.set_angles(10.0, 10.0)
    s.laser(False)  # turning the laser off is always allowed


def test_pulse_widths():
    assert pulse_width_us(0.0) == 500.0 and pulse_width_us(90.0) == 1500.0 and pulse_width_us(180.0) == 2500.0
    assert check_pulse_width(0) == 0 and check_pulse_width(1500.4) == 1500
    for bad in (499, 2501, 100, -1, float("nan"), True):
        with pytest.raises(ValueError):
            check_pulse_width(bad)


# ---- PCA9685 / ServoKit ------------------------------------------------------------------------


class _FakeServo:
    def __init__(self):
        self.angle = None
        self.actuation_range = 180
        self.pulse_range = None
        self.history = []

    def set_pulse_width_range(self, lo, hi):
        self.pulse_range = (lo, hi)

    def __setattr__(self, k, v):
        if k == "angle" and "history" in self.__dict__:
            self.history.append(v)
        super().__setattr__(k, v)


class _FakeChannel:
    duty_cycle = 0


class _FakeKit:
    def __init__(self):
        self.servo = [_FakeServo() for _ in range(16)]
        self._pca = type("PCA", (), {"channels": [_FakeChannel() for _ in range(16)]})()


def test_servokit_with_an_injected_kit():
    kit = _FakeKit()
    b = ServoKitBackend(0, 1, 2, kit=kit, min_us=600, max_us=2400, actuation_range=180)
    assert kit.servo[0].pulse_range == (600, 2400) and kit.servo[1].actuation_range == 180
    assert kit._pca.channels[2].duty_cycle == 0
    b.set_angles(45.0, 30.0)
    b.laser(True)
    assert (kit.servo[0].angle, kit.servo[1].angle) == (45.0, 30.0)
    assert kit._pca.channels[2].duty_cycle == 0xFFFF
    b.close()
    assert kit._pca.channels[2].duty_cycle == 0
    assert kit.servo[0].history[-2:] == [90.0, None]  # homed, then released


def test_servokit_real_constructor_fails_clearly_here():
    """No PCA9685 here: ``ServoKit(channels=16)`` raises AttributeError from ``board``, which the
    backend turns into one clear line (or, without the library, says how to install it)."""
    with pytest.raises(BackendError, match="servokit: (no PCA9685 board "
                                           "found|adafruit-circuitpython-servokit is not installed)") as e:
        ServoKitBackend()
    assert e.value.__cause__ is None and e.value.__suppress_context__
    try:
        import adafruit_servokit  # noqa: F401
    except Exception:
        return
    assert "I2C" in str(e.value) and "AttributeError" in str(e.value)


def test_servokit_bad_channels():
    with pytest.raises(ValueError, match="channels must be distinct"):
        ServoKitBackend(0, 0, 2, kit=_FakeKit())


# ---- pigpio ------------------------------------------------------------------------------------


class _FakePi:
    def __init__(self, connected=True):
        self.connected = connected
        self.pulses = []
        self.writes = []
        self.modes = {}
        self.stopped = False

    def set_servo_pulsewidth(self, gpio, us):
        self.pulses.append((gpio, us))

    def write(self, gpio, level):
        self.writes.append((gpio, level))

    def set_mode(self, gpio, mode):
        self.modes[gpio] = mode

    def stop(self):
        self.stopped = True


def test_pigpio_with_an_injected_pi():
    pi = _FakePi()
    b = PigpioBackend(17, 18, 27, pi=pi)
    assert pi.modes == {27: 1} and pi.writes == [(27, 0)]
    b.set_angles(0.0, 180.0)
    b.laser(True)
    assert pi.pulses == [(17, 500), (18, 2500)] and pi.writes[-1] == (27, 1)
    b.close()
    assert pi.writes[-1] == (27, 0)
    assert pi.pulses[-4:] == [(17, 1500), (18, 1389), (17, 0), (18, 0)]  # home (90, 80), then pulses off
    assert pi.stopped


def test_pigpio_refuses_out_of_range_pulse_widths():
    pi = _FakePi()
    b = PigpioBackend(pi=pi)
    for bad in (300, 2600, 499.4):
        with pytest.raises(ValueError, match="only 0 \\(off\\) or 500-2500 us"):
            b.set_pulse_width(17, bad)
    assert pi.pulses == []


def test_pigpio_not_connected_fails_clearly():
    with pytest.raises(BackendError, match="not connected to the pigpio daemon at localhost:8888: start it "
                       "with `sudo pigpiod`"):
        PigpioBackend(pi=_FakePi(connected=False))


def test_pigpio_real_constructor_fails_clearly_here(capsys):
    with pytest.raises(BackendError, match="pigpio: (not connected to the pigpio daemon|the pigpio library "
                       "is not installed)"):
        PigpioBackend(port=1)  # nothing listens there
    assert "%%%" not in capsys.readouterr().out  # pigpio's banner is swallowed


# ---- gpiozero (mock pins) ----------------------------------------------------------------------


def test_gpiozero_duty_cycles_with_mock_pwm_pins():
    from gpiozero.pins.mock import MockFactory, MockPWMPin

    factory = MockFactory(pin_class=MockPWMPin)
    b = GpiozeroBackend(17, 18, 27, pin_factory=factory)
    pan, tilt, laser = factory.pin(17), factory.pin(18), factory.pin(27)
    assert laser.state == 0
    b.set_angles(90.0, 0.0)
    assert pan.frequency == 50
    assert pan.state == pytest.approx(1500e-6 / 0.02, abs=1e-12)  # 1.5 ms of a 20 ms frame
    assert tilt.state == pytest.approx(500e-6 / 0.02, abs=1e-12)
    b.set_angles(180.0, 45.0)
    assert pan.state == pytest.approx(2500e-6 / 0.02, abs=1e-12)
    assert tilt.state == pytest.approx(1000e-6 / 0.02, abs=1e-12)
    b.laser(True)
    assert laser.state == 1
    b.close()
    assert laser.state == 0


def test_gpiozero_through_the_environment_variables(monkeypatch):
    from gpiozero import Device

    monkeypatch.setenv("GPIOZERO_PIN_FACTORY", "mock")
    monkeypatch.setenv("GPIOZERO_MOCK_PIN_CLASS", "mockpwmpin")
    old = Device.pin_factory
    Device.pin_factory = None
    try:
        b = GpiozeroBackend(5, 6, 13)
        b.set_angles(45.0, 135.0)
        assert Device.pin_factory.pin(5).state == pytest.approx(1000e-6 / 0.02, abs=1e-12)
        assert Device.pin_factory.pin(6).state == pytest.approx(2000e-6 / 0.02, abs=1e-12)
        b.close()
    finally:
        if Device.pin_factory is not None:
            Device.pin_factory.close()
        Device.pin_factory = old


# ---- serial ------------------------------------------------------------------------------------


def test_crc_test_vector():
    assert protocol.crc16(b"123456789") == 0x29B1


def test_serial_frames_over_loop():
    import serial

    port = serial.serial_for_url("loop://", timeout=0)
    b = SerialBackend(port)
    dec = protocol.FrameDecoder()
    frames = dec.feed(port.read(port.in_waiting))
    assert [(f.type, f.payload) for f in frames] == [(protocol.LASER, b"\x00")]
    b.set_angles(12.34, 56.78)
    b.laser(True)
    b.set_angles(100.0, 45.0)
    frames = dec.feed(port.read(port.in_waiting))
    assert [f.type for f in frames] == [protocol.SET, protocol.LASER, protocol.SET]
    assert protocol.decode_set(frames[0].payload) == (12.34, 56.78, False)
    assert frames[1].payload == b"\x01"
    assert protocol.decode_set(frames[2].payload) == (100.0, 45.0, True)
    assert [f.seq for f in frames] == [2, 3, 4]
    b.close()
    assert not port.is_open


def test_serial_backend_reads_device_status():
    import serial

    port = serial.serial_for_url("loop://", timeout=0)
    b = SerialBackend(port)
    port.read(port.in_waiting)
    port.write(protocol.encode(protocol.STATUS, 9, struct.pack(">HHBB", 9000, 4500, 0b011, 7)))
    b.poll()
    assert b.status == {"pan": 90.0, "tilt": 45.0, "laser_on": True, "watchdog_tripped": True,
                        "estop": False, "seq": 7}


def test_decoder_resyncs_and_rejects_corruption():
    good = protocol.encode_set(1, 10.0, 20.0, True)
    bad = bytearray(protocol.encode_set(2, 30.0, 40.0, True))
    bad[6] ^= 0x40  # flip a payload bit: the CRC no longer matches
    dec = protocol.FrameDecoder()
    stream = b"\x00\xa5noise" + good + bytes(bad) + b"\xa5" + protocol.encode(protocol.PING, 3)
    frames = []
    for i in range(0, len(stream), 3):  # arrives in pieces
        frames += dec.feed(stream[i : i + 3])
    assert [(f.type, f.seq) for f in frames] == [(protocol.SET, 1), (protocol.PING, 3)]
    assert dec.crc_errors == 1


def test_encode_refuses_bad_angles():
    with pytest.raises(ValueError, match="pan angle -1 deg is outside"):
        protocol.encode_set(0, -1, 10, False)


def test_serial_missing_port_fails_clearly():
    with pytest.raises(BackendError, match="serial: cannot open '/dev/does-not-exist'"):
        SerialBackend("/dev/does-not-exist")


# ---- the laser gate --------------------------------------------------------------------------


def test_interlocks_refuse_laser_on_and_write_it_as_off():
    b = SimulatedServos(FakeClock().now)
    writes = []
    b._write_laser = writes.append
    stop = {"why": "estop:api"}
    b.add_interlock("latched", lambda: stop["why"])
    b.laser(True)
    assert writes == [False] and b.laser_state is False
    assert b.laser_refusals == 1 and b.last_refusal == "latched: estop:api"
    stop["why"] = None
    b.laser(True)
    assert writes == [False, True] and b.laser_state is True and b.last_refusal is None
    b.add_interlock("broken", lambda: 1 / 0)  # an interlock that cannot answer refuses
    b.laser(True)
    assert (b.laser_state is False and b.last_refusal == "broken: interlock broken failed: "
            "ZeroDivisionError: division by zero")
    b.remove_interlock("broken")
    b.laser(True)
    assert b.laser_state is True and b.laser_refusals == 2
    b.laser(False)  # laser off is never gated
    assert writes[-1] is False


def test_laser_on_takes_the_lock_unless_the_caller_holds_it():
    import threading

    b = SimulatedServos(FakeClock().now)
    seen = []
    b.add_interlock("probe", lambda: seen.append(b.lock.held()))
    b.laser(True)  # not held by the caller: taken for the check and the write
    with b.lock:
        assert b.lock.held()
        b.laser(True)
        other = []
        t = threading.Thread(target=lambda: other.append((b.lock.held(), b.lock.acquire(blocking=False))))
        t.start()
        t.join()
        assert other == [(False, False)]  # another thread neither holds it nor gets it
    assert seen == [True, True] and not b.lock.locked() and not b.lock.held()


def test_serial_set_frame_carries_the_laser_through_the_gate():
    import serial

    port = serial.serial_for_url("loop://", timeout=0)
    b = SerialBackend(port)
    dec = protocol.FrameDecoder()
    dec.feed(port.read(port.in_waiting))
    b.laser(True)
    latched = ["estop:api"]
    b.add_interlock("latched", lambda: latched[0])
    b.set_angles(100.0, 45.0)  # the latch came after the laser went on: the SET frame has it off
    frames = dec.feed(port.read(port.in_waiting))
    assert protocol.decode_set(frames[-1].payload) == (100.0, 45.0, False) and b.laser_state is False
    b.close()
