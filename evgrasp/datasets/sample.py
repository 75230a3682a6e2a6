"""One labelled dataset sample: a randomized static scene seen by the wrist cameras.

Sample ``i`` of a dataset depends only on ``(seed, i)`` (its generator is
``numpy.random.default_rng([seed, i])``), never on which worker or in which order it was made.
A sample: the scene randomized as in ``evgrasp detect`` plus cube size (one of
:data:`CUBE_SIZES`), cube opacity, fill light, illuminance and the sensor's pixel parameters
around the preset, and the camera pose around the observation pose; a static event recording of
``duration`` seconds from the wrist event camera; the depth image; optionally the RGB render;
labels: cube pose in the base and event-camera frames (OpenCV convention), the cube's mask and
box in the event image, both cameras' intrinsics and poses, and every randomization value.

``object`` other than ``"cube"`` (a kind or ``random``): the sample's object kind and size are
drawn instead of the cube size (:func:`~evgrasp.envs.objects.sample_shape`), and the labels
name them (``object``, ``object_size_m``) with ``T_base_object``, ``T_cam_object`` and
``object_box_xyxy`` in place of the cube's keys; the mask is the object's silhouette.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np

from evgrasp.envs.cameras import camera_intrinsics, camera_pose_world
from evgrasp.envs.objects import sample_shape
from evgrasp.envs.observation import observation_pose
from evgrasp.envs.randomization import sample_scene
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.scene import SceneOptions, object_body
from evgrasp.envs.sim_robot import MujocoRobot
from evgrasp.envs.world import SimScene
from evgrasp.perception.events import EVENT_DTYPE, EventEmulator, get_preset

CUBE_SIZES = (0.04, 0.045, 0.05, 0.055, 0.06)
"""Cube edge lengths a sample draws from, in [m] (a fixed set: one compiled scene each)."""
LUX_RANGE = (0.5, 2.0)
"""Scene illuminance as a factor of the preset's, drawn log-uniformly."""
CAMERA_OFFSET = 0.03
"""Largest x / y shift of the observation pose, in [m]."""


@dataclass(frozen=True)
class SampleConfig:
    """What every sample of a dataset shares. Times in [s]."""

    seed: int = 0
    duration: float = 2.0
    preset: str = "evk1-vga"
    rgb: bool = False
    object: str = "cube"


@dataclass
class Sample:
    """Arrays of one sample and its labels (JSON-serializable).

    Attributes:
        events: Static events, :data:`~evgrasp.perception.events.EVENT_DTYPE`, sorted by t [us].
        depth: Measured depth in [m] (0 = no return), shape (H, W) of the depth camera.
        mask: Cube silhouette in the event image (1 inside), shape (480, 640) uint8.
        rgb: Event camera's RGB render (H, W, 3) uint8, or None.
        labels: Everything else (see :func:`make_sample`).
    """

    events: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    rgb: np.ndarray | None
    labels: dict


