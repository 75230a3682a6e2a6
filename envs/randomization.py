"""Scene randomization: sample :class:`~evgrasp.envs.scene.SceneOptions` from a seeded RNG."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from evgrasp.envs.errors import SceneError
from evgrasp.envs.scene import SPONGE_SIZE, SceneOptions


@dataclass(frozen=True)
class RandomizationRanges:
    """Uniform sampling ranges.

    Attributes:
        cube_margin: Keep the cube this far inside the sponge edges, in [m].
        cube_yaw: Yaw range in [rad] (a cube's yaw repeats every pi/2).
        light_intensity: Key light diffuse intensity range.
        light_tilt: Maximum tilt of the key light from vertical, in [rad].
        sponge_shade: Sponge reflectance range.
    """

    cube_margin: float = 0.02
    cube_yaw: tuple[float, float] = (-math.pi / 4, math.pi / 4)
    light_intensity: tuple[float, float] = (0.5, 0.9)
    light_tilt: float = math.radians(20)
    sponge_shade: tuple[float, float] = (0.02, 0.05)

    def validate(self) -> None:
        for name in ("cube_yaw", "light_intensity", "sponge_shade"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise SceneError(f"{name} range must have low <= high, got ({lo}, {hi})")
        if not 0 <= self.light_tilt < math.pi / 2:
            raise SceneError(f"light_tilt={self.light_tilt} must be in [0, pi/2)")
        if self.cube_margin < 0:
            raise SceneError(f"cube_margin={self.cube_margin} must be >= 0")


VIEW_HEIGHT = 0.36
"""Height of the observing event camera above the sponge [m] (the observation pose's)."""


def _object_xy_max(base: SceneOptions, margin: float) -> np.ndarray:
    """Largest |x|, |y| offsets [m] of a non-cube object's centre: its silhouette as the camera
    straight above the sponge's centre sees it (the top's projection grows by perspective)
    stays ``margin`` / 2 inside the sponge's edges, as the cube's does."""
    shape = base.shape
    grow = VIEW_HEIGHT / (VIEW_HEIGHT - shape.height_z)
    edge = np.array(SPONGE_SIZE[:2]) / 2 - margin / 2
    return edge / grow - shape.footprint_radius()


def sample_scene(
    rng: np.random.Generator,
    base: SceneOptions | None = None,
    ranges: RandomizationRanges | None = None,
) -> SceneOptions:
    """Random cube position/yaw on the sponge, light intensity/direction and sponge shade."""
    base = base or SceneOptions()
    r = ranges or RandomizationRanges()
    r.validate()
    half = base.cube_size / 2 + r.cube_margin
    xy_max = np.array(SPONGE_SIZE[:2]) / 2 - half
    if base.object != "cube":
        xy_max = _object_xy_max(base, r.cube_margin)
    if np.any(xy_max < 0):
        raise SceneError(f"cube_margin={r.cube_margin} leaves no room for the cube on the sponge")
    tilt = rng.uniform(0.0, r.light_tilt)
    azimuth = rng.uniform(-math.pi, math.pi)
    direction = (
        math.sin(tilt) * math.cos(azimuth),
        math.sin(tilt) * math.sin(azimuth),
        -math.cos(tilt),
    )
    return base.with_(
        cube_xy=tuple(float(v) for v in rng.uniform(-xy_max, xy_max)),
        cube_yaw=float(rng.uniform(*r.cube_yaw)),
        light_intensity=float(rng.uniform(*r.light_intensity)),
        light_direction=direction,
        sponge_shade=float(rng.uniform(*r.sponge_shade)),
    )
