"""Camera intrinsics/extrinsics in OpenCV convention, checked by projecting rendered points."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy import ndimage

from evgrasp.assets.models import compile_spec
from evgrasp.envs import SceneOptions, build_spec
from evgrasp.envs.cameras import (
    camera_intrinsics,
    camera_pose_world,
    camera_to_flange,
    site_pose_world,
    world_to_pixels,
)
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.scene import reset_home

MARKERS = np.array([[0.05, 0.52, 0.045], [-0.06, 0.45, 0.045], [0.02, 0.58, 0.06]])


def _scene_with_markers(mount: str):
    spec = build_spec(SceneOptions(camera_mount=mount, include_cube=False))
    mat = spec.add_material(name="marker_red", rgba=[1, 0, 0, 1], emission=1.0, specular=0.0)
    for i, p in enumerate(MARKERS):
        spec.worldbody.add_geom(
            name=f"marker{i}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[0.004, 0, 0],
            pos=p.tolist(),
            material=mat.name,
            contype=0,
            conaffinity=0,
        )
    model = compile_spec(spec)
    data = mujoco.MjData(model)
    reset_home(model, data)
    return model, data


@pytest.mark.parametrize("mount", ["wrist", "overhead"])
@pytest.mark.parametrize("camera", ["event_camera", "depth_camera"])
def test_projection_of_rendered_points(mount: str, camera: str) -> None:
    model, data = _scene_with_markers(mount)
    renderer = SceneRenderer(model)
    img = renderer.rgb(data, camera).astype(int)
    renderer.close()
    red = (img[..., 0] > 200) & (img[..., 1] < 40) & (img[..., 2] < 40)
    labels, n = ndimage.label(red)
    assert n == len(MARKERS), f"found {n} markers"
    found = np.array(ndimage.center_of_mass(red, labels, range(1, n + 1)))[:, ::-1]
    intr = camera_intrinsics(model, camera)
    predicted = world_to_pixels(intr, camera_pose_world(model, data, camera), MARKERS)
    # centre_of_mass of pixel indices is in OpenCV's convention (pixel centres at integers).
    errors = [np.min(np.linalg.norm(found - p, axis=1)) for p in predicted]
    print(f"{mount} {camera}: max projection error {max(errors):.3f} px")
    assert max(errors) <= 0.5, f"projection errors {np.round(errors, 3)} px"


def test_event_camera_intrinsics_match_evk1() -> None:
    model, _ = _scene_with_markers("wrist")
    intr = camera_intrinsics(model, "event_camera")
    assert (intr.width, intr.height) == (640, 480)
    np.testing.assert_allclose(
        [intr.fx, intr.fy, intr.cx, intr.cy], [552, 568, 311, 251], atol=1e-3
    )
    depth = camera_intrinsics(model, "depth_camera")
    hfov = np.degrees(2 * np.arctan(depth.width / 2 / depth.fx))
    vfov = np.degrees(2 * np.arctan(depth.height / 2 / depth.fy))
    assert abs(hfov - 87) < 1 and abs(vfov - 58) < 1


def test_camera_to_flange_is_constant_and_opencv() -> None:
    model, data = _scene_with_markers("wrist")
    T_fc = camera_to_flange(model, "event_camera")
    assert T_fc.shape == (4, 4)
    np.testing.assert_allclose(T_fc[:3, :3] @ T_fc[:3, :3].T, np.eye(3), atol=1e-9)
    mujoco.mj_forward(model, data)
    T_world = site_pose_world(model, data, "flange") @ T_fc
    np.testing.assert_allclose(T_world, camera_pose_world(model, data, "event_camera"), atol=1e-9)
    # OpenCV z (optical axis) points roughly along the tool axis (flange z), 15 deg tilt.
    angle = np.degrees(np.arccos(T_fc[2, 2]))
    assert abs(angle - 15) < 0.1
