"""Radiometry: from a linear radiance image and scene illuminance to photo-electrons per pixel.

Chain (all per pixel, per second):

1. **Surface -> sensor.** A Lambertian surface of reflectance ``rho`` under illuminance ``E``
   [lux] has luminance ``rho * E / pi``; a lens of f-number ``N`` and transmission ``T`` puts
   ``E_s = rho * E * T / (4 N^2)`` on the sensor (on axis, distant object; the textbook camera
   equation, e.g. Smith, *Modern Optical Engineering*). For f/1.4 and T = 0.9 that is 0.115,
   "about a tenth of a white surface's illuminance".
2. **Lux -> photons.** White light of 1 lux carries about 1.1e16 photons m^-2 s^-1 over 400-700 nm
   (the standard PAR conversion for daylight, about 0.0185 umol m^-2 s^-1 per lux; e.g.
   Thimijan & Heins, HortScience 18, 1983).
3. **Photons -> electrons.** Times pixel area (pitch^2), fill factor and quantum efficiency.
4. **Colour.** The R, G, B channels of the render stand for three spectral bands. The share of
   photo-electrons a channel contributes is proportional to its band width times its photons per
   joule (proportional to wavelength): with the thesis's bands, blue 450-485 nm (35 nm, centre
   467.5 nm), green 500-565 nm (65 nm, centre 532.5 nm) and red 625-750 nm (125 nm, centre
   687.5 nm), ``w ~ (35 * 467.5, 65 * 532.5, 125 * 687.5)`` normalised to sum 1 gives
   (R, G, B) = (0.627, 0.253, 0.120). A print that reflects only blue therefore delivers the
   fewest photons and fires the most events (blue > green > red, as the thesis measured), whereas
   video luma weights (0.299, 0.587, 0.114) would predict blue > red > green.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from evgrasp.perception.events.errors import EventError

PHOTONS_PER_LUX = 1.1e16
"""Photons m^-2 s^-1 per lux of white light (400-700 nm)."""

BANDS_NM: dict[str, tuple[float, float]] = {
    "red": (625.0, 750.0),
    "green": (500.0, 565.0),
    "blue": (450.0, 485.0),
}
"""Spectral bands of the print experiment in the thesis, in [nm]."""


def band_weights(bands: dict[str, tuple[float, float]] = BANDS_NM) -> np.ndarray:
    """Photon share of the R, G, B channels: band width x centre wavelength, normalised. (3,)."""
    w = np.array(
        [(hi - lo) * (lo + hi) / 2 for lo, hi in (bands[c] for c in ("red", "green", "blue"))]
    )
    return w / w.sum()


DEFAULT_RGB_WEIGHTS = band_weights()


@dataclass(frozen=True)
class Optics:
    """Lens and pixel parameters.

    Attributes:
        f_number: Lens f-number N.
        transmission: Lens transmission T in (0, 1].
        pixel_pitch: Pixel pitch in [m] (15 um for Gen3 VGA).
        fill_factor: Photosensitive fraction of the pixel area in (0, 1].
        quantum_efficiency: Electrons per absorbed photon in (0, 1].
        rgb_weights: Photon share of the R, G, B channels, shape (3,), summing to 1.
    """

    f_number: float = 1.4
    transmission: float = 0.9
    pixel_pitch: float = 15e-6
    fill_factor: float = 0.25
    quantum_efficiency: float = 0.3
    rgb_weights: tuple[float, float, float] = tuple(DEFAULT_RGB_WEIGHTS)

    @property
    def sensor_fraction(self) -> float:
        """Sensor illuminance per unit scene illuminance for a white Lambertian surface."""
        return self.transmission / (4.0 * self.f_number**2)

    @property
    def electrons_per_lux(self) -> float:
        """Photo-electrons per second per pixel for 1 lux of white light AT THE SENSOR."""
        area = self.pixel_pitch**2
        return PHOTONS_PER_LUX * area * self.fill_factor * self.quantum_efficiency

    def sensor_lux(self, scene_lux: float) -> float:
        """Sensor-plane illuminance [lux] of a white surface under ``scene_lux``."""
        return scene_lux * self.sensor_fraction


def check_image(image: np.ndarray, name: str = "image", keep_uint8: bool = False) -> np.ndarray:
    """Validate a linear radiance image and return it as float32 (H, W, 3) or (H, W).

    uint8 input is treated as linear with 255 = 1.0 (MuJoCo renders are linear, not sRGB);
    ``keep_uint8`` returns it as uint8 (for :func:`electron_rate_u8`).
    """
    img = np.asarray(image)
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (1, 3)):
        raise EventError(f"{name} must have shape (H, W) or (H, W, 3), got {img.shape}")
    if img.shape[0] < 1 or img.shape[1] < 1:
        raise EventError(f"{name} is empty: shape {img.shape}")
    if img.dtype == np.uint8:  # one pass: the same float32 product as astype, then multiply
        if not keep_uint8:
            img = np.multiply(img, np.float32(1 / 255), dtype=np.float32)
    elif img.dtype.kind == "f":
        img = img.astype(np.float32, copy=False)
        if not np.isfinite(img.max()):  # max is NaN if any value is NaN
            raise EventError(f"{name} contains NaN or infinite values")
        if img.min() < 0:
            raise EventError(f"{name} has negative radiance (min {img.min():.3g})")
    else:
        raise EventError(f"{name} must be uint8 or float, got dtype {img.dtype}")
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    return img


def photoelectron_rate(
    image: np.ndarray, scene_lux: float, optics: Optics, dark_current: float
) -> np.ndarray:
    """Photo-electrons per second per pixel, dark current included. Shape (H, W), float32.

    Args:
        image: Linear radiance relative to a white Lambertian surface, (H, W, 3) or (H, W).
        scene_lux: Illuminance on the scene for which 1.0 is a white surface, in [lux].
        optics: Lens and pixel parameters.
        dark_current: Dark current in [e-/s].
    """
    return electron_rate_checked(check_image(image), scene_lux, optics, dark_current)


def channel_tables(scene_lux: float, optics: Optics, channels: int) -> np.ndarray:
    """Photo-electrons per second of each 8-bit value per channel: ``(v / 255) k w_c``
    (float32 products as for a float image), shape (channels, 256); ``w = 1`` for one
    channel. An 8-bit image's photocurrent is the sum of its channels' entries."""
    if not np.isfinite(scene_lux) or scene_lux <= 0:
        raise EventError(f"lux must be a positive number, got {scene_lux}")
    k = np.float32(optics.electrons_per_lux * optics.sensor_lux(scene_lux))
    w = np.asarray(optics.rgb_weights, dtype=np.float32) * k if channels == 3 else [k]
    lin = np.multiply(np.arange(256, dtype=np.uint8), np.float32(1 / 255), dtype=np.float32)
    return np.stack([lin * np.float32(c) for c in w]).astype(np.float32)


def electron_rate_u8(
    img: np.ndarray, scene_lux: float, optics: Optics, dark_current: float
) -> np.ndarray:
    """:func:`photoelectron_rate` of an 8-bit image, (H, W, 3) or (H, W), by table:
    ``(t_R[r] + t_G[g]) + t_B[b] + dark`` in float32 (:func:`channel_tables`; the compiled
    photocurrent sums in the same order: the same bits). Shape (H, W), float32."""
    ch = 3 if img.ndim == 3 else 1
    t = channel_tables(scene_lux, optics, ch)
    if ch == 1:
        out = t[0][img]
    else:
        per = cv2.LUT(np.ascontiguousarray(img), np.ascontiguousarray(t.T.reshape(256, 1, 3)))
        out = per[..., 0] + per[..., 1]
        out += per[..., 2]
    out += np.float32(dark_current)
    return out


def electron_rate_checked(
    img: np.ndarray, scene_lux: float, optics: Optics, dark_current: float
) -> np.ndarray:
    """:func:`photoelectron_rate` of an image :func:`check_image` has returned (float32; the
    per-frame path, which validates once)."""
    if not np.isfinite(scene_lux) or scene_lux <= 0:
        raise EventError(f"lux must be a positive number, got {scene_lux}")
    k = np.float32(optics.electrons_per_lux * optics.sensor_lux(scene_lux))
    if img.ndim == 3:
        w = (np.asarray(optics.rgb_weights, dtype=np.float32) * k).reshape(1, 3)
        out = cv2.transform(np.ascontiguousarray(img), w)  # weighted channel sum, SIMD
    else:
        out = img * k
    out += np.float32(dark_current)
    return out
