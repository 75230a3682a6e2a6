"""One offscreen GL context for renders of every size (MuJoCo's public rendering API).

``mujoco.Renderer`` makes a GL context and an ``MjrContext`` (the model's textures and meshes
uploaded to the GPU, fonts built) per image size: on llvmpipe that is ~0.3 s and tens of MiB
each, and an environment renders two sizes (event and depth camera). MuJoCo's offscreen
framebuffer is the model's ``<visual><global offwidth offheight>`` whatever the image size,
and a render draws into a viewport rectangle of it, so one context serves every size up to
that: :class:`OffscreenRenderer` does what ``mujoco.Renderer`` does (the same calls, the same
depth linearisation: a test compares the pixels) with one context and a rectangle per call.
"""

from __future__ import annotations

import mujoco
import numpy as np

from evgrasp.envs.errors import SceneError
from evgrasp.envs.gl_load_order import prepare_gl


class OffscreenRenderer:
    """RGB and depth renders of ``model`` at any size up to its offscreen buffer.

    Args:
        model: Compiled model.
        max_geom: Capacity of the abstract scene.
    """

    def __init__(self, model: mujoco.MjModel, max_geom: int = 10000) -> None:
        self.model = model
        self.max_w, self.max_h = model.vis.global_.offwidth, model.vis.global_.offheight
        prepare_gl()  # before the first GL context: see gl_load_order
        self._gl = mujoco.GLContext(self.max_w, self.max_h)
        self._gl.make_current()
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._flags = self.scene.flags.copy()  # MuJoCo's defaults, the start of every render
        self._option = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()

    def _camera(self, camera: str | int) -> mujoco.MjvCamera:
        cid = camera
        if isinstance(camera, str):
            cid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
            if cid == -1:
                raise SceneError(f"the model has no camera {camera!r}")
        if not -1 <= cid < self.model.ncam:
            raise SceneError(f"camera id {cid} is out of range [-1, {self.model.ncam})")
        cam = self._cam
        if cid == -1:
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            mujoco.mjv_defaultFreeCamera(self.model, cam)
        else:
            cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, cid
        return cam

    def _draw(self, data, camera, size, option, flags, depth: bool) -> mujoco.MjrRect:
        h, w = size
        if not (0 < h <= self.max_h and 0 < w <= self.max_w):
            raise SceneError(
                f"render size {w}x{h} exceeds the model's offscreen buffer "
                f"({self.max_w}x{self.max_h})"
            )
        self._gl.make_current()
        opt = self._option if option is None else option
        mujoco.mjv_updateScene(self.model, data, opt, None, self._camera(camera),
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)  # fmt: skip
        f = self.scene.flags
        f[:] = self._flags
        for flag, value in (flags or {}).items():
            f[flag] = value
        if depth:  # flat colours: depth needs no lighting (as mujoco.Renderer does)
            f[mujoco.mjtRndFlag.mjRND_SEGMENT] = f[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        rect = mujoco.MjrRect(0, 0, w, h)
        mujoco.mjr_render(rect, self.scene, self._ctx)
        return rect

    def rgb(self, data: mujoco.MjData, camera: str | int, size: tuple[int, int],
            option: mujoco.MjvOption | None = None,
            flags: dict | None = None) -> np.ndarray:  # fmt: skip
        """8-bit RGB render from ``camera`` (name or id; -1 = free camera). ``size`` (H, W);
        ``flags``: ``mjtRndFlag`` values for this render. Shape (H, W, 3), uint8."""
        rect = self._draw(data, camera, size, option, flags, depth=False)
        out = np.empty((size[0], size[1], 3), np.uint8)
        mujoco.mjr_readPixels(out, None, rect, self._ctx)
        return np.flipud(out)

    def depth(self, data: mujoco.MjData, camera: str | int, size: tuple[int, int],
              option: mujoco.MjvOption | None = None) -> np.ndarray:  # fmt: skip
        """Depth along the optical axis in [m] (as ``mujoco.Renderer`` linearises the depth
        buffer). Shape (H, W), float32."""
        rect = self._draw(data, camera, size, option, None, depth=True)
        buf = np.empty(size, np.float32)
        mujoco.mjr_readPixels(None, buf, rect, self._ctx)
        extent = self.model.stat.extent
        zfar = np.float32(self.model.vis.map.zfar * extent)
        znear = np.float32(self.model.vis.map.znear * extent)
        z = buf.astype(np.float64)
        if self.scene.camera[0].orthographic:
            z = zfar - z * (zfar - znear)
        else:
            c = -(zfar + znear) / (zfar - znear)
            d = -(np.float32(2) * zfar * znear) / (zfar - znear)
            z = (np.float32(-0.5) * d) / (z + (np.float32(-0.5) * c - np.float32(0.5)))
        return np.flipud(z.astype(np.float32))

    def close(self) -> None:
        """Release the GL context."""
        if self._gl is not None:
            self._ctx.free()
            self._gl.free()
            self._gl = None
