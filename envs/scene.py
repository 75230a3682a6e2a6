"""Build the evgrasp MuJoCo scene: UR5e + gripper + wrist cameras + table, sponge and object.

``assets/ur5e/scene.xml`` is the complete world (:mod:`evgrasp.assets.models`);
:func:`build_scene` applies :class:`SceneOptions` to it (object kind, size and pose, lights,
camera mount). The object is the ``cube`` of ``scene.xml`` or, for the other kinds of
:mod:`evgrasp.envs.objects`, the body ``object`` added in its place. The world frame is the
UR5e controller base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import mujoco
import numpy as np

from evgrasp.assets.arm import (  # noqa: F401  (re-exported: the scene's arm names)
    ARM_ACTUATORS,
    ARM_JOINTS,
    CAMERAS,
    GRIPPER_ACTUATOR,
    HOME_Q,
    PARK_Q,
    arm_actuator_indices,
    arm_dof_indices,
    arm_qpos_indices,
    contiguous,
)
from evgrasp.assets.models import compile_spec, world_spec
from evgrasp.envs.errors import SceneError
from evgrasp.envs.objects import add_object, check_kind, make_shape
from evgrasp.perception.object_shapes import KINDS, ObjectShape

TRANSPARENT_GROUP = 1
"""Geom group of transparent objects; hidden from the depth render."""

SPONGE_SIZE = (0.30, 0.20, 0.04)
"""Sponge extent (x, y, z) in [m]."""


@dataclass(frozen=True)
class SceneOptions:
    """Scene parameters. Lengths in [m], angles in [rad], light values are MuJoCo intensities.

    Attributes:
        cube_size: Cube edge length in [m] (default 50 mm acrylic).
        cube_density: Cube density in [kg/m^3] (PMMA: 1190).
        cube_xy: Object (cube) centre offset from the sponge centre in the sponge's x/y, in [m].
        cube_yaw: Object (cube) rotation about world z, in [rad].
        cube_alpha: Object (cube) opacity in (0, 1); well below 1 for a transparent object.
        include_cube: Put the object on the sponge (False: the empty scene, for false-positive
            tests).
        sponge_shade: Sponge reflectance (RGB value) in [0, 0.2]; black sponge is about 0.03.
        light_intensity: Diffuse intensity of the key light in [0, 2].
        light_direction: Unit-less (x, y, z) direction the key light points along (z < 0).
        fill_intensity: Diffuse intensity of the fill light in [0, 1].
        camera_mount: ``"wrist"`` (eye-in-hand bracket) or ``"overhead"`` (fixed above the sponge).
        overhead_height: Height of the overhead mount above the table top in [m].
        object: Object kind (:data:`~evgrasp.perception.object_shapes.KINDS`); ``"cube"`` is
            the cube of ``cube_size``, any other kind is the body ``object``.
        object_size: (width, height) of a non-cube object in [m] (see
            :class:`~evgrasp.perception.object_shapes.ObjectShape`); None: the kind's default.
    """

    cube_size: float = 0.05
    cube_density: float = 1190.0
    cube_xy: tuple[float, float] = (0.0, 0.0)
    cube_yaw: float = 0.0
    cube_alpha: float = 0.18
    include_cube: bool = True
    sponge_shade: float = 0.03
    light_intensity: float = 0.7
    light_direction: tuple[float, float, float] = (-0.06, 0.06, -1.0)
    fill_intensity: float = 0.15
    camera_mount: Literal["wrist", "overhead"] = "wrist"
    overhead_height: float = 0.45
    object: str = "cube"
    object_size: tuple[float, float] | None = None

    @property
    def shape(self) -> ObjectShape:
        """The object's shape (the cube's from ``cube_size``)."""
        if self.object == "cube":
            return ObjectShape("cube", self.cube_size, self.cube_size)
        return make_shape(self.object, self.object_size)

    def validate(self) -> None:
        """Raise :class:`SceneError` naming the first out-of-range option."""
        _check_range("cube_size", self.cube_size, 0.01, 0.085)
        _check_range("cube_density", self.cube_density, 100.0, 5000.0)
        _check_range("cube_alpha", self.cube_alpha, 0.0, 1.0)
        _check_range("sponge_shade", self.sponge_shade, 0.0, 0.2)
        _check_range("light_intensity", self.light_intensity, 0.0, 2.0)
        _check_range("fill_intensity", self.fill_intensity, 0.0, 1.0)
        _check_range("overhead_height", self.overhead_height, 0.15, 2.0)
        _check_range("cube_yaw", self.cube_yaw, -2 * math.pi, 2 * math.pi)
        check_kind(self.object, KINDS)
        if len(self.cube_xy) != 2:
            raise SceneError(f"cube_xy must have 2 values, got {len(self.cube_xy)}")
        half = self.cube_size / 2
        if self.object != "cube":
            half = self.shape.footprint_radius()
        for axis, value, limit in zip("xy", self.cube_xy, SPONGE_SIZE[:2], strict=True):
            if not math.isfinite(value) or abs(value) > limit / 2 - half:
                raise SceneError(
                    f"cube_xy.{axis}={value} puts the {self.object} off the sponge "
                    f"(|{axis}| must be <= {limit / 2 - half:.3f} m)"
                )
        d = np.asarray(self.light_direction, dtype=float)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or d[2] >= 0:
            raise SceneError(
                f"light_direction must be 3 finite values with z < 0, got {d.tolist()}"
            )
        if self.camera_mount not in ("wrist", "overhead"):
            raise SceneError(
                f"camera_mount must be 'wrist' or 'overhead', got {self.camera_mount!r}"
            )

    def with_(self, **changes) -> SceneOptions:
        """A copy with some fields changed (validated)."""
        out = replace(self, **changes)
        out.validate()
        return out


def _check_range(name: str, value: float, lo: float, hi: float) -> None:
    if not isinstance(value, int | float) or not math.isfinite(value) or not lo <= value <= hi:
        raise SceneError(f"{name}={value!r} is out of range [{lo}, {hi}]")


def sponge_top_z() -> float:
    """Height of the sponge's top face above the table top, in [m]."""
    return SPONGE_SIZE[2]


