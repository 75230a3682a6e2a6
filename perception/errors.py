"""Exception type of :mod:`evgrasp.perception` (calibration, detection)."""


class PerceptionError(ValueError):
    """Invalid input to calibration or detection; the message names files or arguments."""
