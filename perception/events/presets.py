"""Calibrated sensor presets.

``evk1-vga`` is a Prophesee EVK1-VGA (Gen3, 640 x 480, 15 um pixels) as the thesis measured it:
intrinsics fx 552, fy 568, cx 311, cy 251 and distortion k1 0.022, k2 -0.24 (thesis table 2).
Its noise is set to match measurements of a Gen3-class sensor under a uniform field at the
sensor: median about 5.0 Hz ON and 3.7 Hz OFF per pixel at 0.1 lux (inter-quartile 3.3-7.2 Hz
ON), and about 0.1 Hz, ON only (leak), at 161 and 3000 lux. The ON/OFF ratio 5.0/3.7 fixes
theta_off / theta_on = 1.35 (see :mod:`.pixel`); the saturated noise bandwidth f_n_max = 17 Hz
then gives the 0.1-lux rates; the spread fixes the gain sigma (0.5 plus threshold mismatch).
Fill factor 0.25 and QE 0.3 are typical front-illuminated DVS values (Posch et al. 2011 report
a 30 % fill factor for ATIS; Gen3 documentation quotes > 25 %). Dark current 2000 e-/s (0.3 fA)
is an assumption of the same order as published DVS dark currents.

``prophesee-hd`` is an IMX636-class HD sensor (1280 x 720, 4.86 um, back-illuminated). Its
parameters reproduce the shape measured for such a sensor viewing a display: static noise rising
from about 0.2 ev/px/s near 0.08 lux to a peak of about 1.3 near 1.5-2 lux and falling to about
0.15 at 18 lux, with strongly over-dispersed per-pixel counts (gain sigma 0.95: variance about
3x the mean over 1 s at mid gray).

``thesis_lab`` is the one lighting preset used by the experiments, calibration and detection:
the illuminance for which a white surface renders as 1.0.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

from evgrasp.core.camera import CameraModel
from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.pixel import PixelParams
from evgrasp.perception.events.radiometry import Optics

THESIS_LAB_LUX = 800.0
"""Scene illuminance of the "thesis lab" preset, in [lux] (a dim indoor lab)."""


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
