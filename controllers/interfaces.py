"""What a policy may use, and nothing more: small protocols that MuJoCo and ur_rtde both implement.

Poses follow RTDE: ``[x, y, z, rx, ry, rz]`` in the UR base frame, position in [m], orientation
as a rotation vector in [rad]. Joint vectors are UR-ordered, shape (6,), in [rad].
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

WORKSPACE_MIN = (-0.6, 0.15, 0.0)
"""Default lower corner (x, y, z) of the allowed TCP box in the UR base frame [m]: the table in
front of the robot, shared by the policy's clipping and the real backend's check."""
WORKSPACE_MAX = (0.6, 0.85, 0.8)
"""Default upper corner of the allowed TCP box [m]."""


@runtime_checkable
class Robot(Protocol):
    """A UR-like arm with a parallel gripper."""

    control_period_s: float
    """Servo period in [s] (UR e-Series: 0.002)."""

    def joint_positions(self) -> np.ndarray:
        """Measured joint positions [rad], shape (6,)."""
        ...

    def flange_pose(self) -> np.ndarray:
        """Measured flange (tool0) pose as a 4x4 matrix in the base frame."""
        ...

    def servo_joints(self, q: np.ndarray) -> None:
        """Stream one joint target [rad] for one control period (blocks for the period)."""
        ...

    def move_joints(self, q: np.ndarray, speed: float = 1.0, accel: float = 1.4) -> None:
        """Blocking joint move to ``q`` [rad] at ``speed`` [rad/s] and ``accel`` [rad/s^2]."""
        ...

    def gripper(self, position: int, speed: int = 255, force: int = 150) -> None:
        """Command the gripper 0..255 (0 open) and wait until it stops."""
        ...

    def gripper_holding(self) -> bool:
        """True when the fingers stopped on an object (Robotiq OBJ status 1/2)."""
        ...

    def hold(self, seconds: float) -> None:
        """Keep the arm still for ``seconds`` (static scene for event accumulation)."""
        ...

    def stop(self) -> None:
        """Stop all motion now."""
        ...


@runtime_checkable
class EventSource(Protocol):
    """An event camera that accumulates a static window."""

    def accumulate(self, window_s: float) -> np.ndarray:
        """ON/OFF counts over the next ``window_s`` seconds, shape (2, H, W)."""
        ...


@runtime_checkable
class DepthSource(Protocol):
    """A depth camera."""

    def depth(self) -> np.ndarray:
        """Depth along the optical axis in [m], 0 = invalid, shape (H, W)."""
        ...


@runtime_checkable
class CubeEstimate(Protocol):
    """Where the cube is: centre ``position`` (3,) in [m] in the base frame, ``yaw`` in [rad]
    about base z (e.g. :class:`evgrasp.perception.cube_detection.CubePose`)."""

    position: np.ndarray
    yaw: float


@runtime_checkable
class CubeLocator(Protocol):
    """Perception as the policy sees it (e.g. :class:`evgrasp.perception.CubePerception`)."""

    def locate(
        self,
        counts: np.ndarray,
        window_s: float,
        depth: np.ndarray | None,
        T_base_flange: np.ndarray,
    ) -> tuple[object, CubeEstimate | None]:
        """(detection report with a ``reason``, the cube or None) from ON/OFF ``counts``
        (2, H, W) accumulated over ``window_s`` [s], optional depth [m] and the flange pose."""
        ...
