"""A robot that plans instead of moving: ``evgrasp run`` without ``--execute``."""

from __future__ import annotations

import numpy as np

from evgrasp.controllers.ur_rtde_robot import ArmKinematics, check_workspace


class DryRunRobot:
    """Records motions instead of sending them; joints follow the commands exactly.

    The same guards as the real backend run on every target (workspace box, joint range).
    """

    def __init__(self, q0: np.ndarray, config, period_s: float = 0.002) -> None:
        self.q, self.cfg = np.asarray(q0, dtype=float), config
        self.control_period_s = period_s
        self.kin = ArmKinematics()
        self.motions: list[dict] = []
        self._servo: dict | None = None

    def _tcp(self, q) -> list[float]:
        return np.round(self.kin.poses(q)[1][:3, 3], 4).tolist()

    def _check(self, q) -> None:
        check_workspace(self.kin, q, self.cfg)

    def _end_servo(self) -> None:
        if self._servo is not None:
            self._servo["to_tcp"] = self._tcp(self.q)
            self.motions.append(self._servo)
            self._servo = None

    def joint_positions(self) -> np.ndarray:
        return self.q.copy()

    def flange_pose(self) -> np.ndarray:
        return self.kin.poses(self.q)[0]

    def servo_joints(self, q) -> None:
        q = np.clip(np.asarray(q, dtype=float), self.kin.lower, self.kin.upper)
        self._check(q)
        if self._servo is None:
            self._servo = {"type": "servo_path", "from_tcp": self._tcp(self.q), "duration_s": 0.0}
        self._servo["duration_s"] = round(self._servo["duration_s"] + self.control_period_s, 3)
        self.q = q

    def move_joints(self, q, speed: float = 1.0, accel: float = 1.4) -> None:
        self._end_servo()
        q = np.asarray(q, dtype=float)
        for s in np.linspace(0, 1, 20):
            self._check(self.q + s * (q - self.q))
        self.motions.append(
            {
                "type": "moveJ",
                "q": np.round(q, 4).tolist(),
                "speed": min(speed, self.cfg.max_joint_speed),
            }
        )
        self.q = q

    def gripper(self, position: int, speed: int = 255, force: int = 150) -> None:
        self._end_servo()
        self.motions.append({"type": "gripper", "position": int(position)})

    def gripper_holding(self) -> bool:
        return True  # planned: assume the grasp holds

    def hold(self, seconds: float) -> None:
        self._end_servo()

    def stop(self) -> None:
        self._end_servo()

    def close(self) -> None:
        self._end_servo()
