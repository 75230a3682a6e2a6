"""MuJoCo scenes of the thesis's static-response experiments, under the scene's own lights.

Every scene is built from ``scene.xml`` (same table, key and fill lights: the "thesis lab"
lighting) with the robot left out, and viewed by the event camera from the overhead mount
(straight down, EVK1-VGA intrinsics). Printed sheets are textured boxes whose texture values
are reflectances; tape and bag are thin transparent, strongly specular layers (geom group 1,
like the cube).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from evgrasp.assets import asset_path
from evgrasp.assets.models import compile_spec, world_spec
from evgrasp.core import surface
from evgrasp.envs.errors import SceneError
from evgrasp.envs.gl_load_order import prepare_gl
from evgrasp.envs.scene import TRANSPARENT_GROUP, SceneOptions, build_spec

CAMERA_HEIGHT = 0.35
"""Height of the overhead event camera above the table for the printed-sheet scenes, [m]."""
SHEET_SIZE = (0.50, 0.40)
"""Printed sheet / plate extent (x, y) in [m]; larger than the camera's view at 0.35 m."""
PAPER_WHITE = surface.PAPER_WHITE
"""Reflectance of white office paper (:mod:`evgrasp.core.surface`)."""
INK_BLACK = surface.INK_FLOOR
"""Reflectance of full black ink (and of the black plastic plate)."""


@dataclass(frozen=True)
class Region:
    """A named pixel region of an experiment view (boolean mask, shape (H, W))."""

    name: str
    mask: np.ndarray


def _world_spec() -> mujoco.MjSpec:
    spec = world_spec(robot=False)
    for name in ("cube", "sponge"):
        spec.delete(spec.body(name))
    mount = spec.body("overhead_mount")
    mount.pos = [mount.pos[0], mount.pos[1], CAMERA_HEIGHT]
    opts = SceneOptions()
    spec.light("key_light").diffuse = [opts.light_intensity] * 3
    spec.light("fill_light").diffuse = [opts.fill_intensity] * 3
    add_event_camera(spec, mount)
    return spec


def add_event_camera(spec: mujoco.MjSpec, mount) -> None:
    gripper = mujoco.MjSpec.from_file(str(asset_path("ur5e", "gripper.xml")))
    cam = gripper.camera("event_camera")
    mount.add_camera(
        name="event_camera",
        pos=[0.0, 0.0, 0.0],
        quat=[1.0, 0.0, 0.0, 0.0],
        resolution=cam.resolution,
        sensor_size=cam.sensor_size,
        focal_pixel=cam.focal_pixel,
        principal_pixel=cam.principal_pixel,
    )


def _add_sheet(spec: mujoco.MjSpec, name: str, image: np.ndarray, pos, size, z: float) -> None:
    """A flat printed sheet: ``image`` (rows along -y, columns along +x) of reflectances."""
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise SceneError(f"sheet image must be (H, W, 3) uint8, got {img.shape} {img.dtype}")
    tex = spec.add_texture(
        name=f"{name}_tex",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        width=img.shape[1],
        height=img.shape[0],
        nchannel=3,
    )
    tex.colorspace = mujoco.mjtColorSpace.mjCOLORSPACE_LINEAR
    tex.data = np.ascontiguousarray(img).tobytes()
    mat = spec.add_material(name=f"{name}_mat", specular=0.0, shininess=0.0, reflectance=0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    spec.worldbody.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[size[0] / 2, size[1] / 2, 0.0005],
        pos=[pos[0], pos[1], z + 0.0005],
        material=mat.name,
    )


def _sheet_center(spec: mujoco.MjSpec) -> tuple[float, float]:
    mount = spec.body("overhead_mount").pos
    return float(mount[0]), float(mount[1])


