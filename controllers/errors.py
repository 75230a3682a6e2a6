"""Exception type of :mod:`evgrasp.controllers`."""

from evgrasp.core.errors import EvgraspError


class ControllerError(EvgraspError, RuntimeError):
    """A controller or robot backend cannot do what was asked (unreachable, fault, ...)."""


class RobotFault(ControllerError):
    """The robot stopped or became unreachable (protective / emergency stop, lost connection,
    stalled data). The backend has already asked the arm to stop; no further command is sent."""
