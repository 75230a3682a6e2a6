"""A robot that films itself: the demo video for ``evgrasp run`` on any backend.

``evgrasp run`` drives a :class:`~evgrasp.controllers.interfaces.Robot` that is not a MuJoCo
simulation (the ur_rtde client against a controller or its emulator, or the dry run's planned
motions). :class:`VideoRobot` wraps it: every command passes through unchanged, and for each
control period of robot time it sets the scene twin's arm to the measured joints and hands the
twin to an :class:`~evgrasp.envs.video.EpisodeVideo`, which renders a frame every ``1 / FPS``
seconds. The video shows what the policy saw (event and depth panels) on the twin; the cube
in the twin does not follow a real grasp (no physics of the real world), the caption gives the
outcome.
"""

from __future__ import annotations

import time

import numpy as np

from evgrasp.envs.sensors import SceneTwin
from evgrasp.envs.video import EpisodeVideo


class VideoRobot:
    """Delegates to ``robot``; feeds ``video`` one step per control period (see the module).

    Args:
        robot: Any :class:`~evgrasp.controllers.interfaces.Robot`.
        twin: The scene twin the video renders.
        video: The video to feed.
    """

    def __init__(self, robot, twin: SceneTwin, video: EpisodeVideo) -> None:
        self._robot, self._twin, self._video = robot, twin, video
        self.control_period_s = float(robot.control_period_s)

    def __getattr__(self, name: str):  # everything else: the wrapped robot's own
        return getattr(self._robot, name)

    def _film(self, seconds: float) -> None:
        """``seconds`` of robot time at the present measured pose."""
        data = self._twin.pose(self._robot.joint_positions())
        for _ in range(max(1, round(seconds / self.control_period_s))):
            self._video.on_step(self._twin.model, data)

    def servo_joints(self, q: np.ndarray) -> None:
        self._robot.servo_joints(q)
        self._film(self.control_period_s)

    def move_joints(self, q: np.ndarray, speed: float = 1.0, accel: float = 1.4) -> None:
        q0 = np.asarray(self._robot.joint_positions(), dtype=float)
        t0 = time.monotonic()
        self._robot.move_joints(q, speed, accel)
        planned = float(np.max(np.abs(np.asarray(q, dtype=float) - q0))) / max(speed, 1e-6)
        self._film(max(time.monotonic() - t0, planned))

    def gripper(self, position: int, speed: int = 255, force: int = 150) -> None:
        t0 = time.monotonic()
        self._robot.gripper(position, speed, force)
        self._film(max(time.monotonic() - t0, 0.3))

    def hold(self, seconds: float) -> None:
        self._robot.hold(seconds)
        self._film(seconds)
