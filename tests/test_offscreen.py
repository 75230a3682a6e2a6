"""One GL context for every render size: the same pixels as ``mujoco.Renderer``'s."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from evgrasp.envs.episode import World
from evgrasp.envs.errors import SceneError
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.scene import TRANSPARENT_GROUP


def _reference(model, data, camera, size, depth=False, option=None, flags=None):
    r = mujoco.Renderer(model, *size)
    try:
        r.update_scene(data, camera, scene_option=option)
        for flag, value in (flags or {}).items():
            r.scene.flags[flag] = value
        if depth:
            r.enable_depth_rendering()
        return r.render().copy()
    finally:
        r.close()


def test_scene_renderer_gives_mujoco_renderers_pixels_from_one_context() -> None:
    world = World()
    m, d = world.model, world.scene.data
    mujoco.mj_forward(m, d)
    sr = SceneRenderer(m)
    no_shadow = {mujoco.mjtRndFlag.mjRND_SHADOW: 0, mujoco.mjtRndFlag.mjRND_REFLECTION: 0}
    hidden = mujoco.MjvOption()
    hidden.geomgroup[TRANSPARENT_GROUP] = 0
    # Interleaved sizes and kinds, as an events step renders them (event RGB, then depth).
    for _ in range(2):
        rgb = sr.radiance(d, as_uint8=True)
        z = sr.true_depth(d, size=(120, 212))
        z_full = sr.true_depth(d)
    assert np.array_equal(rgb, _reference(m, d, "event_camera", (480, 640), flags=no_shadow))
    want = _reference(m, d, "depth_camera", (120, 212), depth=True, option=hidden)
    assert np.array_equal(z, want)
    want = _reference(m, d, "depth_camera", (480, 848), depth=True, option=hidden)
    assert np.array_equal(z_full, want)
    assert np.array_equal(sr.rgb(d, -1, (240, 320)), _reference(m, d, -1, (240, 320)))
    with pytest.raises(SceneError, match="exceeds the model's offscreen buffer"):
        sr.true_depth(d, size=(4000, 4000))
    with pytest.raises(SceneError, match="nope"):
        sr.rgb(d, "nope")
    sr.close()
    world.close()
