"""The object set on the sponge: sizes, materials and MuJoCo bodies of the transparent objects.

The geometry of each kind (what its sizes mean, its symmetry, its grasp) is
:class:`~evgrasp.perception.object_shapes.ObjectShape`; this module adds what the simulation
needs: the allowed and the randomized size ranges, the density (PMMA 1190 kg/m^3, soda-lime
glass 2500 kg/m^3) and the bodies, added to the scene's :class:`mujoco.MjSpec` programmatically
(the cube stays the ``cube`` body of ``scene.xml``). Every object's geoms are in the
transparent geom group (hidden from the depth render, which therefore sees the sponge through
them) with the cube's look: pale blue, alpha well below 1, specular.

Collision geometry a parallel gripper can hold: the cylinder is a cylinder, the prism a convex
mesh (6 vertices), the glass convex pieces: a base disc and :data:`GLASS_SEGMENTS` wall boxes
round it. Non-cube objects are the body ``object`` with the free joint ``object_joint`` and a
site ``object_bottom`` at the middle of their bottom face.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from evgrasp.envs.errors import SceneError
from evgrasp.perception.object_shapes import (
    GLASS_BASE,
    GLASS_WALL,
    GRIPPER_MAX_WIDTH,
    KINDS,
    ObjectShape,
)

CHOICES = (*KINDS, "random")
"""What ``--object`` / ``object=`` accepts in the simulation (``unknown`` is a perception
mode on top of one of these)."""

SIZE_LIMITS: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "cube": ((0.01, 0.085), (0.01, 0.085)),
    "cylinder": ((0.02, GRIPPER_MAX_WIDTH), (0.03, 0.12)),
    "prism": ((0.03, 0.06), (0.02, GRIPPER_MAX_WIDTH)),
    "glass": ((0.04, GRIPPER_MAX_WIDTH), (0.05, 0.11)),
}
"""Allowed (width range, height range) per kind in [m]: what the gripper can hold (width along
the grasp axis <= :data:`GRIPPER_MAX_WIDTH`) and the scene fits."""

SIZE_RANGES: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "cube": ((0.04, 0.06), (0.04, 0.06)),
    "cylinder": ((0.03, 0.05), (0.04, 0.08)),
    "prism": ((0.042, 0.05), (0.025, 0.032)),
    "glass": ((0.055, 0.07), (0.08, 0.10)),
}
"""Randomized (width range, height range) per kind in [m] (``random`` and size sampling)."""

DEFAULT_SIZES = {
    "cube": (0.05, 0.05),
    "cylinder": (0.04, 0.06),
    "prism": (0.046, 0.03),
    "glass": (0.065, 0.09),
}
"""Size (width, height) per kind when none is given, in [m]."""

DENSITY = {"cube": 1190.0, "cylinder": 1190.0, "prism": 1190.0, "glass": 2500.0}
"""Density per kind in [kg/m^3]: PMMA (acrylic) and soda-lime glass."""

GLASS_SEGMENTS = 24
"""Wall boxes round a glass (its collision and rendered wall)."""

OBJECT_RGBA = (0.85, 0.92, 1.0)
"""The transparent objects' colour (the cube's acrylic)."""


def check_kind(kind: str, allowed: tuple[str, ...] = CHOICES) -> None:
    """Raise :class:`SceneError` unless ``kind`` is one of ``allowed``."""
    if kind not in allowed:
        raise SceneError(f"unknown object {kind!r}; choose one of {', '.join(allowed)}")


def check_object_option(kind: str) -> None:
    """Raise :class:`SceneError` unless ``kind`` is a ``--object`` value (a kind, ``random``
    or ``unknown``)."""
    check_kind(kind, (*CHOICES, "unknown"))


def object_size(kind: str, size: tuple[float, float] | None) -> tuple[float, float] | None:
    """A user's fixed ``size`` (width, height) [m] for ``kind`` checked (None passes): a size
    needs one kind; raises :class:`SceneError` naming the limits."""
    if size is None:
        return None
    if kind in ("random", "unknown"):
        raise SceneError(f"an object size needs one kind, not {kind!r}; choose one of "
                         f"{', '.join(KINDS)}")  # fmt: skip
    make_shape(kind, tuple(size))
    return float(size[0]), float(size[1])


def make_shape(kind: str, size: tuple[float, float] | None = None) -> ObjectShape:
    """The shape of ``kind`` at ``size`` (width, height) [m] (default :data:`DEFAULT_SIZES`),
    checked against :data:`SIZE_LIMITS`. Raises :class:`SceneError`."""
    check_kind(kind, KINDS)
    w, h = DEFAULT_SIZES[kind] if size is None else size
    if kind == "cube":
        h = w
    (wlo, whi), (hlo, hhi) = SIZE_LIMITS[kind]
    names = _size_names(kind)
    for name, v, lo, hi in ((names[0], w, wlo, whi), (names[1], h, hlo, hhi)):
        if not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
            raise SceneError(
                f"{kind} {name}={v!r} m is outside [{lo}, {hi}] m (what the gripper can hold)"
            )
    return ObjectShape(kind, float(w), float(h))


def _size_names(kind: str) -> tuple[str, str]:
    return {"cube": ("edge", "edge"), "prism": ("side", "length")}.get(kind, ("diameter", "height"))


def sample_shape(rng: np.random.Generator, kind: str,
                 size: tuple[float, float] | None = None) -> ObjectShape:  # fmt: skip
    """A shape of ``kind`` (or a random kind for ``"random"``) with its size drawn uniformly
    from :data:`SIZE_RANGES`, or ``size`` (width, height) [m] when given (checked)."""
    check_kind(kind)
    if kind == "random":
        kind = KINDS[int(rng.integers(len(KINDS)))]
    if size is not None:
        return make_shape(kind, size)
    (wlo, whi), (hlo, hhi) = SIZE_RANGES[kind]
    return make_shape(kind, (float(rng.uniform(wlo, whi)), float(rng.uniform(hlo, hhi))))


def add_object(spec: mujoco.MjSpec, shape: ObjectShape, pos, yaw: float, alpha: float,
               group: int) -> mujoco.MjsBody:  # fmt: skip
    """Add ``shape`` as the free body ``object`` to the world of ``spec``, its bounding-box
    centre at ``pos`` (3,) [m], rotated by ``yaw`` [rad] about world z."""
    body = spec.worldbody.add_body(
        name="object", pos=list(pos), quat=[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    )
    body.add_freejoint(name="object_joint")
    half = shape.height_z / 2
    body.add_site(name="object_bottom", pos=[0.0, 0.0, -half], size=[0.005] * 3, group=4)
    common = {
        "density": DENSITY[shape.kind],
        "rgba": [*OBJECT_RGBA, alpha],
        "group": group,
        "condim": 4,
        "friction": [0.8, 0.01, 0.001],
    }
    if shape.kind == "cube":
        a = shape.width / 2
        body.add_geom(name="object", type=mujoco.mjtGeom.mjGEOM_BOX, size=[a, a, a], **common)
    elif shape.kind == "cylinder":
        body.add_geom(name="object", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                      size=[shape.width / 2, half, 0.0], **common)  # fmt: skip
    elif shape.kind == "prism":
        mesh = spec.add_mesh(name="object_prism")
        mesh.uservert = shape.hull_points().ravel().tolist()
        body.add_geom(name="object", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="object_prism",
                      **common)  # fmt: skip
    else:
        _add_glass(body, shape, common)
    return body


def _add_glass(body: mujoco.MjsBody, shape: ObjectShape, common: dict) -> None:
    r, half = shape.width / 2, shape.height / 2
    body.add_geom(name="object", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  pos=[0.0, 0.0, -half + GLASS_BASE / 2], size=[r, GLASS_BASE / 2, 0.0],
                  **common)  # fmt: skip
    wall_half = (shape.height - GLASS_BASE) / 2
    z = -half + GLASS_BASE + wall_half
    # Boxes whose outer faces touch the outer circle (a regular polygon round it); their inner
    # corners overlap, so the ring has no gaps.
    n = GLASS_SEGMENTS
    chord_half = r * math.tan(math.pi / n)
    rc = r - GLASS_WALL / 2
    for k in range(n):
        a = 2 * math.pi * k / n
        body.add_geom(name=f"object_wall_{k:02d}", type=mujoco.mjtGeom.mjGEOM_BOX,
                      pos=[rc * math.cos(a), rc * math.sin(a), z],
                      quat=[math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)],
                      size=[GLASS_WALL / 2, chord_half, wall_half], **common)  # fmt: skip
