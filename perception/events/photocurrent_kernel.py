"""The photocurrent of an 8-bit render as compiled kernels (numba, the ``fast`` extra).

:meth:`.emulator.EventEmulator.photocurrent` turns a render into photo-electrons per second in
numpy / OpenCV passes: uint8 to float, the weighted channel sum (``cv2.transform``), the dark
current, the lens distortion (``cv2.remap``, bilinear, border replicated). For the env's
moving steps (one 8-bit render at the sensor size per step) :class:`FastPhotocurrent` does
the same in two compiled passes: a table per channel (:func:`.radiometry.channel_tables`,
summed in :func:`.radiometry.electron_rate_u8`'s order with the dark current), then the
bilinear resampling at the distortion map in OpenCV's order with fused multiply-adds. Both
give the numpy / OpenCV path's bits (tested), so both signal paths see the same photocurrent.
"""

from __future__ import annotations

import functools

import numpy as np

from evgrasp.core.workers import brief_spin_wait


def _linear_kernel(img, lut, dark, out):  # pragma: no cover - compiled
    """Pinhole photocurrent of an 8-bit RGB ``img`` (H, W, 3), any strides, into flat
    ``out``: ``lut[0, r] + lut[1, g] + lut[2, b] + dark`` (float32)."""
    h, w = img.shape[0], img.shape[1]
    for y in prange(h):
        base = y * w
        for x in range(w):
            v = lut[0, img[y, x, 0]] + lut[1, img[y, x, 1]]  # electron_rate_u8's order
            out[base + x] = (v + lut[2, img[y, x, 2]]) + dark


def _remap_kernel(src, i00, sx, sy, ax, ay, lam):  # pragma: no cover - compiled
    """Bilinear resampling of flat pinhole photocurrent ``src`` at the distortion map into
    ``lam``: corner ``i00`` (flat, clamped), steps ``sx`` (0 or 1) to the right and ``sy`` (0
    or W) down (0 where the border is replicated), weights ``ax``, ``ay``."""
    for i in prange(lam.size):
        a, fx, fy = i00[i], ax[i], ay[i]
        b = a + sy[i]
        # OpenCV's order, fused multiply-adds (fastmath "contract"): the same bits as cv2.remap.
        top = src[a] + fx * (src[a + sx[i]] - src[a])
        bot = src[b] + fx * (src[b + sx[i]] - src[b])
        lam[i] = top + fy * (bot - top)


prange = range  # numba.prange inside the compiled kernels


@functools.cache
def _kernels() -> dict:
    brief_spin_wait()  # before numba's first parallel launch loads OpenMP
    from evgrasp.perception.events.accel import import_numba

    numba = import_numba()

    # error_model="numpy": IEEE division (no zero test per division, which blocks SIMD).
    par = numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
    globals().update(prange=numba.prange)
    fused = numba.njit(
        cache=True, nogil=True, parallel=True, fastmath={"contract"}, error_model="numpy"
    )
    return {"linear": par(_linear_kernel), "remap": fused(_remap_kernel)}


class FastPhotocurrent:
    """Compiled photocurrent of 8-bit renders at the sensor size for one emulator.

    Args:
        shape: Sensor shape (H, W).
        tables: Photo-electrons per second [e-/s] of each 8-bit value per channel (R, G, B),
            shape (3, 256): :func:`.radiometry.channel_tables`.
        dark: Dark current in [e-/s].
        maps: ``cv2.remap`` maps of the lens distortion ((H, W) each, float32), or None.
    """

    def __init__(self, shape: tuple[int, int], tables: np.ndarray, dark: float,
                 maps: tuple[np.ndarray, np.ndarray] | None) -> None:  # fmt: skip
        h, w = shape
        self.shape = shape
        f32 = np.float32
        self.lut = np.ascontiguousarray(tables, dtype=f32)
        self.dark = f32(dark)
        self.maps = None
        if maps is not None:
            mx, my = (m.ravel().astype(np.float64) for m in maps)
            fx, fy = np.floor(mx), np.floor(my)
            x0, y0 = fx.astype(np.int64), fy.astype(np.int64)
            xa, xb = np.clip(x0, 0, w - 1), np.clip(x0 + 1, 0, w - 1)  # border replicated
            ya, yb = np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1)
            i32 = np.int32
            self.maps = ((ya * w + xa).astype(i32), (xb - xa).astype(i32),
                         ((yb - ya) * w).astype(i32), (mx - fx).astype(f32),
                         (my - fy).astype(f32))  # fmt: skip
        self._src = np.empty(h * w, f32)
        self._lam = np.empty(h * w, f32)

    def accepts(self, image: np.ndarray) -> bool:
        """True for an 8-bit RGB render at the sensor size (what the kernels handle)."""
        return (
            isinstance(image, np.ndarray)
            and image.dtype == np.uint8
            and image.shape == (*self.shape, 3)
        )

    def run(self, image: np.ndarray) -> np.ndarray:
        """Photocurrent of ``image`` in [e-/s], flat (H W,) float32: a reused buffer, valid
        until the next call."""
        k = _kernels()
        if self.maps is None:
            k["linear"](image, self.lut, self.dark, self._lam)
        else:
            k["linear"](image, self.lut, self.dark, self._src)
            k["remap"](self._src, *self.maps, self._lam)
        return self._lam