class SampleMaker:
    """Makes samples; keeps one compiled scene (and renderer) per cube size between them."""

    def __init__(self, config: SampleConfig) -> None:
        self.config = config
        self.preset = get_preset(config.preset)
        self._worlds: dict[tuple, tuple[SimScene, SceneRenderer]] = {}

    def close(self) -> None:
        for _, renderer in self._worlds.values():
            renderer.close()
        self._worlds.clear()

    def _world(self, key) -> tuple[SimScene, SceneRenderer]:
        """The scene of cube size ``key`` (a float), or of a (kind, width, height) shape; one
        non-cube shape is kept (their sizes are continuous)."""
        if key not in self._worlds:
            if isinstance(key, tuple):
                for k in [k for k in self._worlds if isinstance(k, tuple)]:
                    self._worlds.pop(k)[1].close()
                kind, w, h = key
                opts = SceneOptions(object=kind, object_size=(w, h))
            else:
                opts = SceneOptions(cube_size=key)
            scene = SimScene.build(opts)
            self._worlds[key] = (scene, SceneRenderer(scene.model))
        return self._worlds[key]

    def make(self, index: int) -> Sample:
        """Sample ``index`` (depends only on the dataset seed and ``index``)."""
        c = self.config
        rng = np.random.default_rng([c.seed, index])
        shape = None
        if c.object == "cube":
            size = float(CUBE_SIZES[int(rng.integers(len(CUBE_SIZES)))])
            key, kind_options = size, {"cube_size": size}
        else:
            shape = sample_shape(rng, c.object)
            size = shape.width
            if shape.kind == "cube":
                key, kind_options = size, {"cube_size": size}
            else:
                key = (shape.kind, shape.width, shape.height)
                kind_options = {"object": shape.kind, "object_size": (shape.width, shape.height)}
        base = SceneOptions(
            **kind_options,
            cube_alpha=float(rng.uniform(0.12, 0.25)),
            fill_intensity=float(rng.uniform(0.05, 0.3)),
        )
        options = sample_scene(rng, base)
        lux = self.preset.scene_lux * math.exp(rng.uniform(*np.log(LUX_RANGE)))
        pixel = _sensor_around(self.preset.pixel, rng)
        offset = tuple(float(v) for v in rng.uniform(-CAMERA_OFFSET, CAMERA_OFFSET, 2))
        scene, renderer = self._world(key)
        scene.apply(options)
        model, data = scene.model, scene.data
        robot = MujocoRobot(model, data)
        robot.place(observation_pose(model, offset))
        robot.set_gripper(0)
        mujoco.mj_forward(model, data)
        mujoco.mj_step(model, data, nstep=300)  # the cube settles into the sponge
        emulator = EventEmulator(
            self.preset.with_(pixel=pixel), scene_lux=lux, seed=int(rng.integers(2**63))
        )
        radiance = renderer.radiance(data)
        emulator.reset(radiance)
        chunks = list(emulator.static(radiance, c.duration))
        events = np.concatenate(chunks) if chunks else np.zeros(0, EVENT_DTYPE)
        depth = renderer.depth(data, rng)
        rgb = renderer.rgb(data, "event_camera").copy() if c.rgb else None
        T_world_cam = camera_pose_world(model, data, "event_camera")
        T_world_depth = camera_pose_world(model, data, "depth_camera")
        body = object_body(model)
        T_world_cube = np.eye(4)
        T_world_cube[:3, :3] = data.body(body).xmat.reshape(3, 3)
        T_world_cube[:3, 3] = data.body(body).xpos
        T_cam_cube = np.linalg.inv(T_world_cam) @ T_world_cube
        camera = self.preset.camera
        if shape is None:
            mask, box = cube_mask(camera, T_cam_cube, size)
        else:
            mask, box = object_mask(camera, T_cam_cube, shape)
        labels = {
            "index": index,
            "seed": c.seed,
            "duration_s": c.duration,
            "preset": self.preset.name,
            "cube_size_m": size,
            "T_base_cube": T_world_cube.tolist(),
            "T_cam_cube": T_cam_cube.tolist(),
            "cube_box_xyxy": box,
            "T_base_event_camera": T_world_cam.tolist(),
            "T_base_depth_camera": T_world_depth.tolist(),
            "event_intrinsics": camera.as_dict(),
            "depth_intrinsics": camera_intrinsics(model, "depth_camera").as_dict(),
            "scene": dataclasses.asdict(options),
            "scene_lux": lux,
            "pixel": dataclasses.asdict(pixel),
            "camera_offset_m": list(offset),
            "events": len(events),
        }
        if shape is not None:
            labels = _object_labels(labels, shape)
        return Sample(events, depth.astype(np.float32), mask, rgb, labels)


def _sensor_around(p, rng: np.random.Generator):
    """The preset's pixel parameters with thresholds, noise gain and leak spread around them."""
    return dataclasses.replace(
        p,
        theta_on=p.theta_on * float(rng.uniform(0.9, 1.1)),
        theta_off=p.theta_off * float(rng.uniform(0.9, 1.1)),
        noise_bandwidth_max=p.noise_bandwidth_max * float(rng.uniform(0.8, 1.25)),
        leak_rate=p.leak_rate * float(rng.uniform(0.7, 1.4)),
    )


def _object_labels(labels: dict, shape) -> dict:
    """The cube's label keys renamed for an object, with its kind and size."""
    out = {}
    for k, v in labels.items():
        if k == "cube_size_m":
            out["object"] = shape.kind
            out["object_size_m"] = [shape.width, shape.height]
        else:
            out[k.replace("cube", "object")] = v
    return out


def object_mask(camera, T_cam_object: np.ndarray, shape) -> tuple[np.ndarray, list[int]]:
    """An object's silhouette in the (distorted) image: the convex hull of its
    :meth:`~evgrasp.perception.object_shapes.ObjectShape.hull_points` projected with the lens
    distortion; and its box ``[x0, y0, x1, y1]`` [px] (``[0, 0, 0, 0]`` behind the camera)."""
    pts = shape.hull_points() @ T_cam_object[:3, :3].T + T_cam_object[:3, 3]
    return _hull_mask(camera, pts)


def cube_mask(camera, T_cam_cube: np.ndarray, size: float) -> tuple[np.ndarray, list[int]]:
    """The cube's silhouette in the (distorted) image: the convex hull of its corners projected
    with the lens distortion; and its box
    ``[x0, y0, x1, y1]`` in [px] (empty box ``[0, 0, 0, 0]`` when it is behind the camera)."""
    h = size / 2
    corners = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    return _hull_mask(camera, corners @ T_cam_cube[:3, :3].T + T_cam_cube[:3, 3])


def _hull_mask(camera, pts: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """Mask and box of the projected convex hull of camera-frame points (N, 3) [m]."""
    mask = np.zeros((camera.height, camera.width), np.uint8)
    if np.any(pts[:, 2] <= 0):
        return mask, [0, 0, 0, 0]
    # The event image is distorted (the emulator applies the lens): so is the silhouette.
    uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), camera.K, camera.dist)
    uv = uv.reshape(-1, 2)
    hull = cv2.convexHull(np.round(uv * 16).astype(np.int32))
    cv2.fillConvexPoly(mask, hull, 1, lineType=cv2.LINE_8, shift=4)
    ys, xs = np.nonzero(mask)
    box = (
        [int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1] if xs.size else [0] * 4
    )
    return mask, box
