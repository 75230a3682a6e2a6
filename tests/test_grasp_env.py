"""The Gymnasium environment: registration, checker, determinism, vector envs, bad input."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import warnings
from importlib import metadata
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import evgrasp  # noqa: F401  (registers the environments)
from evgrasp.envs.errors import EnvError, SceneError
from evgrasp.envs.registration import ENV_ID, MAX_EPISODE_STEPS


@pytest.mark.parametrize(
    ("prelude", "env_id"),
    [
        ("import evgrasp", ENV_ID),
        ("import evgrasp; gym.register_envs(evgrasp)", ENV_ID),
        ("", f"evgrasp:{ENV_ID}"),  # Gymnasium imports the module named before the colon
    ],
    ids=["import", "register_envs", "module-prefix"],
)
def test_registration_the_ecosystem_way(prelude: str, env_id: str):
    code = (
        f"import gymnasium as gym\n{prelude}\n"
        f"env = gym.make({env_id!r}, obs_mode='state')\n"
        "obs, _ = env.reset(seed=0)\n"
        f"assert env.spec.max_episode_steps == {MAX_EPISODE_STEPS}\n"
        "print(sorted(obs))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tempfile.gettempdir(), timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "cube_pose" in out.stdout


def test_no_start_up_hook_is_installed():
    """No evgrasp .pth file runs code at interpreter start (editable installs have only
    setuptools' own ``__editable__`` path file), and no dead plugin entry point."""
    import site

    for folder in [*site.getsitepackages(), site.getusersitepackages()]:
        assert not list(Path(folder).glob("evgrasp*.pth")), folder
    dist = metadata.distribution("evgrasp")
    assert not [ep for ep in dist.entry_points if ep.group == "gymnasium.envs"]


@pytest.mark.parametrize("obs_mode", ["state", "events"])
def test_check_env_passes(obs_mode):
    env = gym.make(ENV_ID, obs_mode=obs_mode, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's warnings count as failures here
        check_env(env.unwrapped)
    frame = env.unwrapped.render()
    assert frame.shape == (480, 640, 3) and frame.std() > 5
    env.close()


def _rollout(seed: int, steps: int, **kwargs):
    env = gym.make(ENV_ID, **kwargs)
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    rewards = []
    for _ in range(steps):
        obs, r, _, truncated, _ = env.step(env.action_space.sample())
        trace.append(obs)
        rewards.append(r)
        assert not truncated
    env.close()
    return trace, rewards


def test_same_seed_same_observations_rewards_and_events():
    a, ra = _rollout(3, 50, obs_mode="events")
    b, rb = _rollout(3, 50, obs_mode="events")
    assert ra == rb
    for oa, ob in zip(a, b, strict=True):
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k], err_msg=k)
    assert a[-1]["events"].sum() > 0
    c, _ = _rollout(4, 5, obs_mode="events")
    assert not np.array_equal(c[-1]["events"], a[5]["events"])


def test_still_arm_accumulates_static_events_over_the_window():
    env = gym.make(ENV_ID, obs_mode="events", window_s=0.2)
    env.reset(seed=0)
    hold = np.zeros(7, np.float32)
    hold[6] = -1
    totals = []
    for _ in range(30):
        obs, *_ = env.step(hold)
        totals.append(int(obs["events"].sum()))
    env.close()
    # Growing for 10 steps (0.2 s), then a sliding window: about flat.
    assert totals[4] < totals[9]
    assert 0.5 * totals[4] < totals[9] - totals[4] < 2.0 * totals[4]
    late = np.array(totals[15:])
    assert late.std() < 0.1 * late.mean()
    assert obs["depth"].dtype == np.float32 and (obs["depth"] > 0).mean() > 0.8


def test_binned_still_path_keeps_the_emulators_statistics():
    """At 160x120 a still step draws each bin's noise counts as Poisson and its pixels' leak
    events as periodic; the pixel-by-pixel static path on the same sensor must agree in mean,
    bin by bin, and in spread (leak-dominated pixels fire like clockwork: Poisson leak
    would double the spread)."""
    from evgrasp.perception.events import EventEmulator

    em = EventEmulator(seed=3)
    y, x = np.mgrid[0:480, 0:640]
    img = (0.03 + 0.9 * (x / 640) * (0.5 + 0.5 * (y > 240))).astype(np.float32)
    em.reset(img)
    # 10 s: past the start-up of the exact path's leak phases (a few % low in the first 2 s).
    exact = em.accumulate_static(img, 10.0).reshape(2, 120, 4, 160, 4).sum(axis=(2, 4))
    sampler = em.binned_still(img, 4)
    mean = 10.0 * sampler.rates
    binned = sum(sampler.step(sampler.t + 0.02) for _ in range(500))
    for c in (0, 1):
        assert abs(exact[c].sum() / mean[c].sum() - 1) < 0.03
        assert abs(binned[c].sum() / mean[c].sum() - 1) < 0.03
    # Bin by bin, about the same spread around the mean (index of dispersion near 1).
    d_exact = np.var(exact - mean) / mean.mean()
    d_binned = np.var(binned - mean) / mean.mean()
    assert 0.7 < d_exact / d_binned < 1.3
    # In the environment: still steps, then motion (the emulator resumes), then still again.
    env = gym.make(ENV_ID, obs_mode="events", event_size=(160, 120), window_s=0.2)
    env.reset(seed=0)
    hold = np.zeros(7, np.float32)
    hold[6] = -1
    move = hold.copy()
    move[0] = 0.5
    # The arm takes ~15 steps to come to rest after the last move command.
    totals = [int(env.step(a)[0]["events"].sum()) for a in [hold] * 15 + [move] * 5 + [hold] * 30]
    env.close()
    still = totals[14]
    assert max(totals[15:20]) > 2 * still  # motion: signal events on top of the noise
    assert 0.7 * still < totals[-1] < 1.5 * still  # still again: back to the static level


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs_run_4_envs_for_100_steps(mode, tmp_path, monkeypatch):
    # Async workers are spawned (a fork of this process, which has rendered, can deadlock in
    # Mesa), from a folder outside the checkout (whose evgrasp/ would shadow the package).
    monkeypatch.chdir(tmp_path)
    kwargs = {"vector_kwargs": {"context": "spawn"}} if mode == "async" else {}
    envs = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode=mode, obs_mode="state", **kwargs)
    try:
        obs, _ = envs.reset(seed=0)
        assert obs["cube_pose"].shape == (4, 7)
        # Different scenes per sub-env (seeds 0..3).
        assert len({tuple(np.round(p[:2], 4)) for p in obs["cube_pose"]}) == 4
        for _ in range(100):
            obs, r, *_ = envs.step(envs.action_space.sample())
        assert np.all(np.isfinite(r)) and obs["joint_pos"].shape == (4, 6)
    finally:
        envs.close()


