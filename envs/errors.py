"""Exception type of :mod:`evgrasp.envs`."""


class SceneError(ValueError):
    """A scene, rendering or environment option is invalid. The message names the option."""
