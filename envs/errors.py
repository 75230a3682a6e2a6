"""Exception type of :mod:`evgrasp.envs`."""

from evgrasp.core.errors import EvgraspError


class SceneError(EvgraspError, ValueError):
    """A scene, rendering or environment option is invalid. The message names the option."""


class EnvError(SceneError):
    """A Gymnasium environment was misused at run time (e.g. a NaN action)."""
