"""Simulated static checkerboard captures for event-camera calibration (intrinsic and hand-eye).

Intrinsic captures: the event camera sits at the world origin looking down -z (MuJoCo
convention; OpenCV +z is the same ray); a printed board (black ink 0.04, paper 0.85 reflectance,
a one-square white margin) is placed by a mocap body at random poses in view:

* distance 0.6-1.5 m along the optical axis (75 mm squares are 28-70 px wide),
* tilt 0-35 deg about a random in-plane axis, roll -20..20 deg about the optical axis,
* lateral offset uniform while the inner-corner area plus half a square stays 15 px inside
  the image (the white margin may leave the view).

Lighting is the thesis lab's: a 0.7 key light along the view direction plus 0.15 ambient fill.
"""

from __future__ import annotations

import math

import cv2
import mujoco
import numpy as np

from evgrasp.assets.models import compile_spec
from evgrasp.core.surface import print_reflectance
from evgrasp.envs.cameras import MJ_TO_CV, camera_intrinsics
from evgrasp.envs.errors import SceneError
from evgrasp.envs.experiment_scenes import add_event_camera
from evgrasp.perception.board_detection import Board


def board_texture(board: Board, px_per_square: int = 64) -> np.ndarray:
    """The print of ``board`` (black ink squares on white paper, one-square margin), rows
    along -y of the board frame. Shape (H, W, 3) uint8."""
    nx, ny = board.squares[0] + 2, board.squares[1] + 2
    values = np.ones((ny, nx))  # print values: 1 bare paper, 0 full ink
    for j in range(board.squares[1]):
        for i in range(board.squares[0]):
            if (i + j) % 2 == 0:
                values[ny - 2 - j, 1 + i] = 0.0
    cells = print_reflectance(values)
    img = np.kron(cells, np.ones((px_per_square, px_per_square)))
    return np.round(np.repeat(img[..., None], 3, axis=2) * 255).astype(np.uint8)


def add_board_geom(spec: mujoco.MjSpec, body, board: Board, name: str = "board") -> None:
    img = board_texture(board)
    tex = spec.add_texture(name=f"{name}_tex", type=mujoco.mjtTexture.mjTEXTURE_2D,
                           width=img.shape[1], height=img.shape[0], nchannel=3)  # fmt: skip
    tex.colorspace = mujoco.mjtColorSpace.mjCOLORSPACE_LINEAR
    tex.data = img.tobytes()
    mat = spec.add_material(name=f"{name}_mat", specular=0.0, shininess=0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    sx, sy = board.size
    body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[sx / 2, sy / 2, 0.001],
                  pos=[0, 0, -0.001], material=mat.name, contype=0, conaffinity=0)  # fmt: skip


