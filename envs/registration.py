"""Gymnasium registration of evgrasp's environments (imports nothing heavy).

``import evgrasp`` calls :func:`register_envs`, as Gymnasium-Robotics and other environment
packages do; ``gym.register_envs(evgrasp)`` and ``gym.make("evgrasp:evgrasp/...")`` (Gymnasium
imports the module before the id) therefore work too. The entry point is a string, so MuJoCo is
imported only when an environment is made. Registering twice is a no-op.
"""

from __future__ import annotations

ENV_ID = "evgrasp/TransparentCubeGrasp-v0"
OBJECT_ENV_ID = "evgrasp/TransparentObjectGrasp-v0"
"""Any kind of the object set (``object="random"`` by default; :mod:`evgrasp.envs.object_env`)."""
MAX_EPISODE_STEPS = 600
"""Time limit in steps: 12 s of simulated time at the default ``control_dt`` of 0.02 s."""


def register_envs() -> None:
    """Register ``evgrasp/TransparentCubeGrasp-v0`` and ``evgrasp/TransparentObjectGrasp-v0``
    (lazy entry points: no MuJoCo import)."""
    from gymnasium.envs.registration import register, registry

    if OBJECT_ENV_ID not in registry:
        register(
            id=OBJECT_ENV_ID,
            entry_point="evgrasp.envs.object_env:TransparentObjectGraspEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
        )
    if ENV_ID in registry:
        return
    register(
        id=ENV_ID,
        entry_point="evgrasp.envs.grasp_env:TransparentCubeGraspEnv",
        vector_entry_point="evgrasp.envs.vector:BatchedVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
