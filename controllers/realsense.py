"""Live Intel RealSense depth cameras through ``pyrealsense2``: the
:class:`~evgrasp.controllers.interfaces.DepthSource` of ``[camera.depth] source = "realsense"``.
"""

from __future__ import annotations

import numpy as np

from evgrasp.controllers.errors import ControllerError

SOURCE = '[camera.depth] source = "realsense"'
"""How messages name this source (the config key and value)."""

STREAM = (848, 480, 30)
"""Depth stream (width [px], height [px], rate [Hz]): the D435's native depth resolution,
which the model's ``depth_camera`` matches."""


class RealSenseDepthSource:
    """Depth along the optical axis in [m] (0 = invalid) from a started RealSense pipeline."""

    def __init__(self, rs, pipeline, scale_m: float) -> None:
        self.rs, self.pipe, self.scale = rs, pipeline, np.float32(scale_m)

    def depth(self) -> np.ndarray:
        """One depth frame in [m]. Shape (480, 848), float32."""
        try:
            frames = self.pipe.wait_for_frames(2000)
        except RuntimeError as exc:
            raise ControllerError(f"{SOURCE}: no depth frame within 2 s: {exc}") from exc
        z = np.asanyarray(frames.get_depth_frame().get_data()).astype(np.float32)
        return z * self.scale

    def close(self) -> None:
        self.pipe.stop()


def realsense_source() -> RealSenseDepthSource:
    """The first RealSense camera, streaming 848x480 z16 depth. Raises :class:`ControllerError`
    (one line naming the source) when pyrealsense2 is missing or no camera is attached."""
    try:
        import pyrealsense2 as rs
    except (ImportError, OSError) as exc:  # OSError: its libusb is missing
        raise ControllerError(
            f"{SOURCE} needs pyrealsense2 (pip install pyrealsense2), which does not load: "
            f'{str(exc).splitlines()[0]}; use source = "none"'
        ) from exc
    if len(rs.context().query_devices()) == 0:
        raise ControllerError(
            f"{SOURCE}: no RealSense camera found (pyrealsense2 sees none); connect one or use "
            'source = "none"'
        )
    pipe = rs.pipeline()
    cfg = rs.config()
    width, height, fps = STREAM
    cfg.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
    try:
        profile = pipe.start(cfg)
    except RuntimeError as exc:
        raise ControllerError(f"{SOURCE}: the camera did not start: {exc}") from exc
    scale = profile.get_device().first_depth_sensor().get_depth_scale()
    return RealSenseDepthSource(rs, pipe, scale)
