"""``evgrasp/TransparentCubeGrasp-v0``: grasp the transparent cube on the black sponge.

One environment step is ``control_dt`` seconds of simulated time (default 0.02 s = 10 physics
steps of 2 ms, each one UR servo period). The action is applied as follows:

- ``ee_delta_pose`` (default): ``a[0:3] * max_translation`` [m] moves the commanded TCP target
  in the base frame (clamped to ``workspace``), ``a[3:6] * max_rotation`` [rad] rotates it (a
  rotation vector in the base frame, applied on the left); one mink IK solve per step turns the
  target into a joint target, which the servo reaches by linear interpolation over the step.
- ``joint_delta``: ``a[0:6] * max_joint_delta`` [rad] moves the six joint targets.
- ``a[6]`` in [-1, 1] is the gripper position command (-1 open, +1 closed; 0..255 on the
  Robotiq scale).

Events (``obs_mode="events"``): after each step the wrist event camera's window holds the
events of the last ``window_s`` seconds (whole steps). A step in which nothing in the scene
moved (every qpos within 1e-5 of the last render) is integrated by the emulator's fast static
path on the last rendered radiance; a step with motion renders the radiance once at its end and
runs the signal path over the step (event times interpolated within it), counts only
(:meth:`~evgrasp.perception.events.EventEmulator.step_pixels`: the window needs no event
list). Depth is re-rendered only after motion; its noise is drawn every step. Counts are
sum-pooled from the 640x480 sensor to ``event_size``; depth is rendered directly at
``depth_size`` (a scaled D435 field of view).

Gymnasium MuJoCo conventions: ``env.unwrapped.model`` / ``.data`` (the compiled scene and its
state), ``.dt`` and ``.frame_skip``. Events at a pooled ``event_size`` while nothing moves:
each bin's counts are drawn as Poisson at the sum of its pixels' mean rates (the superposition
of many pixels; a test compares it with the pixel-by-pixel path), so a still step at 160x120
costs a fraction of one at 640x480.

Reward (dense): ``reach + grasp + lift`` with ``reach = 1 - tanh(10 d)`` (d: TCP to cube centre
in [m]), ``grasp = 1`` when both finger pads touch the cube, ``lift = grasp * min(h / 0.1, 1)``
(h: cube bottom above the sponge in [m]). Sparse: 1 on success, else 0. Success: grasped and
lifted >= ``success_height`` for ``success_hold_s``. Terminated on success or when the cube
leaves the sponge; truncated by the registered time limit.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, Literal

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from evgrasp.controllers.errors import ControllerError
from evgrasp.controllers.ik_controller import IKConfig, IKController
from evgrasp.envs.cameras import camera_intrinsics, site_pose_world
from evgrasp.envs.errors import EnvError, SceneError
from evgrasp.envs.event_window import EventWindow, pool_factor
from evgrasp.envs.gl_load_order import prepare_gl
from evgrasp.envs.randomization import RandomizationRanges
from evgrasp.envs.rendering import DepthFrame, SceneRenderer
from evgrasp.envs.scene import (
    ARM_JOINTS,
    HOME_Q,
    SPONGE_SIZE,
    SceneOptions,
    arm_dof_indices,
    arm_qpos_indices,
    contiguous,
    object_body,
    object_joint,
    sponge_top_world,
)
from evgrasp.envs.sim_robot import FINGER_CLOSED, MujocoRobot
from evgrasp.envs.world import SimScene
from evgrasp.perception.events.types import empty_events

MAX_JOINT_VEL = 10.0
"""Bound of the ``joint_vel`` observation in [rad/s]."""
MAX_DEPTH = 10.0
"""Bound of the ``depth`` observation in [m]."""
_POSE_LO = np.array([-2.0] * 3 + [-1.0] * 4)
_POSE_HI = -_POSE_LO

PHASES = ("free", "touching", "grasped", "lifted")
"""Contact phases reported in ``info["contact_phase"]``."""


@dataclass(frozen=True)
class GraspEnvConfig:
    """Options of :class:`TransparentCubeGraspEnv`: lengths [m], angles [rad], times [s].

    Attributes:
        obs_mode: ``"events"`` (event window + depth + proprioception) or ``"state"``
            (proprioception + cube pose).
        control_mode: ``"ee_delta_pose"`` or ``"joint_delta"``.
        control_dt: Simulated time per step; a multiple of the 2 ms servo period.
        window_s: Event accumulation window.
        event_size: Event image (W, H); 640x480 divided by an integer (native: (640, 480)).
        depth_size: Depth image (W, H); native (848, 480).
        reward_type: ``"dense"`` or ``"sparse"``.
        randomization: Scene randomization ranges (cube pose, light, sponge shade).
        initial_pose: ``"observe"`` (cameras straight down above the sponge) or ``"home"``.
        max_translation: TCP translation per step at |a| = 1.
        max_rotation: TCP rotation per step at |a| = 1.
        max_joint_delta: Joint motion per step at |a| = 1 (``joint_delta``).
        workspace: (min xyz, max xyz) box for the TCP target in the base frame.
        success_height: Lift that counts as success.
        success_hold_s: How long the lift must be held.
        sensor_seed: Seed of the event sensor's fixed pixel mismatch (one physical camera).
        preset: Event sensor preset: a built-in name or a preset ``.toml`` file
            (``evgrasp sensor fit`` writes one for your camera).
        cube_size: Cube edge length.
    """

    obs_mode: Literal["events", "state"] = "events"
    control_mode: Literal["ee_delta_pose", "joint_delta"] = "ee_delta_pose"
    control_dt: float = 0.02
    window_s: float = 2.0
    event_size: tuple[int, int] = (160, 120)
    depth_size: tuple[int, int] = (212, 120)
    reward_type: Literal["dense", "sparse"] = "dense"
    randomization: RandomizationRanges = field(default_factory=RandomizationRanges)
    initial_pose: Literal["observe", "home"] = "observe"
    max_translation: float = 0.01
    max_rotation: float = 0.05
    max_joint_delta: float = 0.05
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (-0.45, 0.2, 0.05),
        (0.45, 0.8, 0.6),
    )
    success_height: float = 0.1
    success_hold_s: float = 1.0
    sensor_seed: int = 0
    preset: str = "evk1-vga"
    cube_size: float = 0.05

    def validate(self) -> None:
        """Raise :class:`SceneError` naming the first bad option."""
        choices = {
            "obs_mode": ("events", "state"),
            "control_mode": ("ee_delta_pose", "joint_delta"),
            "reward_type": ("dense", "sparse"),
            "initial_pose": ("observe", "home"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise SceneError(f"{name}={getattr(self, name)!r}; choose one of {allowed}")
        n = self.control_dt / MujocoRobot.control_period_s
        if not (self.control_dt > 0 and abs(n - round(n)) < 1e-6):
            raise SceneError(f"control_dt={self.control_dt} must be a positive multiple of 0.002")
        positive = ("window_s", "max_translation", "max_rotation", "max_joint_delta",
                    "success_height", "success_hold_s")  # fmt: skip
        for name in positive:
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise SceneError(f"{name}={v!r} must be a positive number")
        if self.window_s < self.control_dt:
            raise SceneError(f"window_s={self.window_s} is shorter than control_dt")
        pool_factor((640, 480), self.event_size)
        w, h = self.depth_size
        if not (0 < w <= 848 and 0 < h <= 480):
            raise SceneError(f"depth_size={tuple(self.depth_size)} must be within 848x480")
        lo, hi = np.asarray(self.workspace, dtype=float)
        if lo.shape != (3,) or np.any(lo >= hi):
            raise SceneError(f"workspace={self.workspace} must be (min xyz, max xyz), min < max")
        self.randomization.validate()
        SceneOptions(cube_size=self.cube_size).validate()


def _rotvec_matrix(w: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_axisAngle2Quat(q, w / max(np.linalg.norm(w), 1e-300), float(np.linalg.norm(w)))
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


class TransparentCubeGraspEnv(gym.Env):
    """UR5e + gripper, transparent cube on a black sponge, wrist event and depth cameras.

    Keyword arguments are the fields of :class:`GraspEnvConfig` plus ``render_mode``
    (``"rgb_array"``: a 480x640 external view). Unknown keywords raise ``TypeError``.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        known = {f.name for f in fields(GraspEnvConfig)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise TypeError(
                f"TransparentCubeGraspEnv got unknown keyword argument(s): {', '.join(unknown)}"
            )
        if render_mode not in (None, "rgb_array"):
            raise SceneError(f"render_mode={render_mode!r}; choose None or 'rgb_array'")
        cfg = GraspEnvConfig(**kwargs)
        cfg.validate()
        self.config, self.render_mode = cfg, render_mode
        self.metadata = {**self.metadata, "render_fps": round(1 / cfg.control_dt)}
        self._scene = SimScene.build(self._scene_options())
        self.model, self.data = self._scene.model, self._scene.data
        self.robot = MujocoRobot(self.model, self.data)
        self._n_sub = round(cfg.control_dt / self.robot.control_period_s)
        self.ik = IKController(config=IKConfig(dt=cfg.control_dt))
        self._qa = contiguous(arm_qpos_indices(self.model))
        self._va = contiguous(arm_dof_indices(self.model))
        jr = self.model.jnt_range[[self.model.joint(j).id for j in ARM_JOINTS]]
        self._q_lo, self._q_hi = jr[:, 0] + math.radians(3), jr[:, 1] - math.radians(3)
        # The object: the cube, or another kind's body (TransparentObjectGrasp-v0).
        self._cube_body = self.model.body(object_body(self.model)).id
        self._cube_half = self._scene.options.shape.height_z / 2
        self._geom_body = self.model.geom_bodyid.tolist()
        self._ws_lo, self._ws_hi = (np.asarray(v, dtype=float) for v in cfg.workspace)
        self._tcp_site = self.model.site("tcp").id
        self._pads = (self.model.geom("left_pad").id, self.model.geom("right_pad").id)
        self._finger = self.model.joint("left_finger_joint").qposadr[0]
        self._cube_adr = self.model.joint(object_joint(self.model)).qposadr[0]
        self._sponge_xy = self.model.body("sponge").pos[:2].copy()
        self._sponge_top = sponge_top_world(self.model)
        self._q0 = self._initial_q()
        self._T_tcp_flange = self._tcp_to_flange()
        self._renderer: SceneRenderer | None = None
        self._view: mujoco.Renderer | None = None
        self._warned_clip = False
        if cfg.obs_mode == "events":
            from evgrasp.perception.events import EventEmulator

            self.emulator = EventEmulator(cfg.preset, seed=cfg.sensor_seed)
            p = self.emulator.preset
            factor = pool_factor((p.width, p.height), cfg.event_size)
            self._window = EventWindow((p.height, p.width), cfg.window_s, factor)
            self._renderer = SceneRenderer(self.model)
        self.observation_space = self._make_obs_space()
        # _obs's buffer: joint_pos, joint_vel, gripper, tcp_pose, cube_pose, and their bounds.
        self._obs_buf = np.zeros(28)
        keys = ("joint_pos", "joint_vel", "gripper", "tcp_pose")
        sp = self.observation_space
        self._obs_lo = np.concatenate([sp[k].low for k in keys] + [_POSE_LO]).astype(float)
        self._obs_hi = np.concatenate([sp[k].high for k in keys] + [_POSE_HI]).astype(float)
        self.action_space = spaces.Box(-1.0, 1.0, (7,), np.float32)

    # ------------------------------------------------------------------------ set-up
    def _scene_options(self) -> SceneOptions:
        """The options the scene is compiled with (subclasses: another object)."""
        return SceneOptions(cube_size=self.config.cube_size)

    def _initial_q(self) -> np.ndarray:
        if self.config.initial_pose == "home":
            return HOME_Q.copy()
        from evgrasp.envs.observation import observation_pose

        return observation_pose(self.model)

    def _tcp_to_flange(self) -> np.ndarray:
        d = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, d)
        T_tcp = site_pose_world(self.model, d, "tcp")
        return np.linalg.inv(T_tcp) @ site_pose_world(self.model, d, "flange")

    @property
    def frame_skip(self) -> int:
        """Physics steps per environment step (Gymnasium MuJoCo convention)."""
        return self._n_sub

    @property
    def dt(self) -> float:
        """Simulated time per environment step in [s]: ``model.opt.timestep * frame_skip``."""
        return float(self.model.opt.timestep * self._n_sub)

    @property
    def tcp_to_flange(self) -> np.ndarray:
        """Fixed transform from the ``tcp`` site to the flange (4, 4): T_base_flange =
        T_base_tcp @ tcp_to_flange."""
        return self._T_tcp_flange.copy()

    @property
    def sponge_top(self) -> float:
        """Height of the sponge's top face in the base frame, in [m]."""
        return self._sponge_top

    def camera_models(self):
        """(event, depth) :class:`~evgrasp.perception.cube_perception.CameraModel` at the
        sizes this environment observes (the depth intrinsics scaled to ``depth_size``)."""
        from evgrasp.envs.cameras import mounted_camera
        from evgrasp.perception.events import get_preset

        p = (
            self.emulator.preset
            if self.config.obs_mode == "events"
            else get_preset(self.config.preset)
        )
        w, h = self.config.event_size
        event = mounted_camera(self.model, "event_camera", p.camera.resized(w, h))
        dw, dh = self.config.depth_size
        depth_intr = camera_intrinsics(self.model, "depth_camera").resized(dw, dh)
        depth = mounted_camera(self.model, "depth_camera", depth_intr)
        return event, depth

    def _make_obs_space(self) -> spaces.Dict:
        # Finite bounds (observations are clipped to them): |qdot| <= 10 rad/s is over three
        # times UR's joint speed limit, poses within 2 m of the base, depth within 10 m.
        f32 = np.float32
        pose = spaces.Box(_POSE_LO.astype(f32), _POSE_HI.astype(f32))
        obs = {
            "joint_pos": spaces.Box(-2 * np.pi, 2 * np.pi, (6,), f32),
            "joint_vel": spaces.Box(-MAX_JOINT_VEL, MAX_JOINT_VEL, (6,), f32),
            "gripper": spaces.Box(0.0, 1.0, (2,), f32),
            "tcp_pose": pose,
        }
        if self.config.obs_mode == "state":
            obs["cube_pose"] = pose
        else:
            w, h = self.config.event_size
            dw, dh = self.config.depth_size
            obs["events"] = spaces.Box(0, np.iinfo(np.uint16).max, (2, h, w), np.uint16)
            obs["depth"] = spaces.Box(0.0, MAX_DEPTH, (dh, dw), f32)
        return spaces.Dict(obs)

    # ------------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Randomize the scene from ``self.np_random`` and start still at the initial pose.

        ``options`` may hold ``"scene"``: a :class:`SceneOptions` to use instead of sampling.
        """
        super().reset(seed=seed)
        rng = self.np_random
        opts = (options or {}).get("scene")
        if opts is None:
            self._scene.randomize(rng, self.config.randomization)
        else:
            self._scene.apply(opts)
        self.robot.place(self._q0)
        self.robot.set_gripper(0)
        mujoco.mj_forward(self.model, self.data)
        # Let the cube sink into the soft sponge contact (0.6 s: then it creeps < 1 um per
        # step), so that a still arm gives a truly static scene.
        mujoco.mj_step(self.model, self.data, nstep=300)
        self.ik.reset(self.data.qpos[self._qa])
        self._q_cmd = self.data.qpos[self._qa].copy()
        self._T_target = self.ik.tcp_pose()
        # Hold through the controller for 0.2 s, so that the first steps of a still policy
        # find the arm at rest (it settles by ~0.3 mrad on the servo's first commands).
        hold = np.zeros(7)
        hold[6] = -1.0
        for _ in range(10):
            q = self._joint_goal(hold)
            self.robot.servo_ramp(q, self._n_sub)
            self._q_cmd = q
        self._t0 = self.data.time
        self._held_steps = 0
        self._ik_ok = True
        self._depth_rng = np.random.default_rng(int(rng.integers(2**63)))
        if self.config.obs_mode == "events":
            self.emulator.reseed(int(rng.integers(2**63)))
            self._radiance = self._renderer.radiance(self.data, as_uint8=True)
            self.emulator.reset(self._radiance, t=0.0)
            self._binned_rates = None
            self._window.clear()
            self._render_depth()
            self._qpos_seen = self.data.qpos.copy()
        return self._obs(), self._info()

    def step(self, action):
        a = np.asarray(action, dtype=np.float32)
        if a.shape != (7,):
            raise EnvError(f"action must have shape (7,), got {a.shape}")
        if not (np.abs(a) <= 1.0).all():  # one test for the common case (NaN fails it too)
            if not np.all(np.isfinite(a)):
                raise EnvError(f"action contains NaN or inf: {a.tolist()}")
            if not self._warned_clip:
                warnings.warn("actions outside [-1, 1] are clipped", stacklevel=2)
                self._warned_clip = True
            a = np.clip(a, -1.0, 1.0)
        q_goal = self._joint_goal(a.astype(float))
        self.robot.set_gripper((float(a[6]) + 1.0) * 127.5)
        self.robot.servo_ramp(q_goal, self._n_sub)
        self._q_cmd = q_goal
        if self.config.obs_mode == "events":
            self._sense()
        phase, lift, dist = self._contact_state()
        success_step = phase == "lifted" and lift >= self.config.success_height
        self._held_steps = self._held_steps + 1 if success_step else 0
        success = self._held_steps * self.config.control_dt >= self.config.success_hold_s - 1e-9
        off = self._cube_off_sponge()
        if self.config.reward_type == "sparse":
            reward = float(success)
        else:
            grasp = float(phase in ("grasped", "lifted"))
            reward = 1.0 - math.tanh(10.0 * dist) + grasp + grasp * min(lift / 0.1, 1.0)
        return self._obs(), reward, bool(success or off), False, self._info(phase, success)

    def render(self) -> np.ndarray | None:
        """External view (480, 640, 3) uint8 in ``rgb_array`` mode, else None."""
        if self.render_mode != "rgb_array":
            return None
        if self._view is None:
            prepare_gl()  # before the first GL context: see gl_load_order
            self._view = mujoco.Renderer(self.model, 480, 640)
            self._cam = mujoco.MjvCamera()
            self._cam.lookat[:] = [0.0, 0.45, 0.15]
            self._cam.distance, self._cam.azimuth, self._cam.elevation = 1.3, 140.0, -25.0
        self._view.update_scene(self.data, self._cam)
        return self._view.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._view is not None:
            self._view.close()
            self._view = None

    # ------------------------------------------------------------------------ control
    def _joint_goal(self, a: np.ndarray) -> np.ndarray:
        c = self.config
        if c.control_mode == "joint_delta":
            return np.clip(self._q_cmd + a[:6] * c.max_joint_delta, self._q_lo, self._q_hi)
        T = self._T_target.copy()
        T[:3, 3] = np.clip(T[:3, 3] + a[:3] * c.max_translation, self._ws_lo, self._ws_hi)
        if np.any(a[3:6]):
            T[:3, :3] = _rotvec_matrix(a[3:6] * c.max_rotation) @ T[:3, :3]
        self._T_target = T
        try:
            q = self.ik.step(T, self.data.qpos[self._qa])
            self._ik_ok = True
        except ControllerError:
            # Infeasible QP (e.g. pressed against the table): hold the last joint target.
            q, self._ik_ok = self._q_cmd.copy(), False
        return q

    # ------------------------------------------------------------------------ sensing
    def _render_depth(self) -> None:
        w, h = self.config.depth_size
        intr = camera_intrinsics(self.model, "depth_camera")
        z = self._renderer.true_depth(self.data, size=(h, w))
        self._depth_frame = DepthFrame(z, intr.fx * w / intr.width)

    def _sense(self) -> None:
        t = self.data.time - self._t0
        # 10 um / 10 urad is ~1/60 pixel at the sponge: below that the scene counts as static.
        moved = np.max(np.abs(self.data.qpos - self._qpos_seen)) > 1e-5
        if moved:
            if self._binned_rates is not None:
                # The binned path did not advance the pixels: resume from a steady state of
                # the still scene at this step's start.
                self.emulator.reset(self._radiance, t=t - self.config.control_dt)
                self._binned_rates = None
            self._radiance = self._renderer.radiance(self.data, as_uint8=True)
            # Counts only: the window needs no event list (no time sort, no event array), and
            # keeps none of the kernel's buffer (its own counts or int32 copy).
            flat = self.emulator.step_pixels(self._radiance, t, copy=False)
            self._window.add_flat(flat, t)
            self._render_depth()
            self._qpos_seen = self.data.qpos.copy()
            return
        elif self._window.factor > 1:
            # Still, binned output: noise counts per bin are Poisson (superposition), leak
            # events periodic per pixel (BinnedStill); no per-pixel events needed.
            if self._binned_rates is None:
                self._binned_rates = self.emulator.binned_still(self._radiance, self._window.factor)
            self._window.add_binned(self._binned_rates.step(t), t)
            return
        else:
            duration = t - self.emulator.t
            chunks = list(self.emulator.static(self._radiance, duration))
            events = np.concatenate(chunks) if chunks else empty_events()
        self._window.add(events, t)

    def _depth(self) -> np.ndarray:
        return np.minimum(self._depth_frame.measure(self._depth_rng), np.float32(MAX_DEPTH))

    # ------------------------------------------------------------------------ state
    def _contact_state(self) -> tuple[str, float, float]:
        """(phase, lift [m], TCP-to-cube distance [m])."""
        d = self.data
        n_pads = 0
        if d.ncon:
            cube, (left, right), body = self._cube_body, self._pads, self._geom_body
            # A few contacts per step: a loop over Python ints beats numpy's per-call cost.
            touching = set()
            for g1, g2 in d.contact.geom[: d.ncon].tolist():
                if body[g1] == cube:
                    touching.add(g2)
                elif body[g2] == cube:
                    touching.add(g1)
            n_pads = (left in touching) + (right in touching)
        x, y, z = d.xpos[self._cube_body].tolist()
        lift = z - self._cube_half - self._sponge_top
        tx, ty, tz = d.site_xpos[self._tcp_site].tolist()
        dist = math.sqrt((tx - x) ** 2 + (ty - y) ** 2 + (tz - z) ** 2)
        if n_pads == 2:
            phase = "lifted" if lift > 0.005 else "grasped"
        else:
            phase = "touching" if n_pads else "free"
        return phase, lift, dist

    def _cube_off_sponge(self) -> bool:
        x, y, z = self.data.qpos[self._cube_adr : self._cube_adr + 3]
        hx, hy = SPONGE_SIZE[0] / 2, SPONGE_SIZE[1] / 2
        outside = abs(x - self._sponge_xy[0]) > hx or abs(y - self._sponge_xy[1]) > hy
        return bool(outside and z < self._sponge_top + 2 * self._cube_half)

    def cube_pose(self) -> np.ndarray:
        """True cube pose: position [m] and quaternion (w, x, y, z) in the base frame. (7,)."""
        return self.data.qpos[self._cube_adr : self._cube_adr + 7].copy()

    def _obs(self) -> dict[str, np.ndarray]:
        # One float64 buffer, clipped to the space's bounds and cast once; the keys are views
        # into that fresh float32 array (a new one per step: nothing is shared between steps).
        d, b = self.data, self._obs_buf
        b[0:6] = d.qpos[self._qa]
        b[6:12] = d.qvel[self._va]
        b[12] = d.qpos[self._finger] / FINGER_CLOSED
        b[13] = d.ctrl[self.robot._grip] / 255.0
        b[14:17] = d.site_xpos[self._tcp_site]
        mujoco.mju_mat2Quat(b[17:21], d.site_xmat[self._tcp_site])
        state = self.config.obs_mode == "state"
        if state:
            b[21:28] = d.qpos[self._cube_adr : self._cube_adr + 7]
        np.clip(b, self._obs_lo, self._obs_hi, out=b)
        f = b.astype(np.float32)
        obs = {"joint_pos": f[0:6], "joint_vel": f[6:12], "gripper": f[12:14], "tcp_pose": f[14:21]}
        if state:
            obs["cube_pose"] = f[21:28]
        else:
            obs["events"] = self._window.counts()
            obs["depth"] = self._depth()
        return obs

    def _info(self, phase: str | None = None, success: bool = False) -> dict[str, Any]:
        if phase is None:
            phase = self._contact_state()[0]
        return {
            "is_success": bool(success),
            "cube_pose": self.cube_pose(),
            "contact_phase": phase,
            "sim_time": float(self.data.time - self._t0),
            "ik_ok": bool(self._ik_ok),
        }
