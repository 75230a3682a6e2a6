"""Errors of dataset generation and reading."""

from __future__ import annotations

from evgrasp.core.errors import EvgraspError


class DatasetError(EvgraspError):
    """A dataset could not be made or read (the message says what to do)."""