def build_spec(options: SceneOptions | None = None) -> mujoco.MjSpec:
    """The scene as an editable :class:`mujoco.MjSpec` (not compiled)."""
    options = options or SceneOptions()
    options.validate()
    spec = world_spec()
    _apply_options(spec, options)
    return spec


def build_scene(options: SceneOptions | None = None) -> mujoco.MjModel:
    """Compile the full scene. Raises :class:`SceneError` on invalid options."""
    return compile_spec(build_spec(options))


def _apply_options(spec: mujoco.MjSpec, o: SceneOptions) -> None:
    half = o.cube_size / 2
    cube_geom = spec.geom("cube")
    cube_body = spec.body("cube")
    if o.include_cube and o.object == "cube":
        cube_geom.size = [half, half, half]
        cube_geom.density = o.cube_density
        cube_geom.rgba = [0.85, 0.92, 1.0, o.cube_alpha]
        sponge = spec.body("sponge").pos
        cube_body.pos = [
            sponge[0] + o.cube_xy[0],
            sponge[1] + o.cube_xy[1],
            sponge[2] + SPONGE_SIZE[2] / 2 + half,
        ]
        cube_body.quat = [math.cos(o.cube_yaw / 2), 0.0, 0.0, math.sin(o.cube_yaw / 2)]
    else:
        spec.delete(cube_body)
    if o.include_cube and o.object != "cube":
        shape = o.shape
        sponge = spec.body("sponge").pos
        pos = [sponge[0] + o.cube_xy[0], sponge[1] + o.cube_xy[1],
               sponge[2] + SPONGE_SIZE[2] / 2 + shape.height_z / 2]  # fmt: skip
        add_object(spec, shape, pos, o.cube_yaw, o.cube_alpha, TRANSPARENT_GROUP)
    spec.geom("sponge").rgba = [o.sponge_shade, o.sponge_shade, o.sponge_shade, 1.0]
    key = spec.light("key_light")
    key.diffuse = [o.light_intensity] * 3
    d = np.asarray(o.light_direction, dtype=float)
    key.dir = (d / np.linalg.norm(d)).tolist()
    spec.light("fill_light").diffuse = [o.fill_intensity] * 3
    if o.camera_mount == "overhead":
        mount = spec.body("overhead_mount")
        mount.pos = [mount.pos[0], mount.pos[1], o.overhead_height]
        for name, y in (("event_camera", -0.03), ("depth_camera", 0.03)):
            cam = spec.camera(name)
            copy = mount.add_camera(
                name=name + "_tmp",
                pos=[0.0, y, 0.0],
                quat=[1.0, 0.0, 0.0, 0.0],  # looks straight down; image up = world +y
                resolution=cam.resolution,
                sensor_size=cam.sensor_size,
                focal_pixel=cam.focal_pixel,
                principal_pixel=cam.principal_pixel,
            )
            spec.delete(cam)
            copy.name = name


