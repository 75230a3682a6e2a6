"""Labelled static-scene datasets at scale: ``evgrasp dataset generate`` and a lazy reader.

``evgrasp.datasets.open(DIR)`` returns a :class:`~evgrasp.datasets.reader.Dataset`. Generation
(:mod:`.generate`) runs shards on a local process pool or on Ray (:mod:`.executors`); a
sample depends only on (seed, index) (:mod:`.sample`); shards and the manifest are in
:mod:`.shards`.
"""

from __future__ import annotations


def open(folder):
    """The dataset in ``folder`` (:class:`~evgrasp.datasets.reader.Dataset`)."""
    from evgrasp.datasets.reader import Dataset

    return Dataset(folder)
