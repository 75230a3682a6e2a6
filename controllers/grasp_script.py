"""The grasp's phase script, once: what to do after the cube was found, in order. The grasp
policy runs it on a :class:`~evgrasp.controllers.interfaces.Robot`; the Gymnasium env's
scripted agent (:mod:`evgrasp.envs.env_policy`) runs it as actions.

Poses are TCP goals in the UR base frame (4x4); speeds in [m/s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from evgrasp.controllers.interfaces import CubeEstimate


@dataclass(frozen=True)
class GraspStep:
    """One step: ``open`` / ``close`` the gripper, ``move`` the TCP to ``T`` at ``speed``,
    or ``verify`` that the cube is held (the executor decides how)."""

    phase: str
    kind: Literal["open", "move", "close", "verify"]
    T: np.ndarray | None = None
    speed: float = 0.0


def top_down(yaw: float) -> np.ndarray:
    """TCP rotation: tool z down, fingers closing along (cos yaw, sin yaw, 0). Shape (3, 3)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


def grasp_steps(
    cube: CubeEstimate,
    pregrasp_height: float,
    lift_height: float,
    speed: float,
    slow_speed: float,
) -> list[GraspStep]:
    """Open, above the cube (aligned with its yaw), down onto it, close, lift, verify.

    An estimate with ``grasp_position`` (3,) [m] and ``grasp_yaw`` [rad] (e.g.
    :class:`evgrasp.perception.object_detection.ObjectPose`) is grasped there: the TCP at
    that point, the fingers closing along that direction; the cube at its centre and yaw.

    Args:
        cube: Where the cube (or object) is.
        pregrasp_height: Height of the approach above the cube centre [m].
        lift_height: Height of the lift above the cube centre [m].
        speed: Approach speed [m/s].
        slow_speed: Speed near and with the cube [m/s].
    """
    R = top_down(getattr(cube, "grasp_yaw", cube.yaw))
    point = np.asarray(getattr(cube, "grasp_position", cube.position), dtype=float)

    def above(dz: float) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = point + [0.0, 0.0, dz]
        return T

    return [
        GraspStep("pregrasp", "open"),
        GraspStep("pregrasp", "move", above(pregrasp_height), speed),
        GraspStep("descend", "move", above(0.0), slow_speed),
        GraspStep("close", "close"),
        GraspStep("lift", "move", above(lift_height), slow_speed),
        GraspStep("verify", "verify"),
    ]