def test_gymnasium_mujoco_conventions():
    env = gym.make(ENV_ID, obs_mode="state", control_dt=0.04)
    u = env.unwrapped
    assert isinstance(u.model, mujoco.MjModel) and isinstance(u.data, mujoco.MjData)
    assert u.frame_skip == 20 and u.dt == pytest.approx(0.04) == u.model.opt.timestep * 20
    env.close()


def test_time_limit_truncates():
    env = gym.make(ENV_ID, obs_mode="state", max_episode_steps=5)
    env.reset(seed=0)
    flags = [env.step(np.zeros(7, np.float32))[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]
    env.close()


def test_bad_actions_and_kwargs():
    with pytest.raises(TypeError, match="bogus, colour"):
        gym.make(ENV_ID, obs_mode="state", colour="red", bogus=1)
    with pytest.raises(SceneError, match="obs_mode"):
        gym.make(ENV_ID, obs_mode="pixels")
    with pytest.raises(SceneError, match="event_size"):
        gym.make(ENV_ID, event_size=(100, 100))
    env = gym.make(ENV_ID, obs_mode="state").unwrapped
    env.reset(seed=0)
    with pytest.raises(EnvError, match="NaN"):
        env.step(np.array([np.nan, 0, 0, 0, 0, 0, 0], np.float32))
    with pytest.warns(UserWarning, match="clipped"):
        env.step(np.full(7, 5.0, np.float32))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.step(np.full(7, 5.0, np.float32))  # warned once only
    env.close()


def test_ee_delta_moves_the_tcp_and_joint_delta_moves_joints():
    env = gym.make(ENV_ID, obs_mode="state").unwrapped
    obs, _ = env.reset(seed=0)
    a = np.zeros(7, np.float32)
    a[2] = 1.0  # +z at 10 mm per step
    for _ in range(20):
        obs2, *_ = env.step(a)
    dz = obs2["tcp_pose"][2] - obs["tcp_pose"][2]
    assert 0.15 < dz < 0.21
    assert np.abs(obs2["tcp_pose"][:2] - obs["tcp_pose"][:2]).max() < 0.005
    env.close()
    env = gym.make(ENV_ID, obs_mode="state", control_mode="joint_delta").unwrapped
    obs, _ = env.reset(seed=0)
    a = np.zeros(7, np.float32)
    a[0] = 1.0
    for _ in range(10):
        obs2, *_ = env.step(a)
    assert obs2["joint_pos"][0] - obs["joint_pos"][0] == pytest.approx(0.5, abs=0.05)
    env.close()


def test_scripted_policy_grasps_through_the_env_api():
    from evgrasp.envs.env_policy import ScriptedEnvPolicy, run_env_episode

    env = gym.make(ENV_ID, obs_mode="events", event_size=(640, 480), depth_size=(424, 240))
    result = run_env_episode(env, ScriptedEnvPolicy(env), seed=1)
    env.close()
    assert result["success"], result
    assert result["position_error_mm"] < 3.0
    assert result["steps"] < MAX_EPISODE_STEPS


def test_batched_vector_env_matches_sync_with_autoreset(tmp_path, monkeypatch):
    """Two workers of two environments each behave like SyncVectorEnv (next-step autoreset)."""
    monkeypatch.chdir(tmp_path)  # spawned workers: outside the checkout

    def make():
        return gym.make(ENV_ID, obs_mode="state", max_episode_steps=6)

    sync = gym.vector.SyncVectorEnv([make] * 4)
    batched = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point",
                           workers=2, obs_mode="state", max_episode_steps=6)  # fmt: skip
    try:
        assert batched.observation_space == sync.observation_space
        assert batched.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"]
        oa, _ = sync.reset(seed=5)
        ob, info = batched.reset(seed=5)
        assert info["_is_success"].all() and info["contact_phase"].shape == (4,)
        actions = np.random.default_rng(0).uniform(-1, 1, (14, 4, 7)).astype(np.float32)
        truncated_seen = False
        for a in actions:
            for k in oa:
                np.testing.assert_allclose(oa[k], ob[k], rtol=0, atol=1e-6, err_msg=k)
            oa, ra, ta, ua, _ = sync.step(a)
            ob, rb, tb, ub, _ = batched.step(a)
            np.testing.assert_allclose(ra, rb, atol=1e-9)
            assert np.array_equal(ta, tb) and np.array_equal(ua, ub)
            truncated_seen |= bool(ub.any())
        assert truncated_seen  # the time limit ended episodes and both reset them alike
    finally:
        sync.close()
        batched.close()
