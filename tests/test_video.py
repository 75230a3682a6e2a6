"""The demo video: composite frames (external view | event frame with the detection | depth)
with a caption, as a user sees them in the MP4."""

from __future__ import annotations

import argparse

import cv2
import numpy as np
import pytest

from evgrasp.envs.video import CAPTION_H, FPS, PANEL


def _demo_video(tmp_path, episodes: int):
    from evgrasp.jobs.demo import cmd_demo

    path = tmp_path / "demo.mp4"
    args = argparse.Namespace(
        episodes=episodes,
        seed=0,
        accumulate=2.0,
        video=str(path),
        video_episodes=episodes,
        oracle=False,
        quiet=True,
        json=True,
    )
    result = cmd_demo(args)
    frames, fps = _frames(path)
    return result, frames, fps


def _frames(path) -> tuple[list[np.ndarray], float]:
    """The MP4's frames (RGB) and its frame rate."""
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f[..., ::-1])
    return frames, cap.get(cv2.CAP_PROP_FPS)


def _check(frames, result) -> None:
    h, w = PANEL
    assert frames and frames[0].shape == (h + CAPTION_H, 3 * w, 3)
    # Real time: one frame per 1/FPS s of simulated time, plus the end cards.
    assert len(frames) >= 0.9 * result["sim_seconds"] * FPS
    drawn = []
    for f in frames:
        panel = f[:h, w : 2 * w].astype(int)
        colored = (np.abs(panel[..., 0] - panel[..., 1]) > 60) | (
            np.abs(panel[..., 1] - panel[..., 2]) > 60
        )
        drawn.append(int(colored.sum()))
    # Before the first static window the event panel is blank; after it, the detection's
    # outlines (hull, fitted box, estimate, truth) are drawn on it.
    assert drawn[0] == 0 and max(drawn) > 500
    caption = frames[len(frames) // 2][h:].astype(int)
    assert (caption.max(axis=2) > 200).sum() > 300  # text in the caption band
    end = frames[-1][h:]
    green = (end[..., 1] > 180) & (end[..., 0] < 150)
    assert green.sum() > 200  # the outcome card: SUCCESS in green


def test_demo_video_shows_detection_and_caption(tmp_path) -> None:
    result, frames, fps = _demo_video(tmp_path, 1)
    assert result["successes"] == 1 and fps == FPS
    _check(frames, result)


@pytest.mark.slow
def test_three_episode_demo_video(tmp_path) -> None:
    result, frames, _ = _demo_video(tmp_path, 3)
    assert result["successes"] == 3
    _check(frames, result)


def test_run_video_against_the_ur_rtde_emulator(tmp_path) -> None:
    """``evgrasp run --video`` on the ur_rtde backend (our loopback controller): the same
    composite, the event panel with the detection, the caption and the outcome card."""
    from test_ur_rtde import Emulator, _config, _run

    em = Emulator()
    try:
        path = tmp_path / "run.mp4"
        rc, res, err = _run(_config(tmp_path, em.host), "--execute", "--yes", "--video", str(path))
    finally:
        em.stop()
    assert rc == 0 and res["success"] and res["video"] == str(path), err
    frames, _ = _frames(path)
    h, w = PANEL
    assert len(frames) > 5 * FPS and frames[0].shape == (h + CAPTION_H, 3 * w, 3)
    drawn = [
        int((np.abs(f[:h, w : 2 * w, 0].astype(int) - f[:h, w : 2 * w, 1]) > 60).sum())
        for f in frames
    ]
    assert drawn[0] == 0 and max(drawn) > 500
    end = frames[-1][h:]
    assert ((end[..., 1] > 180) & (end[..., 0] < 150)).sum() > 200  # SUCCESS in green
    # A bad --video is a one-line error before anything runs.
    rc, _, err = _run(_config(tmp_path, "127.0.0.9"), "--video", str(tmp_path / "v.avi"))
    assert rc == 2 and ".mp4" in err and "Traceback" not in err