def reset_home(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Reset ``data`` to the ``home`` keyframe and run forward kinematics."""
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)


def sponge_top_world(model: mujoco.MjModel) -> float:
    """Height of the sponge's top face in the base frame, in [m]."""
    return float(model.body("sponge").pos[2] + SPONGE_SIZE[2] / 2)


def cube_lift(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Height of the cube's bottom above the sponge's top face, in [m] (0 when resting)."""
    half = float(model.geom("cube").size[0])
    return float(data.body("cube").xpos[2]) - half - sponge_top_world(model)


def object_body(model: mujoco.MjModel) -> str | None:
    """Name of the scene's object body: ``"cube"``, ``"object"`` or None (empty scene)."""
    for name in ("cube", "object"):
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) >= 0:
            return name
    return None


def object_joint(model: mujoco.MjModel) -> str:
    """Name of the object's free joint. Raises :class:`SceneError` in an empty scene."""
    body = object_body(model)
    if body is None:
        raise SceneError("the scene has no object")
    return "cube_joint" if body == "cube" else "object_joint"


def object_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the object's geoms (one for the cube, base and walls for a glass). (N,) int."""
    body = object_body(model)
    if body is None:
        return np.zeros(0, dtype=int)
    return np.flatnonzero(model.geom_bodyid == model.body(body).id)


def object_lift(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Height of the object's bottom above the sponge's top face, in [m] (0 when resting)."""
    if object_body(model) == "cube":
        return cube_lift(model, data)
    return float(data.site("object_bottom").xpos[2]) - sponge_top_world(model)


def object_yaw(data: mujoco.MjData, shape: ObjectShape) -> float | None:
    """The object's true yaw about world z modulo its symmetry period, in [rad]; None for a
    round object."""
    period = shape.yaw_period
    if period is None:
        return None
    name = "cube" if shape.kind == "cube" and _has_body(data.model, "cube") else "object"
    R = data.body(name).xmat.reshape(3, 3)
    return math.atan2(R[1, 0], R[0, 0]) % period


def _has_body(model: mujoco.MjModel, name: str) -> bool:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) >= 0


def apply_options(model: mujoco.MjModel, data: mujoco.MjData, o: SceneOptions) -> None:
    """Randomize a compiled scene in place (no recompile): cube pose, sponge shade and lights.

    ``model`` must contain a cube of ``o.cube_size``; other geometry options need
    :func:`build_scene`. Resets ``data`` to the ``home`` keyframe first.
    """
    o.validate()
    if not o.include_cube:
        raise SceneError("apply_options needs a scene with a cube; use build_scene otherwise")
    if o.object != "cube":
        _apply_object_options(model, data, o)
        return
    half = float(model.geom("cube").size[0])
    if abs(2 * half - o.cube_size) > 1e-9:
        raise SceneError(f"cube_size={o.cube_size} differs from the compiled cube ({2 * half})")
    reset_home(model, data)
    sponge = model.body("sponge").pos
    adr = model.joint("cube_joint").qposadr[0]
    data.qpos[adr : adr + 3] = [sponge[0] + o.cube_xy[0], sponge[1] + o.cube_xy[1],
                                sponge[2] + SPONGE_SIZE[2] / 2 + half]  # fmt: skip
    data.qpos[adr + 3 : adr + 7] = [math.cos(o.cube_yaw / 2), 0.0, 0.0, math.sin(o.cube_yaw / 2)]
    model.geom_rgba[model.geom("sponge").id] = [o.sponge_shade] * 3 + [1.0]
    model.geom_rgba[model.geom("cube").id, 3] = o.cube_alpha
    _apply_lights(model, data, o)


def _apply_lights(model: mujoco.MjModel, data: mujoco.MjData, o: SceneOptions) -> None:
    key, fill = model.light("key_light").id, model.light("fill_light").id
    model.light_diffuse[key] = [o.light_intensity] * 3
    d = np.asarray(o.light_direction, dtype=float)
    model.light_dir[key] = d / np.linalg.norm(d)
    model.light_diffuse[fill] = [o.fill_intensity] * 3
    mujoco.mj_forward(model, data)


def _apply_object_options(model: mujoco.MjModel, data: mujoco.MjData, o: SceneOptions) -> None:
    if not _has_body(model, "object"):
        raise SceneError(f"the compiled scene has no {o.object}; build it with build_scene")
    shape = o.shape
    bottom = model.site("object_bottom")
    half = -float(bottom.pos[2])
    if abs(2 * half - shape.height_z) > 1e-9:
        raise SceneError(f"{o.object} size {o.object_size} differs from the compiled object")
    reset_home(model, data)
    sponge = model.body("sponge").pos
    adr = model.joint("object_joint").qposadr[0]
    data.qpos[adr : adr + 3] = [sponge[0] + o.cube_xy[0], sponge[1] + o.cube_xy[1],
                                sponge[2] + SPONGE_SIZE[2] / 2 + half]  # fmt: skip
    data.qpos[adr + 3 : adr + 7] = [math.cos(o.cube_yaw / 2), 0.0, 0.0, math.sin(o.cube_yaw / 2)]
    model.geom_rgba[object_geoms(model), 3] = o.cube_alpha
    model.geom_rgba[model.geom("sponge").id] = [o.sponge_shade] * 3 + [1.0]
    _apply_lights(model, data, o)


def cube_yaw(data: mujoco.MjData) -> float:
    """The cube's true yaw about world z, modulo its 90 deg symmetry, in [rad] [0, pi/2)."""
    R = data.body("cube").xmat.reshape(3, 3)
    return math.atan2(R[1, 0], R[0, 0]) % (math.pi / 2)
