"""Checkerboard corner error against the simulation's ground truth, per refinement method.

python scripts/corner_accuracy.py --views 16 --seed 0 [--json]

Each view is a 20 s static capture (EVK1-VGA, lens distortion on, 2x supersampled render);
the true corners are the board's inner corners projected through the preset's camera model.
Methods: ``cornerSubPix`` on log counts (the detector's own refinement), the X-junction model
fit without and with the two-point flat field.
"""

from __future__ import annotations

import argparse
import json

import cv2
import mujoco
import numpy as np

from evgrasp.envs.calibration_scenes import (
    board_radiance_levels,
    intrinsic_scene,
    place_board,
    sample_board_pose,
)
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.jobs.calibration import SUPERSAMPLE, simulate_flat_field
from evgrasp.perception.board_detection import Board, detect_board
from evgrasp.perception.corner_model import fit_corners
from evgrasp.perception.events import EventEmulator


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--accumulate", type=float, default=20.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    board = spec = Board()
    model = intrinsic_scene(board)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer = SceneRenderer(model)
    rng = np.random.default_rng(args.seed)
    em = EventEmulator(seed=args.seed)
    beta = em.preset.pixel.noise_exponent
    p = em.preset
    obj = spec.object_points() + board.inner_corner_origin()
    views, levels = [], []
    for _ in range(args.views):
        T = sample_board_pose(rng, model, board)
        place_board(model, data, T)
        rad = renderer.radiance(data, supersample=SUPERSAMPLE)
        levels.append(board_radiance_levels(rad, T, board, p.camera.K, SUPERSAMPLE))
        em.reset(rad)
        rvec, _ = cv2.Rodrigues(T[:3, :3])
        truth, _ = cv2.projectPoints(obj, rvec, T[:3, 3], p.camera.K, p.camera.dist)
        views.append((em.accumulate_static(rad, args.accumulate).sum(axis=0), truth.reshape(-1, 2)))
    renderer.close()
    flat = simulate_flat_field(em, *np.median(np.array(levels), axis=0))
    low, high = flat.levels(args.accumulate)
    errors: dict[str, list[np.ndarray]] = {"cornerSubPix": [], "model": [], "model+flat": []}
    for counts, truth in views:
        det = detect_board(counts, spec, "extra")
        if not det.found:
            continue
        # Detection order may start at either end of the symmetric grid: match to truth.
        order = np.linalg.norm(det.corners[:, None] - truth[None], axis=2).argmin(axis=1)
        t = truth[order]
        errors["cornerSubPix"].append(det.corners - t)
        errors["model"].append(fit_corners(counts, det.corners, spec.pattern, beta=beta) - t)
        errors["model+flat"].append(
            fit_corners(counts, det.corners, spec.pattern, low, high, beta) - t
        )
    out = {"views": args.views, "detected": len(errors["model"])}
    for name, errs in errors.items():
        e = np.linalg.norm(np.concatenate(errs), axis=1)
        out[name] = {"rms_px": float(np.sqrt(np.mean(e**2))), "p95_px": float(np.percentile(e, 95))}
    if not args.json:
        for name in errors:
            print(f"{name:13s} RMS {out[name]['rms_px']:.3f} px, p95 {out[name]['p95_px']:.3f} px")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
