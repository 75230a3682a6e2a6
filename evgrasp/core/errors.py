"""The root of evgrasp's exceptions.

Every error evgrasp raises on purpose derives from :class:`EvgraspError`, one subclass per
subpackage (``ControllerError``, ``SceneError``, ``PerceptionError``, ``EventError``,
``ConfigError``, :class:`UsageError`); the CLI turns these (and OS errors on user files) into a
one-line message and exit status 2, and shows the traceback of anything else, which is a bug.
"""

from __future__ import annotations


class EvgraspError(Exception):
    """Base of every error evgrasp raises on purpose; the message names what was wrong."""


class UsageError(EvgraspError, ValueError):
    """A command was given arguments it cannot work with (the message names them)."""
