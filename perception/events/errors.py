"""Exception type of :mod:`evgrasp.perception.events`."""


class EventError(ValueError):
    """Invalid input to the event emulator or event I/O. The message names the argument."""
