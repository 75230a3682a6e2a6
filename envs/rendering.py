"""Rendering helpers: RGB, linear radiance for the event camera, and an active-stereo depth model.

* :meth:`SceneRenderer.rgb` is MuJoCo's ordinary 8-bit render.
* :meth:`SceneRenderer.radiance` returns the same render as linear float radiance in [0, 1]
  (MuJoCo's fixed-function lighting is linear; no sRGB curve is applied), with shadows and
  reflections switchable because they dominate render time.
* :meth:`SceneRenderer.depth` imitates an Intel RealSense D435-class active-stereo camera on
  transparent objects: geoms in :data:`~evgrasp.envs.scene.TRANSPARENT_GROUP` are hidden, so the
  sponge behind the cube is measured (MuJoCo's own depth pass would draw the cube as opaque).
  Noise grows with the square of depth, depth edges and out-of-range pixels are invalid (0).

Depth noise model: stereo depth error ``sigma_z = z^2 * sigma_d / (f * B)`` with baseline
``B = 50 mm`` and subpixel disparity noise ``sigma_d = 0.08 px`` (Intel's D400-series
depth-quality documentation quotes 0.08 px RMS subpixel for good texture); valid range
0.1-10 m; 1 mm depth units.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from evgrasp.envs.cameras import camera_intrinsics
from evgrasp.envs.errors import SceneError
from evgrasp.envs.offscreen import OffscreenRenderer
from evgrasp.envs.scene import TRANSPARENT_GROUP


@dataclass(frozen=True)
class DepthModel:
    """Parameters of the active-stereo depth model. Lengths in [m].

    Attributes:
        baseline: Stereo baseline in [m].
        subpixel_sigma: Disparity noise in [px].
        z_min: Nearest valid depth in [m].
        z_max: Farthest valid depth in [m].
        edge_jump: Relative depth jump between neighbours that invalidates both, unitless.
        dropout: Fraction of pixels randomly invalid.
        quantum: Depth unit in [m].
    """

    baseline: float = 0.050
    subpixel_sigma: float = 0.08
    z_min: float = 0.1
    z_max: float = 10.0
    edge_jump: float = 0.03
    dropout: float = 0.002
    quantum: float = 0.001


class SceneRenderer:
    """Offscreen renderer for one model: one GL context for every camera and size
    (:class:`~evgrasp.envs.offscreen.OffscreenRenderer`), made at the first render.

    Args:
        model: Compiled scene.
        shadows: Render shadows in :meth:`radiance` (slow at VGA).
        reflections: Render planar reflections in :meth:`radiance`.
    """

    def __init__(
        self, model: mujoco.MjModel, *, shadows: bool = False, reflections: bool = False
    ) -> None:
        self.model = model
        self.shadows = shadows
        self.reflections = reflections
        self._gl: OffscreenRenderer | None = None
        self._depth_opt = mujoco.MjvOption()
        self._depth_opt.geomgroup[TRANSPARENT_GROUP] = 0

    def _size(self, camera: str, size: tuple[int, int] | None) -> tuple[int, int]:
        if size is None:
            intr = camera_intrinsics(self.model, camera)
            size = (intr.height, intr.width)
        return size

    def _renderer(self) -> OffscreenRenderer:
        if self._gl is None:
            self._gl = OffscreenRenderer(self.model)
        return self._gl

    def rgb(
        self, data: mujoco.MjData, camera: str | int, size: tuple[int, int] | None = None
    ) -> np.ndarray:
        """8-bit RGB image from ``camera`` (name or id; -1 = free camera; MuJoCo's default
        render flags). Shape (H, W, 3)."""
        size = self._size(camera if isinstance(camera, str) else "event_camera", size)
        return self._renderer().rgb(data, camera, size)

    def radiance(
        self,
        data: mujoco.MjData,
        camera: str = "event_camera",
        supersample: int = 1,
        as_uint8: bool = False,
    ) -> np.ndarray:
        """Linear radiance in [0, 1] seen by ``camera``. Shape (s H, s W, 3), float32.

        1.0 is what a white Lambertian surface facing a unit-intensity light renders.
        ``supersample`` = s renders s times the camera's resolution (same intrinsics), for the
        emulator to integrate over each pixel's area. ``as_uint8``: the render itself, linear
        with 255 = 1.0 (the emulator converts it to the same floats; 4x smaller).
        """
        if not isinstance(supersample, int) or supersample < 1:
            raise SceneError(f"supersample must be a positive integer, got {supersample!r}")
        h, w = self._size(camera, None)
        flags = {mujoco.mjtRndFlag.mjRND_SHADOW: self.shadows,
                 mujoco.mjtRndFlag.mjRND_REFLECTION: self.reflections}  # fmt: skip
        img = self._renderer().rgb(data, camera, (supersample * h, supersample * w), None, flags)
        if as_uint8:
            return img
        return img.astype(np.float32) * np.float32(1.0 / 255.0)

    def true_depth(
        self,
        data: mujoco.MjData,
        camera: str = "depth_camera",
        size: tuple[int, int] | None = None,
    ) -> np.ndarray:
        """Noise-free depth along the optical axis in [m], transparent geoms hidden. (H, W).

        ``size`` (H, W) renders a scaled copy of the camera (same field of view)."""
        return self._renderer().depth(data, camera, self._size(camera, size), self._depth_opt)

    def depth(
        self,
        data: mujoco.MjData,
        rng: np.random.Generator,
        camera: str = "depth_camera",
        model: DepthModel | None = None,
        size: tuple[int, int] | None = None,
    ) -> np.ndarray:
        """Depth as an active-stereo camera measures it, in [m]; 0 = invalid. Shape (H, W).

        ``size`` (H, W) is a scaled copy of the camera (its focal length scales with it)."""
        z = self.true_depth(data, camera, size)
        intr = camera_intrinsics(self.model, camera)
        return apply_depth_model(z, intr.fx * z.shape[1] / intr.width, rng, model)

    def close(self) -> None:
        """Release the GL context."""
        if self._gl is not None:
            self._gl.close()
            self._gl = None


def apply_depth_model(
    z: np.ndarray, fx: float, rng: np.random.Generator, model: DepthModel | None = None
) -> np.ndarray:
    """Add stereo noise, edge and range invalidation to true depth ``z`` in [m]. Shape (H, W)."""
    m = model or DepthModel()
    return DepthFrame(z, fx, m).measure(rng)


class DepthFrame:
    """The per-view parts of the depth model (noise scale, edge and range invalidity), so
    that a static view is measured again with fresh noise without recomputing them.

    Args:
        z: True depth in [m], shape (H, W).
        fx: Focal length in [px] of the image ``z``.
        model: Depth model parameters.
    """

    def __init__(self, z: np.ndarray, fx: float, model: DepthModel | None = None) -> None:
        m = self.m = model or DepthModel()
        self.z = z.astype(np.float32)
        self.sigma = (self.z**2 * np.float32(m.subpixel_sigma / (fx * m.baseline))).astype(
            np.float32
        )
        invalid = (z < m.z_min) | (z > m.z_max)
        # Depth edges: stereo matching fails where the window straddles a discontinuity.
        jump_x = np.abs(np.diff(z, axis=1)) > m.edge_jump * np.minimum(z[:, 1:], z[:, :-1])
        jump_y = np.abs(np.diff(z, axis=0)) > m.edge_jump * np.minimum(z[1:, :], z[:-1, :])
        invalid[:, 1:] |= jump_x
        invalid[:, :-1] |= jump_x
        invalid[1:, :] |= jump_y
        invalid[:-1, :] |= jump_y
        self.invalid = invalid

    def measure(self, rng: np.random.Generator) -> np.ndarray:
        """One noisy measurement in [m], 0 = invalid. Shape (H, W), float32."""
        m = self.m
        out = rng.standard_normal(self.z.shape, dtype=np.float32)
        out *= self.sigma
        out += self.z
        out *= np.float32(1.0 / m.quantum)
        np.round(out, out=out)
        out *= np.float32(m.quantum)
        out[self.invalid | (rng.random(self.z.shape, dtype=np.float32) < m.dropout)] = 0.0
        return out
