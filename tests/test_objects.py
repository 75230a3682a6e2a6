"""Transparent objects beyond the cube: scene, detection, grasp, unknown objects, env, dataset.

Small versions of the acceptance checks in the fast set; the full-size ones (30 detection
trials and 20 grasp episodes per kind, 20 unknown-object episodes per kind, the events-mode
env check) are marked slow.
"""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest
from test_cli import run_cli

from evgrasp.envs.errors import SceneError
from evgrasp.envs.objects import DENSITY, make_shape, sample_shape
from evgrasp.envs.scene import (
    TRANSPARENT_GROUP,
    SceneOptions,
    object_geoms,
    object_lift,
)
from evgrasp.envs.world import SimScene
from evgrasp.perception.object_shapes import GRIPPER_MAX_WIDTH
from evgrasp.perception.unknown_object import _hull, _View, fit_height, narrowest_width

KINDS = ("cylinder", "prism", "glass")


def _volume(kind: str, w: float, h: float) -> float:
    from evgrasp.perception.object_shapes import GLASS_BASE, GLASS_WALL

    if kind == "cylinder":
        return math.pi * w * w / 4 * h
    if kind == "prism":
        return math.sqrt(3) / 4 * w * w * h
    r = w / 2
    return math.pi * r * r * GLASS_BASE + math.pi * (r * r - (r - GLASS_WALL) ** 2) * (
        h - GLASS_BASE
    )


@pytest.mark.parametrize("kind", KINDS)
def test_object_is_transparent_heavy_as_its_material_and_rests_on_the_sponge(kind: str) -> None:
    w, h = {"cylinder": (0.04, 0.06), "prism": (0.045, 0.03), "glass": (0.065, 0.09)}[kind]
    scene = SimScene.build(SceneOptions(object=kind, object_size=(w, h), cube_xy=(0.02, 0.01)))
    m, d = scene.model, scene.data
    geoms = object_geoms(m)
    assert len(geoms) >= 1 and np.all(m.geom_group[geoms] == TRANSPARENT_GROUP)
    assert np.all(m.geom_rgba[geoms, 3] < 0.5)
    mass = float(m.body("object").mass[0])
    # The glass's wall polygon is a little larger than the circle it stands for.
    assert mass == pytest.approx(DENSITY[kind] * _volume(kind, w, h), rel=0.06)
    mujoco.mj_step(m, d, nstep=500)
    assert abs(object_lift(m, d)) < 0.002  # resting, not sinking or bouncing
    assert np.linalg.norm(d.body("object").xpos[:2] - m.body("object").pos[:2]) < 0.001


def test_random_draws_every_kind_within_its_range() -> None:
    rng = np.random.default_rng(0)
    shapes = [sample_shape(rng, "random") for _ in range(40)]
    assert {s.kind for s in shapes} == {"cube", "cylinder", "prism", "glass"}
    assert all(s.grasp_width() <= GRIPPER_MAX_WIDTH for s in shapes)


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: SceneOptions(object="bottle").validate(), "cube, cylinder, prism, glass"),
        (lambda: make_shape("glass", (0.09, 0.09)), "[0.04, 0.075]"),
        (lambda: make_shape("cylinder", (0.04, 0.3)), "height=0.3"),
    ],
)
def test_bad_object_options_name_the_allowed_values(call, words: str) -> None:
    with pytest.raises(SceneError) as exc:
        call()
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_cli_bad_object_is_a_one_line_usage_error() -> None:
    for args in (("demo", "--object", "bottle"), ("detect", "--sim", "--object", "vase"),
                 ("demo", "--object", "glass", "--object-size", "0.1", "0.09")):  # fmt: skip
        proc = run_cli(*args)
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "random, unknown" in run_cli("demo", "--object", "bottle").stderr


def _synthetic_views(foot: np.ndarray, h: float, cams: list[np.ndarray]) -> list[_View]:
    """Silhouettes on the support (z = 0) of a vertical-walled object, seen from ``cams``."""
    views = []
    for c in cams:
        k = c[2] / (c[2] - h)
        views.append(_View(_hull(np.r_[foot, c[:2] + k * (foot - c[:2])]), c, 0.0, None))
    return views


def test_unknown_height_and_grasp_from_two_synthetic_views() -> None:
    cams = [np.array([0.0, 0.5, 0.40]), np.array([0.04, 0.47, 0.40])]
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    disc = np.c_[0.02 * np.cos(t), 0.02 * np.sin(t)] + [0.05, 0.5]
    h, foot, iou = fit_height(_synthetic_views(disc, 0.07, cams))
    assert h == pytest.approx(0.07, abs=0.002) and iou > 0.98
    rect = np.array([[0, 0], [0.03, 0], [0.03, 0.046], [0, 0.046]]) + [0.01, 0.52]
    h, foot, _ = fit_height(_synthetic_views(rect, 0.04, cams))
    width, yaw, centre = narrowest_width(foot)
    assert h == pytest.approx(0.04, abs=0.002)
    assert width == pytest.approx(0.03, abs=0.001)
    assert min(yaw, math.pi - yaw) < math.radians(2)  # closing along x, across the 30 mm
    assert np.allclose(centre, [0.025, 0.543], atol=0.001)


