"""The transparent objects evgrasp knows, as pure geometry: shape, size, symmetry and grasp.

One :class:`ObjectShape` per object: its ``kind`` and two sizes, ``width`` and ``height`` in
[m]. The object frame has its origin at the centre of the object's bounding box, z up, resting
on its support with its bottom at ``z = -height_z / 2``:

- ``cube``: edge ``width`` (``height`` = ``width``); yaw repeats every pi/2.
- ``cylinder``: a solid cylinder standing upright, diameter ``width``, height ``height``;
  no yaw.
- ``prism``: an equilateral triangular prism LYING on one of its rectangle faces: triangle side
  ``width`` (across, object y), length ``height`` along the prism's axis (object x); its two
  triangle end faces are parallel, which is where a parallel gripper holds it. Bounding-box
  height is the triangle's height ``width * sqrt(3) / 2``; yaw repeats every pi.
- ``glass``: a drinking glass open at the top, outer diameter ``width``, height ``height``,
  walls :data:`GLASS_WALL` thick on a :data:`GLASS_BASE` thick base; no yaw.

The grasp (:meth:`ObjectShape.grasp_height`, :meth:`ObjectShape.grasp_width`): fingers close
along the object's x axis (cube, prism: the end faces; cylinder, glass: across the diameter,
by the glass's wall), at a height that keeps the finger pads off the support and the gripper's
palm off the object's top. The gripper numbers are the 2F-85-like gripper's
(``assets/ur5e/gripper.xml``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

KINDS = ("cube", "cylinder", "prism", "glass")
"""The known object kinds."""

GRIPPER_STROKE = 0.085
"""Opening of the open gripper between its pads, in [m]."""
GRIPPER_MAX_WIDTH = 0.075
"""Widest object the gripper is asked to hold [m]: the stroke less 5 mm approach margin a side."""
PAD_HALF_HEIGHT = 0.019
"""Half height of a finger pad about the TCP, in [m]."""
PAD_CLEARANCE = 0.003
"""Pads' bottom edge at least this high above the support, in [m]."""
PALM_ABOVE_TCP = 0.033
"""Height of the palm's underside above the TCP, in [m]."""
PALM_CLEARANCE = 0.005
"""Object's top at least this far below the palm, in [m]."""
GLASS_WALL = 0.0025
"""Wall thickness of a glass, in [m]."""
GLASS_BASE = 0.008
"""Base thickness of a glass, in [m]."""

SQRT3 = math.sqrt(3.0)


@dataclass(frozen=True)
class ObjectShape:
    """An object's kind and size (see the module docstring for what the sizes mean).

    Attributes:
        kind: One of :data:`KINDS`.
        width: Cube edge, cylinder / glass outer diameter, prism triangle side, in [m].
        height: Cylinder / glass height, prism length, in [m] (cube: its edge).
    """

    kind: str
    width: float
    height: float

    @property
    def height_z(self) -> float:
        """Height of the resting object above its support, in [m]."""
        if self.kind == "prism":
            return self.width * SQRT3 / 2
        return self.height

    @property
    def yaw_period(self) -> float | None:
        """Period of the shape's yaw symmetry in [rad]; None for round shapes."""
        return {"cube": math.pi / 2, "prism": math.pi}.get(self.kind)

    @property
    def round(self) -> bool:
        """Rotationally symmetric about z (cylinder, glass): no yaw."""
        return self.yaw_period is None

    def footprint_half(self) -> tuple[float, float]:
        """Half extents (x, y) of the footprint in the object frame, in [m]."""
        if self.kind == "prism":
            return self.height / 2, self.width / 2
        return self.width / 2, self.width / 2

    def footprint_radius(self) -> float:
        """Radius of the smallest circle about the centre holding the footprint, in [m]."""
        hx, hy = self.footprint_half()
        return self.width / 2 if self.round else math.hypot(hx, hy)

    def hull_points(self, n_round: int = 48) -> np.ndarray:
        """Points whose convex hull is the object, in the object frame. Shape (N, 3) [m]."""
        h = self.height_z / 2
        if self.kind == "cube":
            a = self.width / 2
            return np.array([[x, y, z] for x in (-a, a) for y in (-a, a) for z in (-h, h)])
        if self.kind == "prism":
            lx, s = self.height / 2, self.width / 2
            tri = [(-s, -h), (s, -h), (0.0, h)]
            return np.array([[x, y, z] for x in (-lx, lx) for y, z in tri])
        t = np.linspace(0, 2 * math.pi, n_round, endpoint=False)
        r = self.width / 2
        ring = np.stack([r * np.cos(t), r * np.sin(t)], axis=1)
        return np.concatenate([np.c_[ring, np.full(n_round, z)] for z in (-h, h)])

    def grasp_height(self) -> float:
        """TCP height above the support for the grasp, in [m]: the bounding-box centre, raised
        to keep the pads off the support and the palm above the object's top."""
        top = self.height_z
        z = max(top / 2, PAD_HALF_HEIGHT + PAD_CLEARANCE)
        return max(z, top - PALM_ABOVE_TCP + PALM_CLEARANCE)

    def grasp_width(self) -> float:
        """Distance between the pads when they touch the object, in [m] (object x axis)."""
        return self.height if self.kind == "prism" else self.width

    def grasp_offset(self) -> np.ndarray:
        """TCP position of the grasp in the object frame, (3,) [m]."""
        return np.array([0.0, 0.0, self.grasp_height() - self.height_z / 2])
