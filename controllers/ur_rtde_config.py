"""The ``[robot]`` settings of the ur_rtde backend (no MuJoCo, no ur_rtde import: the
configuration loader and the CLI read it without loading either)."""

from __future__ import annotations

from dataclasses import dataclass

from evgrasp.controllers.interfaces import WORKSPACE_MAX, WORKSPACE_MIN


@dataclass(frozen=True)
class UrRtdeConfig:
    """``[robot]`` settings of the ur_rtde backend. Rates in [Hz], speeds in [rad/s] / [m/s],
    lengths in [m], the workspace box in the UR base frame.

    Attributes:
        host: Robot (or emulator) address.
        frequency: RTDE / servo rate (500 on e-Series).
        max_joint_speed: Cap on joint speed for servo targets and moveJ.
        max_joint_accel: Cap on joint acceleration for moveJ.
        servo_lookahead: servoJ lookahead time in [s] (0.03..0.2).
        servo_gain: servoJ proportional gain (100..2000).
        watchdog_hz: Minimum kick rate; the controller stops the script below it (0 = off).
            2 Hz by default: rendering and perception in this Python process can pause the
            kicking thread for ~0.1 s (GIL), so 10 Hz would trip without any fault.
        stall_timeout_s: Fault when the RTDE timestamp has not advanced for this long.
        heartbeat_timeout_s: The watchdog is kicked only while the program called the
            robot within this time (10 s: an emulated 2 s accumulation plus perception can
            take several seconds on a loaded machine without touching the robot).
        workspace_min: Lower corner (x, y, z) of the allowed TCP box.
        workspace_max: Upper corner of the allowed TCP box.
        armed: Must be true (with ``--execute``) for anything that moves the arm to be sent.
    """

    host: str = "127.0.0.2"
    frequency: float = 500.0
    max_joint_speed: float = 1.0
    max_joint_accel: float = 1.4
    servo_lookahead: float = 0.1
    servo_gain: float = 300.0
    watchdog_hz: float = 2.0
    stall_timeout_s: float = 0.5
    heartbeat_timeout_s: float = 10.0
    workspace_min: tuple[float, float, float] = WORKSPACE_MIN
    workspace_max: tuple[float, float, float] = WORKSPACE_MAX
    armed: bool = False