@pytest.mark.parametrize("kind", KINDS)
def test_detection_small(kind: str) -> None:
    from evgrasp.jobs.object_detect import run_object_sim

    r = run_object_sim(kind, 2, seed=5, window=20.0, empty_trials=1, quiet=True)
    assert r["detected"] == 2, r["failures"]
    assert r["position_error_mm"]["max"] <= 3.0
    assert r["false_positives"] == 0


def test_detect_cli_object_json_keys() -> None:
    proc = run_cli("detect", "--sim", "--object", "cylinder", "--trials", "1",
                   "--empty-trials", "1", "--accumulate", "10", "--json", "--quiet")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in ("detection_rate", "position_error_mm", "yaw_error_deg", "false_positives"):
        assert key in out
    assert out["object"] == "cylinder" and out["per_kind"]["cylinder"]["trials"] == 1


@pytest.fixture(scope="module")
def ik():
    from evgrasp.controllers.ik_controller import IKController

    return IKController()


@pytest.mark.parametrize("kind", KINDS)
def test_grasp_with_perception_small(ik, kind: str) -> None:
    from evgrasp.envs.episode import run_episode

    r = run_episode(0, oracle=False, window=2.0, ik=ik, object=kind)
    assert r["success"], r
    assert r["collisions"] == 0 and r["object"] == kind


def test_object_env_check_and_random_kinds() -> None:
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import evgrasp  # noqa: F401
    from evgrasp.envs.registration import OBJECT_ENV_ID

    env = gym.make(OBJECT_ENV_ID, obs_mode="state")
    check_env(env.unwrapped, skip_render_check=True)
    kinds = set()
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        kinds.add(info["object"]["kind"])
        assert env.observation_space.contains(obs) and "object_pose" in obs
    assert len(kinds) >= 3
    obs2, info2 = env.reset(seed=11)
    assert info2["object"] == info["object"]
    assert np.allclose(obs2["object_pose"], obs["object_pose"])
    env.close()
    with pytest.raises(SceneError, match="cylinder, prism, glass"):
        gym.make(OBJECT_ENV_ID, object="vase")
    with pytest.raises(SceneError, match=r"0\.075"):
        gym.make(OBJECT_ENV_ID, object="cylinder", object_size=(0.08, 0.05))


def test_dataset_sample_labels_the_object_and_its_mask() -> None:
    from evgrasp.datasets.sample import SampleConfig, SampleMaker

    maker = SampleMaker(SampleConfig(seed=3, duration=0.5, object="glass"))
    try:
        s = maker.make(0)
    finally:
        maker.close()
    lab = s.labels
    assert lab["object"] == "glass" and len(lab["object_size_m"]) == 2
    assert "T_base_object" in lab and "cube_size_m" not in lab
    x0, y0, x1, y1 = lab["object_box_xyxy"]
    assert s.mask.sum() > 0.5 * (x1 - x0) * (y1 - y0)


# ------------------------------------------------------------------ full-size acceptance


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_detection_acceptance(kind: str) -> None:
    from evgrasp.jobs.object_detect import run_object_sim

    r = run_object_sim(kind, 30, seed=0, window=20.0, empty_trials=20, quiet=True)
    assert r["detection_rate"] >= 0.97, r["failures"]
    assert r["position_error_mm"]["p95"] <= 3.0
    assert r["false_positives"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("unknown", [False, True], ids=["known", "unknown"])
@pytest.mark.parametrize("kind", KINDS)
def test_grasp_acceptance(ik, kind: str, unknown: bool) -> None:
    from evgrasp.envs.episode import World, run_episode

    world = World()
    try:
        rs = [run_episode(s, False, 2.0, ik, world=world, object=kind, unknown=unknown)
              for s in range(20)]  # fmt: skip
    finally:
        world.close()
    rate = np.mean([r["success"] for r in rs])
    assert rate >= (0.90 if unknown else 0.95), [r["reason"] for r in rs if not r["success"]]
    assert sum(r["collisions"] for r in rs) == 0


@pytest.mark.slow
def test_object_env_check_events_mode() -> None:
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import evgrasp  # noqa: F401
    from evgrasp.envs.registration import OBJECT_ENV_ID

    env = gym.make(OBJECT_ENV_ID, obs_mode="events")
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.slow
def test_scripted_env_policy_grasps_a_glass_through_the_env_api() -> None:
    import gymnasium as gym

    import evgrasp  # noqa: F401
    from evgrasp.envs.env_policy import ScriptedEnvPolicy, run_env_episode
    from evgrasp.envs.registration import OBJECT_ENV_ID

    env = gym.make(OBJECT_ENV_ID, object="glass", obs_mode="events", event_size=(640, 480),
                   depth_size=(424, 240))  # fmt: skip
    try:
        r = run_env_episode(env, ScriptedEnvPolicy(env), seed=0)
    finally:
        env.close()
    assert r["success"], r
    assert r["position_error_mm"] <= 3.0
