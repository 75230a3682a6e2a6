"""The UR5e + gripper model's names and configurations, and its index helpers.

Names follow UR (joints ``shoulder_pan_joint`` ... ``wrist_3_joint``, site ``flange`` = tool0)
and the gripper MJCF (site ``tcp`` between the pads, actuator ``gripper``). Joint vectors are
UR-ordered, shape (6,), in [rad].
"""

from __future__ import annotations

import math

import numpy as np

ARM_JOINTS: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
ARM_ACTUATORS: tuple[str, ...] = (
    "shoulder_pan",
    "shoulder_lift",
    "elbow",
    "wrist_1",
    "wrist_2",
    "wrist_3",
)
GRIPPER_ACTUATOR = "gripper"
CAMERAS: tuple[str, ...] = ("event_camera", "depth_camera")


def _home_from_mjcf() -> np.ndarray:
    """The arm's joints in ur5e.xml's ``home`` keyframe (the one place it is defined)."""
    import xml.etree.ElementTree as ET

    from evgrasp.assets import asset_path

    key = ET.parse(asset_path("ur5e", "ur5e.xml")).getroot().find("./keyframe/key[@name='home']")
    return np.array([float(v) for v in key.get("qpos").split()[: len(ARM_JOINTS)]])


HOME_Q = _home_from_mjcf()
"""The ``home`` joint configuration in [rad], read from ur5e.xml's keyframe."""

PARK_Q = np.array([math.pi / 2, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
"""A configuration that keeps the arm out of the overhead cameras' view, in [rad]."""


def arm_qpos_indices(model) -> np.ndarray:
    """qpos addresses of the six arm joints of a ``mujoco.MjModel``, in UR order. Shape (6,)."""
    return np.array([model.joint(n).qposadr[0] for n in ARM_JOINTS])


def arm_dof_indices(model) -> np.ndarray:
    """qvel addresses of the six arm joints, in UR order. Shape (6,)."""
    return np.array([model.joint(n).dofadr[0] for n in ARM_JOINTS])


def arm_actuator_indices(model) -> np.ndarray:
    """Actuator ids of the six arm servos, in UR order. Shape (6,)."""
    return np.array([model.actuator(n).id for n in ARM_ACTUATORS])


def contiguous(indices: np.ndarray) -> slice | np.ndarray:
    """``indices`` as a slice when they are consecutive and ascending, else unchanged.

    Indexing a MuJoCo array by a slice reads and writes in place without numpy's fancy-index
    gather/scatter: the hot loops (servo ramp, observations) index with it.
    """
    idx = np.asarray(indices)
    if idx.ndim == 1 and len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx
