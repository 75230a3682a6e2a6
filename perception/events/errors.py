"""Exception type of :mod:`evgrasp.perception.events`."""

from evgrasp.perception.errors import PerceptionError


class EventError(PerceptionError):
    """Invalid input to the event emulator or event I/O. The message names the argument."""
