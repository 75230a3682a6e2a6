"""Learning with the environment: the GL / triton load order, ImageObservation, SB3.

The SB3 tests skip when stable-baselines3 is not installed (the ``rl`` extra); the load-order
test skips when triton is not installed.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from evgrasp.envs.errors import EnvError, SceneError
from evgrasp.envs.registration import ENV_ID
from evgrasp.envs.wrappers import (
    ImageObservation,
    depth_codes,
    depth_from_codes,
    log_count_table,
)

ROOT = Path(__file__).resolve().parents[1]
HAS_SB3 = importlib.util.find_spec("stable_baselines3") is not None
needs_sb3 = pytest.mark.skipif(not HAS_SB3, reason="stable-baselines3 not installed (rl extra)")

# Render the events camera once through evgrasp, then load triton's LLVM as torch.optim does.
_RENDER_THEN_TRITON = """
import hashlib
import evgrasp
from evgrasp.envs.gl_load_order import llvm_mapped
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.world import SimScene
from evgrasp.envs.scene import SceneOptions
scene = SimScene.build(SceneOptions())
r = SceneRenderer(scene.model)
img = r.rgb(scene.data, "event_camera")
print("image", hashlib.sha1(img.tobytes()).hexdigest(), "llvm", llvm_mapped(), flush=True)
import triton._C.libtriton
img2 = r.rgb(scene.data, "event_camera")
print("after", hashlib.sha1(img2.tobytes()).hexdigest(), flush=True)
r.close()
"""


def _run_python(code: str, cwd: Path, **env: str) -> subprocess.CompletedProcess:
    full_env = {**os.environ, **env}
    return subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, env=full_env, capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip


@pytest.mark.skipif(importlib.util.find_spec("triton") is None, reason="triton not installed")
def test_triton_after_render_crashes_without_the_load_order_fix_and_not_with_it(tmp_path):
    bare = _run_python(_RENDER_THEN_TRITON, tmp_path, EVGRASP_PRELOAD_TRITON="0")
    if "llvm False" in bare.stdout:
        pytest.skip("this GL driver maps no libLLVM: nothing to guard against")
    assert bare.returncode == -signal.SIGSEGV, (bare.returncode, bare.stderr[-2000:])
    assert "after" not in bare.stdout
    fixed = _run_python(_RENDER_THEN_TRITON, tmp_path)
    assert fixed.returncode == 0, fixed.stderr[-2000:]
    # Rendering is unchanged by the preload, before and after triton is imported.
    image = bare.stdout.split()[1]
    assert fixed.stdout.split()[1] == image
    assert fixed.stdout.split("after")[1].split()[0] == image


def test_prepare_gl_is_a_no_op_when_switched_off(monkeypatch):
    from evgrasp.envs import gl_load_order

    monkeypatch.setattr(gl_load_order, "_done", False)
    monkeypatch.setenv(gl_load_order.ENV_SWITCH, "0")
    assert gl_load_order.prepare_gl() is False
    assert gl_load_order.prepare_gl() is False  # and cheap afterwards


# ---------------------------------------------------------------------------- scalings
def test_log_count_table_is_monotone_from_zero_to_full_scale():
    lut = log_count_table(4096)
    assert lut.dtype == np.uint8 and lut.shape == (65536,)
    assert lut[0] == 0 and lut[4096] == 255 and lut[65535] == 255
    assert np.all(np.diff(lut.astype(int)) >= 0)
    assert 0 < lut[1] < lut[2] < lut[3]  # one or two noise events stay visible
    # Relative step of the code (ln(4097)/255 = 3.3 %) is below Poisson noise up to ~900.
    c = np.arange(30, 900)
    step = np.exp(np.log1p(4096) / 255) - 1
    assert np.all(step < 1 / np.sqrt(c))
    with pytest.raises(SceneError, match="full_scale"):
        log_count_table(0)


def test_depth_codes_round_trip_within_half_a_step():
    z = np.array([0.0, 0.1, 0.3964, 0.9, 1.1, 2.5, -1.0, np.nan], dtype=np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # NaN in the cast: replaced by 0
        codes = depth_codes(z, 0.1, 1.1)
    assert codes.tolist()[:6] == [0, 1, round(0.2964 * 254 + 1), 204, 255, 255]
    assert codes[6] == 0 and codes[7] == 0
    back = depth_from_codes(codes[1:5], 0.1, 1.1)
    assert np.all(np.abs(back - z[1:5]) <= 0.5 / 254 + 1e-6)


# ---------------------------------------------------------------------------- wrapper
@pytest.fixture(scope="module")
def events_env():
    env = gym.make(ENV_ID, obs_mode="events")
    yield env
    env.close()


def test_image_observation_spaces_and_values(events_env):
    env = ImageObservation(events_env)
    sp = env.observation_space
    assert sp["events"].shape == (2, 120, 160) and sp["events"].dtype == np.uint8
    assert sp["depth"].shape == (1, 120, 212) and sp["depth"].dtype == np.uint8
    for k in ("events", "depth"):
        assert np.all(sp[k].low == 0) and np.all(sp[k].high == 255)
    assert env.full_scale == 256 * 16  # 4x4 sensor pixels per bin
    # The default observation is untouched.
    assert events_env.observation_space["events"].dtype == np.uint16

    obs, _ = env.reset(seed=3)
    a = np.zeros(7, np.float32)
    a[:3] = [1.0, 0.5, 0.5]  # move: the window fills with events
    for _ in range(5):
        obs, *_ = env.step(a)
    assert sp.contains(obs)
    raw = events_env.unwrapped._obs()  # the same state, without the wrapper
    for k in ("joint_pos", "joint_vel", "gripper", "tcp_pose"):
        np.testing.assert_array_equal(obs[k], raw[k])
    np.testing.assert_array_equal(obs["events"], log_count_table(4096)[raw["events"]])
    assert obs["events"].max() > 100  # moving edges are bright, not clipped to a few codes
    valid = obs["depth"][0] > 0
    assert valid.mean() > 0.8
    # Depth of valid pixels decodes to the measured depth within a code (+ noise of re-draw).
    z = depth_from_codes(obs["depth"][0], 0.1, 1.1)
    assert 0.3 < np.median(z[valid]) < 0.5  # sponge / table ~0.4 m below the camera


def test_image_observation_rejects_state_mode_and_bad_scales(events_env):
    with pytest.raises(EnvError, match="obs_mode='events'"):
        state_env = gym.make(ENV_ID, obs_mode="state")
        try:
            ImageObservation(state_env)
        finally:
            state_env.close()
    with pytest.raises(SceneError, match="z_near"):
        ImageObservation(events_env, z_near=1.0, z_far=0.5)
    with pytest.raises(SceneError, match="events_per_pixel"):
        ImageObservation(events_env, events_per_pixel=0)


# ---------------------------------------------------------------------------- SB3
@needs_sb3
def test_sb3_check_env_is_clean_and_picks_nature_cnn(events_env):
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.torch_layers import NatureCNN

    env = ImageObservation(events_env)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert [str(w.message) for w in caught] == []
    # Built after the env has rendered: torch.optim loads triton here (the load-order crash).
    model = PPO("MultiInputPolicy", env, n_steps=16, batch_size=16, n_epochs=1, seed=0)
    nets = model.policy.features_extractor.extractors
    assert isinstance(nets["events"], NatureCNN) and isinstance(nets["depth"], NatureCNN)
    model.learn(16)
    assert model.num_timesteps == 16


def _train(tmp_path: Path, *args: str) -> dict:
    cmd = [sys.executable, str(ROOT / "scripts" / "train_sb3.py"), "--out", str(tmp_path / "o")]
    proc = subprocess.run([*cmd, *args], cwd=tmp_path, capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@needs_sb3
def test_train_script_state_smoke(tmp_path):
    res = _train(tmp_path, "--mode", "state", "--steps", "256", "--n-steps", "128",
                 "--eval-episodes", "0")  # fmt: skip
    assert res["steps"] == 256 and res["steps_per_s"] > 0
    assert res["features_extractors"]["cube_pose"] == "Flatten"
    assert (tmp_path / "o" / "model.zip").is_file()
    assert (tmp_path / "o" / "progress.csv").read_text().startswith(("rollout", "time", "train"))
    assert (tmp_path / "o" / "episodes.csv").read_text().startswith("timesteps,return")
    from stable_baselines3 import PPO

    model = PPO.load(tmp_path / "o" / "model.zip", device="cpu")
    env = gym.make(ENV_ID, obs_mode="state")
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action)


def test_train_script_rejects_bad_arguments(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "train_sb3.py"), "--steps", "0"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2 and "--steps" in proc.stderr
    assert "Traceback" not in proc.stderr


@needs_sb3
@pytest.mark.slow
def test_train_script_events_2048_steps_uses_the_cnn(tmp_path):
    res = _train(tmp_path, "--mode", "events", "--steps", "2048")
    assert res["steps"] == 2048
    assert res["features_extractors"]["events"] == "NatureCNN"
    assert res["features_extractors"]["depth"] == "NatureCNN"
    assert res["steps_per_s"] > 0.1
