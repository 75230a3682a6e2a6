"""The MJCF arm against UR's published standard-DH model, and model conventions."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from evgrasp.assets import asset_path
from evgrasp.envs.scene import ARM_JOINTS, arm_qpos_indices

# UR5e standard DH parameters as published by Universal Robots (written here independently of
# the MJCF): T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i).
D = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
A = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
ALPHA = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]


def dh_fk(q: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    for qi, d, a, al in zip(q, D, A, ALPHA, strict=True):
        cq, sq, ca, sa = np.cos(qi), np.sin(qi), np.cos(al), np.sin(al)
        T = T @ np.array(
            [
                [cq, -sq * ca, sq * sa, a * cq],
                [sq, cq * ca, -cq * sa, a * sq],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return T


def _plain(name: str) -> mujoco.MjModel:
    """A model file loaded by MuJoCo alone, as the viewer does (no evgrasp code)."""
    return mujoco.MjModel.from_xml_path(str(asset_path("ur5e", name)))


def test_scene_xml_is_the_complete_world() -> None:
    m = _plain("scene.xml")
    for j in ARM_JOINTS:
        assert m.joint(j).id >= 0
    assert m.site("flange").id >= 0 and m.site("tcp").id >= 0
    assert {m.camera(i).name for i in range(m.ncam)} >= {"event_camera", "depth_camera"}
    assert m.body("cube").id >= 0 and m.body("sponge").id >= 0
    assert m.nkey == 1 and m.key("home").id == 0
    # The home keyframe (defined once, in ur5e.xml) puts the arm at HOME_Q and leaves the
    # cube where scene.xml places it.
    from evgrasp.assets.arm import HOME_Q

    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    assert np.allclose(d.qpos[arm_qpos_indices(m)], HOME_Q)
    adr = m.joint("cube_joint").qposadr[0]
    assert np.allclose(d.qpos[adr : adr + 3], m.body("cube").pos)


def test_ur5e_xml_compiles_alone() -> None:
    m = _plain("ur5e.xml")
    assert m.site("flange").id >= 0 and m.nkey == 1
    with pytest.raises(KeyError):
        m.body("cube")


@pytest.mark.parametrize("which", ["arm", "scene", "built"])
def test_fk_matches_ur_dh(which: str, scene_model, rng) -> None:
    model = {"arm": "ur5e.xml", "scene": "scene.xml"}.get(which)
    model = _plain(model) if model else scene_model
    data = mujoco.MjData(model)
    qa = arm_qpos_indices(model)
    base = model.body("base").id
    lo, hi = model.jnt_range[[model.joint(n).id for n in ARM_JOINTS]].T
    worst_pos, worst_rot = 0.0, 0.0
    for _ in range(200):
        q = rng.uniform(lo, hi)
        data.qpos[qa] = q
        mujoco.mj_kinematics(model, data)
        T_base = np.eye(4)
        T_base[:3, :3] = data.xmat[base].reshape(3, 3)
        T_base[:3, 3] = data.xpos[base]
        T_flange = np.eye(4)
        T_flange[:3, :3] = data.site("flange").xmat.reshape(3, 3)
        T_flange[:3, 3] = data.site("flange").xpos
        T_sim = np.linalg.inv(T_base) @ T_flange
        T_ref = dh_fk(q)
        worst_pos = max(worst_pos, np.linalg.norm(T_sim[:3, 3] - T_ref[:3, 3]))
        cos_angle = (np.trace(T_sim[:3, :3].T @ T_ref[:3, :3]) - 1) / 2
        worst_rot = max(worst_rot, np.degrees(np.arccos(np.clip(cos_angle, -1, 1))))
    assert worst_pos <= 1e-4, f"max position error {worst_pos * 1e3:.4f} mm"
    assert worst_rot <= 0.01, f"max rotation error {worst_rot:.5f} deg"


def test_published_masses_and_limits() -> None:
    model = mujoco.MjModel.from_xml_path(str(asset_path("ur5e", "ur5e.xml")))
    links = ["shoulder_link", "upper_arm_link", "forearm_link"]
    links += ["wrist_1_link", "wrist_2_link", "wrist_3_link"]
    masses = [model.body(n).mass[0] for n in links]
    np.testing.assert_allclose(masses, [3.761, 8.058, 2.846, 1.37, 1.3, 0.365])
    ranges = np.array([model.joint(n).range for n in ARM_JOINTS])
    np.testing.assert_allclose(ranges[:, 1], [2 * np.pi] * 2 + [np.pi] + [2 * np.pi] * 3, rtol=1e-5)
    forces = [model.actuator(i).forcerange[1] for i in range(6)]
    np.testing.assert_allclose(forces, [150, 150, 150, 28, 28, 28])
    assert model.key("home") is not None


@pytest.mark.parametrize("name", ["ur5e.xml", "gripper.xml", "scene.xml"])
def test_asset_compiles_standalone(name: str) -> None:
    mujoco.MjModel.from_xml_path(str(asset_path("ur5e", name)))


def test_arm_holds_home_pose(scene_model) -> None:
    from evgrasp.envs.scene import reset_home

    data = mujoco.MjData(scene_model)
    reset_home(scene_model, data)
    q0 = data.qpos[arm_qpos_indices(scene_model)].copy()
    for _ in range(1000):
        mujoco.mj_step(scene_model, data)
    drift = np.abs(data.qpos[arm_qpos_indices(scene_model)] - q0).max()
    assert drift < 1e-3, f"arm drifted {drift:.2e} rad in 2 s at home"
