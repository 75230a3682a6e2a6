"""Calibrated sensor presets.

``evk1-vga`` is a Prophesee EVK1-VGA (Gen3, 640 x 480, 15 um pixels) as the thesis measured it:
intrinsics fx 552, fy 568, cx 311, cy 251 and distortion k1 0.022, k2 -0.24 (thesis table 2).
Its pixel model is set to published measurements of a Gen3-class sensor under a uniform field
at the sensor (numbers in NOTICE):

* 0.1 lux: median 6.0 ON / 4.5 OFF Hz per pixel (the per-pixel interval histograms read at bin
  centres; reading each bin at its lower edge gives the older 5.0 / 3.7). The ratio fixes
  ``theta_off / theta_on = 4/3``; ``noise_bandwidth_max`` then gives the level. About 0.4 % of
  the pixels fire above 5x the median: gain sigma 0.63.
* 161 and 3000 lux: ON-only noise of 0.08-0.13 and 0.15-0.21 Hz per pixel; about a third of
  the pixels fire within 20 s at 161 lux, nearly all at 3000 lux; OFF ~0.0004 Hz. A dark leak
  with a wide spread (mean 0.071 Hz, log sigma 2.4: most pixels leak slowly, a few fast) plus a
  photo-induced leak of 1.67e-10 Hz per e-/s (0.09 Hz at 3000 lux, sigma 0.3) gives 0.10 /
  0.19 Hz and 36 % / 100 % of the pixels within 20 s. The noise falling faster than
  1/photocurrent in bright light (``noise_exponent`` 1.25) and the leak's drift against OFF
  exits keep OFF below 1e-4 Hz there.
* Hot pixels: 0.08 % of the pixels, ON only, 18-43 Hz (median 28 Hz, sigma 0.22), the same
  pixels at every illuminance (fixed per sensor instance).

Fill factor 0.25 and QE 0.3 are typical front-illuminated DVS values (Posch et al. 2011 report
a 30 % fill factor for ATIS; Gen3 documentation quotes > 25 %). Dark current 2000 e-/s (0.3 fA)
is an assumption of the same order as published DVS dark currents.

``prophesee-hd`` is an IMX636-class HD sensor (1280 x 720, 4.86 um, back-illuminated). Its
parameters reproduce the mean static noise of the Noise2Image EVK4 model (Cao et al., Optica
2025), read correctly: its ``r_pos`` / ``r_neg`` are negative-binomial dispersion parameters
(variance ``mu + mu^2 / r``), not rates. The mean rate rises from about 0.17 Hz at 0.08 lux at
the sensor to a peak of about 1.35 Hz near 1.5 lux and falls to 0.2 Hz at 18 lux; per-pixel
counts over 1 s at the peak have variance 3.1x their mean (gain sigma 0.95; ``r`` ~ 0.6).

``thesis_lab`` is the one lighting preset used by the experiments, calibration and detection:
the illuminance for which a white surface renders as 1.0. The thesis's time scales fix it:
its cube outline is distinct at 20 s (the sponge's event field dense, the cube's hole still
mostly empty) and filling in by 40 s. With the measured Gen3 noise above, the black sponge
fills in 10-20 s only at ~1 lux at the sensor on the sponge, which its 3 % reflectance gets at
~800 lux on the scene; at 150 lux (the earlier value) it filled in 1 s and the hole was gone by
10 s. The lab was brighter (800 lux: a lab under strong lamps) AND the sensor quieter than the
earlier model (a third of the pixels silent for 20 s in bright light, where the earlier leak
fired every pixel at 0.1 Hz). At 800 lux the calibration board's black squares still fire a
few times in 20 s (calibration RMS 0.10 px); brighter would starve them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

from evgrasp.core.camera import CameraModel
from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.pixel import PixelParams
from evgrasp.perception.events.radiometry import Optics

THESIS_LAB_LUX = 800.0
"""Scene illuminance of the "thesis lab" preset, in [lux] (a brightly lit lab; see above)."""


@dataclass(frozen=True)
class SensorPreset:
    """An event camera: its optics (a :class:`~evgrasp.core.camera.CameraModel`: geometry,
    intrinsics, distortion), lens radiometry and pixel model.

    Attributes:
        name: Preset name.
        camera: Image size, intrinsics and radial distortion (OpenCV convention).
        optics: Lens and pixel radiometry.
        pixel: Pixel model parameters.
        scene_lux: Default scene illuminance in [lux].
        sensor_seed: Seed of this camera's sensor instance (mismatch, hot pixels): the same
            physical sensor in every run. ``None``: drawn from each emulator's seed.
        hot_pixels: Explicit hot pixels ``(x, y, rate [Hz])`` (a fitted camera's); replaces
            the random draw when non-empty.
    """

    name: str
    camera: CameraModel
    optics: Optics = field(default_factory=Optics)
    pixel: PixelParams = field(default_factory=PixelParams)
    scene_lux: float = THESIS_LAB_LUX
    sensor_seed: int | None = None
    hot_pixels: tuple[tuple[int, int, float], ...] = ()

    @property
    def width(self) -> int:
        """Image width in [px]."""
        return self.camera.width

    @property
    def height(self) -> int:
        """Image height in [px]."""
        return self.camera.height

    def with_(self, **changes) -> SensorPreset:
        """A copy with fields changed; camera fields (``width``, ``fx``, ``k1``, ...) go to
        the camera model."""
        camera_keys = {f.name for f in fields(CameraModel)} & set(changes)
        if camera_keys:
            cam = replace(self.camera, **{k: changes.pop(k) for k in camera_keys})
            changes["camera"] = cam
        return replace(self, **changes)


EVK1_VGA = SensorPreset(
    name="evk1-vga",
    camera=CameraModel(640, 480, fx=552.0, fy=568.0, cx=311.0, cy=251.0, k1=0.022, k2=-0.24),
    optics=Optics(pixel_pitch=15e-6, fill_factor=0.25, quantum_efficiency=0.3),
    pixel=PixelParams(
        theta_on=0.20,
        theta_off=0.2667,
        noise_bandwidth_max=25.3,
        noise_exponent=1.25,
        noise_gain_sigma=0.63,
        leak_rate=0.071,
        leak_sigma=2.4,
        leak_photo=1.67e-10,
        leak_photo_sigma=0.3,
        hot_fraction=8e-4,
        hot_rate=28.0,
        hot_sigma=0.22,
    ),
)

PROPHESEE_HD = SensorPreset(
    name="prophesee-hd",
    camera=CameraModel(1280, 720, fx=1030.0, fy=1030.0, cx=639.5, cy=359.5),
    optics=Optics(pixel_pitch=4.86e-6, fill_factor=0.77, quantum_efficiency=0.6),
    pixel=PixelParams(
        theta_on=0.25,
        theta_off=0.25,
        dark_current=500.0,
        noise_bandwidth_max=21.0,
        noise_corner=1.6e5,
        bandwidth_order=2.0,
        noise_gain_sigma=0.95,
        leak_rate=0.02,
        hot_fraction=0.0,
    ),
)

PRESETS: dict[str, SensorPreset] = {p.name: p for p in (EVK1_VGA, PROPHESEE_HD)}


def builtin_preset(name: str | SensorPreset) -> SensorPreset:
    """Look up a built-in preset by name (or pass one through). Raises :class:`EventError` if
    unknown. ``get_preset`` (:mod:`.preset_file`) also reads preset files."""
    if isinstance(name, SensorPreset):
        return name
    try:
        return PRESETS[name]
    except KeyError:
        raise EventError(
            f"unknown preset {name!r}; known: {', '.join(sorted(PRESETS))} (or a .toml file)"
        ) from None
