"""Observation wrappers for learning libraries.

:class:`ImageObservation` turns the events-mode ``events`` and ``depth`` keys into the images
that CNN policies expect (Stable-Baselines3's convention: ``uint8`` in [0, 255], channel-first,
at least 36x36), so that SB3's ``MultiInputPolicy`` picks its ``NatureCNN`` for both; the
proprioceptive keys pass through unchanged. The environment's own observation stays as it is.

Event counts use a fixed logarithmic scale, ``round(255 ln(1 + c) / ln(1 + c_max))`` with
``c`` clipped to ``c_max``, where ``c_max = events_per_pixel * f^2`` for a bin of ``f x f``
sensor pixels (default 256 events per pixel per window: 4,096 counts for 160x120 bins, above
the ~2,500 a fast sweep gives with the 2 s window). Why this scaling: a count is Poisson, its
relative noise ``1 / sqrt(c)``; the log code's relative step is ``ln(1 + c_max) / 255`` (3.3 %
at the default), below the Poisson noise for every count up to ~900, so 8 bits lose little,
while one or two noise events (codes 21 and 34) stay distinct from none. A fixed scale keeps a
still scene dark and a sweep bright: per-window normalisation would stretch the noise of a
still scene to full brightness, and plain saturation at 255 would clip every moving edge.

Depth is linear in metres: code 0 = invalid (the sensor's 0), codes 1-255 cover ``[z_near,
z_far]`` (default 0.1-1.1 m: 3.9 mm per code, about 1.7 sigma of the modelled D435 noise at the
0.4 m observation distance and 212x120), farther depths saturate at 255.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from evgrasp.envs.errors import EnvError, SceneError


def log_count_table(full_scale: int) -> np.ndarray:
    """Look-up table from a uint16 count to its uint8 log code. Shape (65536,), uint8.

    ``code(c) = round(255 ln(1 + min(c, full_scale)) / ln(1 + full_scale))``.
    """
    if not isinstance(full_scale, int) or not 1 <= full_scale <= np.iinfo(np.uint16).max:
        raise SceneError(f"full_scale={full_scale!r} must be an integer count in [1, 65535]")
    c = np.minimum(np.arange(65536, dtype=np.float64), full_scale)
    return np.rint(255.0 * np.log1p(c) / math.log1p(full_scale)).astype(np.uint8)


def depth_codes(depth: np.ndarray, z_near: float, z_far: float) -> np.ndarray:
    """Depth in [m] (0 = invalid) to uint8 codes: 0 invalid, 1-255 linear over
    [z_near, z_far] [m], beyond saturated. Same shape as ``depth``."""
    scale = 254.0 / (z_far - z_near)
    codes = np.clip((depth - z_near) * scale + 1.5, 1.0, 255.0).astype(np.uint8)  # rounds
    codes[~(depth > 0)] = 0
    return codes


def depth_from_codes(codes: np.ndarray, z_near: float, z_far: float) -> np.ndarray:
    """Inverse of :func:`depth_codes` (code centres) in [m]; 0 for code 0. float32."""
    z = z_near + (codes.astype(np.float32) - 1.0) * np.float32((z_far - z_near) / 254.0)
    return np.where(codes > 0, z, 0.0).astype(np.float32)


class ImageObservation(gym.ObservationWrapper):
    """``events`` -> (2, H, W) uint8 log counts, ``depth`` -> (1, H, W) uint8 linear depth.

    Args:
        env: An evgrasp environment (or a wrapper of one) with ``obs_mode="events"``.
        events_per_pixel: Full scale of the log count code, in events per sensor pixel per
            window (multiplied by the pixels per bin).
        z_near: Depth of code 1 in [m].
        z_far: Depth of code 255 in [m]; farther valid depths saturate there.

    Raises:
        EnvError: The observation has no ``events`` or ``depth`` key (state mode).
        SceneError: A scaling option is out of range.
    """

    def __init__(
        self,
        env: gym.Env,
        *,
        events_per_pixel: int = 256,
        z_near: float = 0.1,
        z_far: float = 1.1,
    ) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.Dict) or not {"events", "depth"} <= set(space.spaces):
            raise EnvError("ImageObservation needs the events and depth keys: obs_mode='events'")
        if not (math.isfinite(z_near) and math.isfinite(z_far) and 0 <= z_near < z_far):
            raise SceneError(f"z_near={z_near}, z_far={z_far}: need 0 <= z_near < z_far [m]")
        if not isinstance(events_per_pixel, int) or events_per_pixel < 1:
            raise SceneError(f"events_per_pixel={events_per_pixel!r} must be a positive integer")
        ev = space["events"]
        bin_pixels = self._pixels_per_bin(env, ev.shape)
        self.full_scale = min(events_per_pixel * bin_pixels, int(np.iinfo(np.uint16).max))
        self.z_near, self.z_far = float(z_near), float(z_far)
        self._lut = log_count_table(self.full_scale)
        dh, dw = space["depth"].shape
        obs = dict(space.spaces)
        obs["events"] = spaces.Box(0, 255, ev.shape, np.uint8)
        obs["depth"] = spaces.Box(0, 255, (1, dh, dw), np.uint8)
        self.observation_space = spaces.Dict(obs)

    @staticmethod
    def _pixels_per_bin(env: gym.Env, shape: tuple[int, ...]) -> int:
        """Sensor pixels summed into one count bin (f^2), from the emulator's sensor size."""
        emulator = getattr(env.unwrapped, "emulator", None)
        if emulator is None:
            return 1
        f = emulator.preset.width // shape[-1]
        return max(f, 1) ** 2

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        out = dict(observation)
        out["events"] = self._lut[observation["events"]]
        out["depth"] = depth_codes(observation["depth"], self.z_near, self.z_far)[None]
        return out
