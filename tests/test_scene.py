"""Scene options, randomization, bad input, and the depth model on the transparent cube."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from evgrasp.envs import SceneError, SceneOptions, build_scene
from evgrasp.envs.cameras import camera_intrinsics, camera_pose_world, world_to_pixels
from evgrasp.envs.randomization import sample_scene
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.scene import SPONGE_SIZE, reset_home


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("cube_size", -0.05),
        ("cube_size", float("nan")),
        ("sponge_shade", 0.9),
        ("light_intensity", -1.0),
        ("cube_alpha", 1.5),
        ("cube_xy", (0.5, 0.0)),
        ("camera_mount", "ceiling"),
        ("light_direction", (0.0, 0.0, 1.0)),
    ],
)
def test_bad_option_raises_value_error_naming_it(option: str, value) -> None:
    with pytest.raises(ValueError, match=option.split("_")[0]) as info:
        build_scene(SceneOptions(**{option: value}))
    assert isinstance(info.value, SceneError)
    assert option.split(".")[0] in str(info.value)


def test_cube_is_acrylic_and_sits_on_the_sponge() -> None:
    model = build_scene(SceneOptions(cube_size=0.04))
    assert model.body("cube").mass[0] == pytest.approx(1190 * 0.04**3)
    data = mujoco.MjData(model)
    reset_home(model, data)
    for _ in range(500):
        mujoco.mj_step(model, data)
    top = SPONGE_SIZE[2]
    # The sponge is compliant: the cube sinks in a little but stays on it.
    assert top + 0.02 - 0.004 < data.body("cube").xpos[2] < top + 0.02 + 0.001
    assert model.geom("cube").rgba[3] < 0.5


def test_randomization_is_seeded_and_in_range() -> None:
    a = [sample_scene(np.random.default_rng(7)) for _ in range(2)]
    assert a[0] == a[1]
    rng = np.random.default_rng(8)
    samples = [sample_scene(rng) for _ in range(50)]
    xs = np.array([s.cube_xy for s in samples])
    assert np.all(np.abs(xs[:, 0]) <= 0.15 - 0.025) and np.all(np.abs(xs[:, 1]) <= 0.1 - 0.025)
    assert len({s.cube_yaw for s in samples}) == 50
    for s in samples[:3]:
        build_scene(s)


def test_depth_sees_the_sponge_through_the_cube(rng) -> None:
    options = SceneOptions(camera_mount="overhead", cube_xy=(0.02, 0.01), cube_yaw=0.4)
    model = build_scene(options)
    data = mujoco.MjData(model)
    reset_home(model, data)
    renderer = SceneRenderer(model)
    depth = renderer.depth(data, rng)
    intr = camera_intrinsics(model, "depth_camera")
    T = camera_pose_world(model, data, "depth_camera")
    cube = data.body("cube").xpos
    u, v = np.round(world_to_pixels(intr, T, cube[None])[0]).astype(int)
    patch = depth[v - 5 : v + 6, u - 5 : u + 6]
    valid = patch[patch > 0]
    assert valid.size > 0.8 * patch.size
    cam_height = T[2, 3]
    sponge_depth = cam_height - SPONGE_SIZE[2]
    cube_top_depth = sponge_depth - options.cube_size
    # Depth along the optical axis of a straight-down camera equals the height difference.
    assert np.median(valid) == pytest.approx(sponge_depth, abs=0.003)
    assert abs(np.median(valid) - cube_top_depth) > 0.04
    # Noise is present but small, and depth edges are invalid.
    assert 0 < np.std(valid) < 0.003
    assert (depth == 0).mean() > 0.001
    renderer.close()


def test_scene_factory_is_seeded_and_randomizes_in_place() -> None:
    from evgrasp.envs.world import SimScene

    a, b = SimScene.random(3), SimScene.random(3)
    assert a.options == b.options and np.array_equal(a.data.qpos, b.data.qpos)
    assert SimScene.random(4).options != a.options
    rng = np.random.default_rng(0)
    model = a.model
    new = a.randomize(rng)
    assert a.model is model and new.cube_size == a.options.cube_size and new != b.options
    adr = model.joint("cube_joint").qposadr[0]
    sponge = model.body("sponge").pos
    assert np.allclose(a.data.qpos[adr : adr + 2], np.add(sponge[:2], new.cube_xy))
    # Explicit options for one episode do not leak into the next random one.
    a.apply(new.with_(cube_alpha=0.5))
    assert a.randomize(rng).cube_alpha == a.base.cube_alpha != 0.5
    empty = SimScene.build(SceneOptions(include_cube=False))
    with pytest.raises(KeyError):
        empty.model.body("cube")
