"""Algorithm 1 on simulated static checkerboard captures (the calibration issue, first part)."""

from __future__ import annotations

import cv2
import mujoco
import numpy as np
import pytest

from evgrasp.envs.calibration_scenes import intrinsic_scene, place_board, sample_board_pose
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.perception.board_detection import MODES, Board, detect_board, enhance
from evgrasp.perception.errors import PerceptionError
from evgrasp.perception.events import EventEmulator


@pytest.fixture(scope="module")
def capture():
    board = Board()
    model = intrinsic_scene(board)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    T = sample_board_pose(np.random.default_rng(3), model, board)
    place_board(model, data, T)
    renderer = SceneRenderer(model)
    radiance = renderer.radiance(data)
    renderer.close()
    em = EventEmulator(seed=5)
    em.reset(radiance)
    counts = em.accumulate_static(radiance, 20.0)
    spec = Board()
    cols, rows = spec.pattern
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * board.square_size
    pts = np.hstack([grid, np.zeros((len(grid), 1))]) + board.inner_corner_origin()
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    truth, _ = cv2.projectPoints(pts, rvec, T[:3, 3], em.preset.camera.K, em.preset.camera.dist)
    return counts, spec, truth.reshape(-1, 2)


@pytest.mark.parametrize("mode", MODES)
def test_board_found_with_subpixel_corners(capture, mode: str) -> None:
    counts, spec, truth = capture
    det = detect_board(counts, spec, mode)
    if mode == "fixed" and not det.found:
        pytest.skip("fixed kernels may miss a view (the thesis: 82 % of views)")
    assert det.found
    err = np.linalg.norm(det.corners[:, None] - truth[None], axis=2).min(axis=1)
    # The detector's own corners only start the X-junction fit (test_corner_model); with a
    # few counts per black pixel in 20 s (the thesis lab's light) they are good to < 1 px.
    assert np.sqrt(np.mean(err**2)) < 0.8 and err.max() < 2.0


def test_no_board_and_bad_frames(capture) -> None:
    counts, spec, _ = capture
    noise = np.random.default_rng(0).poisson(3.0, counts.shape)
    assert not detect_board(noise, spec, "extra").found
    assert not detect_board(np.zeros((480, 640)), spec, "extra").found
    with pytest.raises(PerceptionError, match="mode"):
        enhance(counts, "magic")
    with pytest.raises(PerceptionError, match="shape"):
        detect_board(np.zeros((2, 2, 2, 2)), spec)
