"""Exception type of :mod:`evgrasp.controllers`."""


class ControllerError(RuntimeError):
    """A controller or robot backend cannot do what was asked (unreachable, fault, ...)."""
