"""Exception type of :mod:`evgrasp.perception` (calibration, detection)."""

from evgrasp.core.errors import EvgraspError


class PerceptionError(EvgraspError, ValueError):
    """Invalid input to calibration or detection; the message names files or arguments."""