def patch_layout(n: int, cols: int = 4) -> list[tuple[float, float, float, float]]:
    """Patch rectangles (x0, y0, x1, y1) in sheet coordinates [m], centred, in reading order."""
    rows = -(-n // cols)
    side, gap = 0.065, 0.025
    width = cols * side + (cols - 1) * gap
    height = rows * side + (rows - 1) * gap
    out = []
    for k in range(n):
        r, c = divmod(k, cols)
        x0 = -width / 2 + c * (side + gap)
        y1 = height / 2 - r * (side + gap)
        out.append((x0, y1 - side, x0 + side, y1))
    return out


def _raster(rects_values, background: tuple[float, float, float], px_per_m: int = 1000):
    """Texture image of the sheet with rectangles of given RGB reflectance. (H, W, 3) uint8."""
    w, h = int(SHEET_SIZE[0] * px_per_m), int(SHEET_SIZE[1] * px_per_m)
    img = np.empty((h, w, 3), np.float32)
    img[:] = background
    for (x0, y0, x1, y1), rgb in rects_values:
        c0, c1 = int((x0 + SHEET_SIZE[0] / 2) * px_per_m), int((x1 + SHEET_SIZE[0] / 2) * px_per_m)
        # Texture rows run from +y (top) to -y.
        r0, r1 = int((SHEET_SIZE[1] / 2 - y1) * px_per_m), int((SHEET_SIZE[1] / 2 - y0) * px_per_m)
        img[r0:r1, c0:c1] = rgb
    return np.round(np.clip(img, 0, 1) * 255).astype(np.uint8)


def gray_reflectance(gray: np.ndarray) -> np.ndarray:
    """Reflectance of a printed (sRGB) gray value, 0 = full black ink, 255 = bare paper
    (:func:`evgrasp.core.surface.print_reflectance`)."""
    return surface.print_reflectance(np.asarray(gray, dtype=float) / 255.0).astype(float)


def gray_patch_scene(grays: list[int]) -> mujoco.MjModel:
    """Dark gray patches (given gray values) printed on white paper."""
    spec = _world_spec()
    rects = patch_layout(len(grays))
    refl = gray_reflectance(np.array(grays))
    img = _raster([(r, (v, v, v)) for r, v in zip(rects, refl, strict=True)], (PAPER_WHITE,) * 3)
    _add_sheet(spec, "sheet", img, _sheet_center(spec), SHEET_SIZE, 0.0)
    return compile_spec(spec)


def colour_paper_scene(channel: int) -> mujoco.MjModel:
    """A paper printed with one RGB channel at 255 (others at 0): 0 red, 1 green, 2 blue."""
    if channel not in (0, 1, 2):
        raise SceneError(f"channel must be 0, 1 or 2, got {channel}")
    spec = _world_spec()
    rgb = [INK_BLACK] * 3
    rgb[channel] = PAPER_WHITE
    img = _raster([], tuple(rgb))
    _add_sheet(spec, "sheet", img, _sheet_center(spec), SHEET_SIZE, 0.0)
    return compile_spec(spec)


def reflectance_scene() -> mujoco.MjModel:
    """Rough black plastic plate; scotch tape across the middle; the right third under a bag."""
    spec = _world_spec()
    cx, cy = _sheet_center(spec)
    img = _raster([], (INK_BLACK,) * 3)
    _add_sheet(spec, "plate", img, (cx, cy), SHEET_SIZE, 0.0)
    spec.add_material(name="film", rgba=[0.95, 0.95, 0.95, 0.35], specular=1.0, shininess=0.9)
    spec.add_material(name="tape", rgba=[0.92, 0.92, 0.9, 0.3], specular=1.0, shininess=0.9)
    layer = {"type": mujoco.mjtGeom.mjGEOM_BOX, "group": TRANSPARENT_GROUP, "contype": 0,
             "conaffinity": 0}  # fmt: skip
    # Tape: a 48 mm strip along y through the centre of the bare part.
    spec.worldbody.add_geom(name="tape", size=[0.024, SHEET_SIZE[1] / 2, 0.0002],
                            pos=[cx - 0.05, cy, 0.0013], material="tape", **layer)  # fmt: skip
    # Bag: a transparent film over the right part of the plate.
    spec.worldbody.add_geom(name="bag", size=[0.08, SHEET_SIZE[1] / 2, 0.0003],
                            pos=[cx + 0.17, cy, 0.0016], material="film", **layer)  # fmt: skip
    return compile_spec(spec)


def cube_scene(options: SceneOptions | None = None) -> mujoco.MjModel:
    """The grasp scene (transparent cube on the black sponge), event camera overhead."""
    opts = (options or SceneOptions()).with_(camera_mount="overhead")
    return compile_spec(build_spec(opts))


def geom_mask(model: mujoco.MjModel, data: mujoco.MjData, geom: str, camera: str = "event_camera",
              erode: int = 0) -> np.ndarray:  # fmt: skip
    """Pixels where ``geom`` is the nearest surface seen by ``camera``. (H, W) bool."""
    import cv2

    gid = model.geom(geom).id
    cid = model.cam(camera).id
    w, h = (int(v) for v in model.cam_resolution[cid])
    prepare_gl()  # before the first GL context: see gl_load_order
    r = mujoco.Renderer(model, h, w)
    try:
        r.enable_segmentation_rendering()
        r.update_scene(data, camera)
        seg = r.render()
    finally:
        r.close()
    mask = (seg[..., 0] == gid) & (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM)
    if erode > 0:
        k = np.ones((2 * erode + 1, 2 * erode + 1), np.uint8)
        mask = cv2.erode(mask.astype(np.uint8), k).astype(bool)
    return mask
