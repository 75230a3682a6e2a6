"""The picture of a detection: the accumulated event frame with the cube's outline and axes."""

from __future__ import annotations

import math

import cv2
import numpy as np

from evgrasp.perception.cube_detection import CubeDetection
from evgrasp.perception.events.accumulate import count_image


def annotate(counts: np.ndarray, det: CubeDetection, text: str = "",
             outline: bool = False) -> np.ndarray:  # fmt: skip
    """Accumulated frame with the detected outline and axes drawn. (H, W, 3) uint8.
    ``outline``: draw the detected hole's outline instead (any object's shape)."""
    img = cv2.cvtColor(count_image(counts), cv2.COLOR_GRAY2RGB)
    if det.found and outline and det.mask is not None:
        cnts, _ = cv2.findContours(det.mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)  # fmt: skip
        cv2.drawContours(img, cnts, -1, (255, 0, 0), 2)
    elif det.found:
        cv2.polylines(img, [np.round(det.corners_px).astype(np.int32)], True, (255, 0, 0), 2)
        cx, cy = det.centroid_px
        a = math.radians(det.angle_deg or 0.0)
        for ang, col in ((a, (255, 0, 0)), (a + math.pi / 2, (0, 160, 0))):
            p2 = (int(cx + 30 * math.cos(ang)), int(cy + 30 * math.sin(ang)))
            cv2.arrowedLine(img, (int(cx), int(cy)), p2, col, 2)
    label = text or ("cube" if det.found else f"not found: {det.reason}")
    cv2.putText(img, label, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (200, 0, 0), 2)
    return img
