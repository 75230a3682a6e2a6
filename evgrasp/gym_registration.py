"""Gymnasium registration of evgrasp's environments (imports nothing heavy).

Called three ways: by Gymnasium's ``gymnasium.envs`` entry-point plugins (Gymnasium 0.26-0.29),
by the start-up hook ``evgrasp_gym_plugin`` (Gymnasium >= 1.0 no longer loads plugins), and on
``import evgrasp.envs``. Registering twice is a no-op.
"""

from __future__ import annotations

ENV_ID = "evgrasp/TransparentCubeGrasp-v0"
MAX_EPISODE_STEPS = 600
"""Time limit in steps: 12 s of simulated time at the default ``control_dt`` of 0.02 s."""


def register_envs() -> None:
    """Register ``evgrasp/TransparentCubeGrasp-v0`` (lazy entry point: no MuJoCo import)."""
    from gymnasium.envs.registration import register, registry

    if ENV_ID in registry:
        return
    register(
        id=ENV_ID,
        entry_point="evgrasp.envs.grasp_env:TransparentCubeGraspEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