def intrinsic_scene(board: Board) -> mujoco.MjModel:
    """Camera at the origin looking down -z; the board on a mocap body ``board_body``."""
    spec = mujoco.MjSpec.from_string(
        "<mujoco><visual><headlight ambient='0 0 0' diffuse='0 0 0' specular='0 0 0'/>"
        "<map znear='0.01' zfar='20'/><global offwidth='1280' offheight='960'/></visual>"
        "<worldbody><light name='key_light' directional='true' pos='0 0 1' dir='0 0 -1' "
        "diffuse='0.7 0.7 0.7' ambient='0.15 0.15 0.15' specular='0 0 0'/>"
        "<body name='camera_mount'/>"
        # A gray wall behind the board: a real lab is not pitch black (a black void would sit
        # in the dark-current noise regime of the sensor).
        "<geom name='wall' type='plane' size='5 5 0.1' pos='0 0 -3' rgba='0.3 0.3 0.3 1'/>"
        "</worldbody></mujoco>"
    )
    add_event_camera(spec, spec.body("camera_mount"))
    body = spec.worldbody.add_body(name="board_body", mocap=True, pos=[0, 0, -1.2])
    add_board_geom(spec, body, board)
    return compile_spec(spec)


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def sample_board_pose(rng: np.random.Generator, model: mujoco.MjModel, board: Board,
                      margin_px: float = 15.0, distance: tuple[float, float] = (0.6, 1.5),
                      ) -> np.ndarray:  # fmt: skip
    """A random in-view board pose in the OpenCV camera frame (camera at origin). (4, 4)."""
    intr = camera_intrinsics(model, "event_camera")
    # Inner corners plus half a square around them must be seen.
    ex = (board.squares[0] - 1) * board.square_size / 2
    ey = (board.squares[1] - 1) * board.square_size / 2
    outer = np.array([[-ex, -ey, 0], [ex, -ey, 0], [ex, ey, 0], [-ex, ey, 0]])
    for _ in range(1000):
        d = rng.uniform(*distance)
        tilt = math.radians(rng.uniform(0, 35))
        phi = rng.uniform(0, 2 * math.pi)
        roll = math.radians(rng.uniform(-20, 20))
        # Board z faces the camera: board normal along -z_cv.
        R = _rotation(np.array([0.0, 0.0, 1.0]), roll) @ np.diag([1.0, -1.0, -1.0])
        R = _rotation(np.array([math.cos(phi), math.sin(phi), 0.0]), tilt) @ R
        half_w, half_h = 0.5 * d * intr.width / intr.fx, 0.5 * d * intr.height / intr.fy
        t = np.array([rng.uniform(-1, 1) * half_w, rng.uniform(-1, 1) * half_h, d])
        pc = outer @ R.T + t
        if np.any(pc[:, 2] <= 0.2):
            continue
        uv = intr.project(pc)
        inside_x = margin_px < uv[:, 0].min() and uv[:, 0].max() < intr.width - margin_px
        inside_y = margin_px < uv[:, 1].min() and uv[:, 1].max() < intr.height - margin_px
        if inside_x and inside_y:
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R, t
            return T
    raise SceneError("could not place the board in view; is it larger than the field of view?")


def place_board(model: mujoco.MjModel, data: mujoco.MjData, T_cam_board: np.ndarray) -> None:
    """Put the mocap board at a pose given in the OpenCV camera frame (camera at origin)."""
    cam_R = data.cam_xmat[model.cam("event_camera").id].reshape(3, 3) @ MJ_TO_CV
    cam_p = data.cam_xpos[model.cam("event_camera").id]
    R = cam_R @ T_cam_board[:3, :3]
    p = cam_p + cam_R @ T_cam_board[:3, 3]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, R.ravel())
    mid = model.body("board_body").mocapid[0]
    data.mocap_pos[mid] = p
    data.mocap_quat[mid] = quat
    mujoco.mj_forward(model, data)


def board_radiance_levels(radiance: np.ndarray, T_cam_board: np.ndarray, board: Board,
                          K: np.ndarray, supersample: int = 1) -> tuple[float, float]:  # fmt: skip
    """Median radiance of the board's black and of its white squares in one pinhole render.

    The simulated stand-in for holding a sheet of the board's ink and of its paper in front of
    the camera under the same light (the two flat-field surfaces).

    Args:
        radiance: Pinhole render, (s H, s W, 3) or (s H, s W).
        T_cam_board: Board pose in the OpenCV camera frame. (4, 4).
        K: Pinhole camera matrix at the sensor resolution. (3, 3).
        supersample: The render's supersampling factor s.
    """
    gray = radiance.mean(axis=2) if radiance.ndim == 3 else radiance
    s = supersample
    ex = (board.squares[0] - 2) * board.square_size / 2
    ey = (board.squares[1] - 2) * board.square_size / 2
    pts = np.array([[-ex, -ey, 0], [ex, -ey, 0], [ex, ey, 0], [-ex, ey, 0]]) @ T_cam_board[:3, :3].T
    pts = pts + T_cam_board[:3, 3]
    uv = (pts @ K.T)[:, :2] / pts[:, 2:3]
    uv_fine = s * (uv + 0.5) - 0.5
    mask = np.zeros(gray.shape, np.uint8)
    cv2.fillConvexPoly(mask, np.round(uv_fine).astype(np.int32), 1)
    vals = gray[mask.astype(bool)]
    if vals.size < 100:
        raise SceneError("the board is not in view of this render")
    # Squares are half black, half white: split at the middle of the two populations.
    lo, hi = np.percentile(vals, [5, 95])
    if hi <= 1.5 * lo:
        raise SceneError("the board shows no black-white contrast in this render")
    thr = 0.5 * (lo + hi)
    return float(np.median(vals[vals < thr])), float(np.median(vals[vals >= thr]))
