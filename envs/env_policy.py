"""The scripted grasp policy driven through the Gymnasium API (``ee_delta_pose`` actions).

Same phases and parameters as :class:`~evgrasp.controllers.grasp_policy.GraspPolicy`, but it
sees only observations: hold still for one accumulation window, detect and localise the cube
from ``obs["events"]`` and ``obs["depth"]`` with :class:`CubePerception`, then follow
straight-line TCP paths (pre-grasp, descend, lift) by turning each path point into a delta
action. It needs ``obs_mode="events"`` at the native 640x480 event resolution.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import mink
import numpy as np

from evgrasp.controllers.errors import ControllerError
from evgrasp.controllers.grasp_policy import PolicyConfig
from evgrasp.controllers.grasp_script import grasp_steps
from evgrasp.controllers.ik_controller import cartesian_path
from evgrasp.core.transforms import pose_from_quat
from evgrasp.envs.observation import FALLBACK_OFFSET
from evgrasp.perception.cube_detection import CubePose
from evgrasp.perception.cube_perception import CubePerception

OPEN, CLOSED = -1.0, 1.0


class ScriptedEnvPolicy:
    """Observation -> action for ``evgrasp/TransparentCubeGrasp-v0``.

    Args:
        env: The environment (wrapped or not); used only for its configuration and camera
            calibration (what a user would have from the calibration files).
        config: Policy parameters (speeds, heights, window).
    """

    def __init__(self, env, config: PolicyConfig | None = None) -> None:
        u = env.unwrapped
        c = u.config
        if c.obs_mode != "events" or c.control_mode != "ee_delta_pose":
            raise ControllerError("the scripted policy needs obs_mode='events', 'ee_delta_pose'")
        if tuple(c.event_size) != (640, 480):
            raise ControllerError("the scripted policy needs event_size=(640, 480) (native)")
        self.c = config or PolicyConfig(window_s=c.window_s)
        if self.c.window_s > c.window_s + 1e-9:
            raise ControllerError(f"policy window {self.c.window_s} s > env window_s")
        self.dt, self.max_t, self.max_r = c.control_dt, c.max_translation, c.max_rotation
        self._env, self._cameras = u, u.camera_models()
        self.perception = self._perception()
        self.T_tcp_flange = u.tcp_to_flange
        self.cube: CubePose | None = None
        self.reason = ""

    def _perception(self):
        """The cube's perception, or a known object's (``TransparentObjectGrasp-v0``: the
        episode's kind and size, as a user who placed it would know them)."""
        u, (event, depth) = self._env, self._cameras
        shape = getattr(u, "shape", None)
        if shape is None or shape.kind == "cube":
            size = u.config.cube_size if shape is None else shape.width
            return CubePerception(event, depth, size, u.sponge_top)
        from evgrasp.perception.object_perception import ObjectPerception

        return ObjectPerception(event, depth, shape, u.sponge_top)

    def reset(self, obs: dict) -> None:
        """Start an episode from its first observation."""
        self.perception = self._perception()
        self.T_cmd = pose_from_quat(obs["tcp_pose"])
        self.cube, self.reason, self.phase = None, "", "observe"
        self._plan = self._script(obs)
        self._obs = obs

    def act(self, obs: dict) -> np.ndarray:
        """The next action, shape (7,), float32 in [-1, 1]."""
        self._obs = obs
        try:
            return next(self._plan)
        except StopIteration:
            return self._action(self.T_cmd, self._gripper)

    # -- plan (a generator: one action per step) -------------------------------------
    def _script(self, obs: dict) -> Iterator[np.ndarray]:
        self._gripper = OPEN
        for k in range(2):
            yield from self._hold(self.c.window_s)
            o = self._obs
            T_flange = pose_from_quat(o["tcp_pose"]) @ self.T_tcp_flange
            det, pose = self.perception.locate(
                o["events"].astype(np.int32), self.c.window_s, o["depth"], T_flange
            )
            if pose is not None:
                self.cube = pose
                break
            self.reason = f"observation {k + 1}: {det.reason}"
            T = self.T_cmd.copy()
            T[:2, 3] += FALLBACK_OFFSET
            yield from self._move(T, self.c.speed)
        if self.cube is None:
            self.phase = "detect"
            return
        c = self.c
        for step in grasp_steps(self.cube, c.pregrasp_height, c.lift_height, c.speed, c.slow_speed):
            self.phase = step.phase
            if step.kind == "open":
                self._gripper = OPEN
            elif step.kind == "move":
                yield from self._move(step.T, step.speed)
            elif step.kind == "close":
                self._gripper = CLOSED
                yield from self._hold(0.6)  # the fingers close over these steps
            # "verify": the environment's is_success judges the hold.

    def _hold(self, seconds: float) -> Iterator[np.ndarray]:
        for _ in range(math.ceil(seconds / self.dt - 1e-9)):
            yield self._action(self.T_cmd, self._gripper)

    def _move(self, T_goal: np.ndarray, speed: float) -> Iterator[np.ndarray]:
        for T in cartesian_path(self.T_cmd, T_goal, speed, self.c.accel, self.dt):
            yield self._action(T, self._gripper)
        # Settle: wait until the measured TCP is within 2 mm of the goal (at most 0.5 s).
        for _ in range(25):
            if np.linalg.norm(self._obs["tcp_pose"][:3] - T_goal[:3, 3]) < 0.002:
                break
            yield self._action(T_goal, self._gripper)

    def _action(self, T: np.ndarray, gripper: float) -> np.ndarray:
        """Delta action from the commanded pose to ``T``; updates the commanded pose."""
        a = np.zeros(7, dtype=np.float32)
        a[:3] = (T[:3, 3] - self.T_cmd[:3, 3]) / self.max_t
        w = mink.SO3.from_matrix(T[:3, :3] @ self.T_cmd[:3, :3].T).log()
        a[3:6] = w / self.max_r
        a[:6] = np.clip(a[:6], -1.0, 1.0)
        a[6] = gripper
        # Track what the environment will integrate (float32 actions, same clipping).
        T_new = self.T_cmd.copy()
        T_new[:3, 3] += a[:3].astype(float) * self.max_t
        w32 = a[3:6].astype(float) * self.max_r
        if np.any(w32):
            T_new[:3, :3] = mink.SO3.exp(w32).as_matrix() @ T_new[:3, :3]
        self.T_cmd = T_new
        return a


def run_env_episode(env, policy: ScriptedEnvPolicy, seed: int, frames: list | None = None) -> dict:
    """One episode of ``policy`` in ``env`` from ``reset(seed=seed)``.

    Returns ``seed``, ``success`` (the environment's ``is_success``), ``phase`` reached,
    ``reason`` (detection failures), ``steps``, ``return`` and the localisation error in [mm]
    against the cube's pose at the first step. ``frames`` collects ``env.render()`` images.
    """
    obs, info = env.reset(seed=seed)
    cube0 = info["cube_pose"][:3].copy()
    policy.reset(obs)
    steps, ret = 0, 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy.act(obs))
        steps, ret = steps + 1, ret + float(reward)
        if frames is not None and steps % 2 == 0:
            frames.append(env.render())
        if terminated or truncated:
            break
    err = None if policy.cube is None else float(np.linalg.norm(policy.cube.position - cube0))
    return {"seed": seed, "success": bool(info["is_success"]), "phase": policy.phase,
            "reason": policy.reason, "steps": steps, "return": ret,
            "position_error_mm": None if err is None else err * 1e3}  # fmt: skip
