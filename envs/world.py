"""The scene factory: one way to go from options (or a seed) to a compiled scene and its state.

``SimScene.build(options)`` compiles the options and resets to ``home``;
``SimScene.random(rng)`` samples the options first (all of
:func:`~evgrasp.envs.randomization.sample_scene`); ``scene.randomize(rng)`` re-samples them
into the same compiled model without a rebuild (same cube size), as episodes do.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from evgrasp.envs.randomization import RandomizationRanges, sample_scene
from evgrasp.envs.scene import SceneOptions, apply_options, build_scene, reset_home


@dataclass
class SimScene:
    """A compiled scene, its data and the options it was built with."""

    options: SceneOptions
    model: mujoco.MjModel
    data: mujoco.MjData
    base: SceneOptions | None = None
    """What :meth:`randomize` samples around: the options the scene was built with (not the
    last applied ones, so one episode's explicit options do not leak into the next)."""

    @classmethod
    def build(cls, options: SceneOptions | None = None) -> SimScene:
        """Compile ``options`` and reset to the ``home`` keyframe (the cube where the options
        put it)."""
        options = options or SceneOptions()
        model = build_scene(options)
        data = mujoco.MjData(model)
        reset_home(model, data)
        return cls(options, model, data, options)

    @classmethod
    def random(
        cls,
        rng: np.random.Generator | int,
        base: SceneOptions | None = None,
        ranges: RandomizationRanges | None = None,
    ) -> SimScene:
        """A randomized scene: options sampled from ``rng`` (or a seed) around ``base``."""
        rng = np.random.default_rng(rng) if isinstance(rng, int) else rng
        return cls.build(sample_scene(rng, base or SceneOptions(), ranges))

    def apply(self, options: SceneOptions) -> None:
        """Options into the compiled model, in place (needs the cube and its size; see
        :func:`~evgrasp.envs.scene.apply_options`)."""
        apply_options(self.model, self.data, options)
        self.options = options

    def randomize(
        self, rng: np.random.Generator, ranges: RandomizationRanges | None = None
    ) -> SceneOptions:
        """Re-sample the options around :attr:`base` (same cube size and mount) and apply
        them in place."""
        options = sample_scene(rng, self.base or self.options, ranges)
        self.apply(options)
        return options
