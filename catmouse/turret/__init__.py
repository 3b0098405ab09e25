"""The turret adapter (SPEC §7): drive a real two-servo laser turret with a dot policy, safely.

* :mod:`~catmouse.turret.geometry`: floor point ↔ pan/tilt for a turret at a known pose.
* :mod:`~catmouse.turret.calibration`: the installation (pose, servo map, ranges, arena, tracker
  transform), least-squares fits, JSON.
* :mod:`~catmouse.turret.safety`: the safety layer below the policy.
* :mod:`~catmouse.turret.backends`: simulated servos, PCA9685 (ServoKit), pigpio, gpiozero, serial.
* :mod:`~catmouse.turret.protocol`: the framed serial protocol (``firmware/main.py`` is the ESP32 side).
* :mod:`~catmouse.turret.sources`: cat positions from a replay, UDP JSON or Vive trackers;
  :mod:`~catmouse.turret.sim_source`: from the simulator.
* :mod:`~catmouse.turret.policies`: the policy interface, scripted dots and the runner's learned toys.
* :mod:`~catmouse.turret.runtime`: the fixed-rate loop; ``python -m catmouse.turret run ...``.

Nothing here imports pymunk, the env or a hardware library at import time.
"""

from catmouse.turret.backends import (
    BackendError,
    GpiozeroBackend,
    PigpioBackend,
    SerialBackend,
    ServoBackend,
    ServoKitBackend,
    SimulatedServos,
)
from catmouse.turret.calibration import (
    Arena,
    Calibration,
    CalibrationError,
    FitReport,
    RoomTransform,
    fit_calibration,
    fit_room_transform,
    load_calibration,
    save_calibration,
    simulated_calibration,
)
from catmouse.turret.geometry import ServoMap, TurretPose, Unreachable, aim, floor_hit
from catmouse.turret.policies import LearnedToy, ScriptedDot, TurretObservation, load_policy
from catmouse.turret.runtime import FakeClock, RealClock, TurretRuntime
from catmouse.turret.safety import CatFix, SafetyConfig, SafetyDecision, SafetyLayer, SessionBudget

__all__ = [
    "Arena", "BackendError", "Calibration", "CalibrationError", "CatFix", "FakeClock", "FitReport",
    "GpiozeroBackend", "LearnedToy", "PigpioBackend", "RealClock", "RoomTransform", "SafetyConfig",
    "SafetyDecision", "SafetyLayer", "ScriptedDot", "SerialBackend", "ServoBackend", "ServoKitBackend",
    "ServoMap", "SessionBudget", "SimulatedServos", "TurretObservation", "TurretPose", "TurretRuntime",
    "Unreachable", "aim", "fit_calibration", "fit_room_transform", "floor_hit", "load_calibration",
    "load_policy", "save_calibration", "simulated_calibration",
]
