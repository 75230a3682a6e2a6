"""Event and depth sources for the real-arm path (the policy sees only the interfaces).

- :class:`TwinEventSource` / :class:`TwinDepthSource`: the emulated cameras rendered from a
  local copy of the scene whose arm follows the robot's measured joints (for ``evgrasp
  ursim`` rehearsals and dry runs: same scene seed as the emulator).
- :class:`FileEventSource`: replays a recording of the static scene (the I/O formats).
- :func:`prophesee_source`: a live Prophesee camera, when its SDK is importable; a clear
  :class:`ControllerError` otherwise. (iniVation event and RealSense depth cameras:
  :mod:`evgrasp.controllers.inivation`, :mod:`evgrasp.controllers.realsense`.)
"""

from __future__ import annotations

import mujoco
import numpy as np

from evgrasp.controllers.errors import ControllerError
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.scene import (
    arm_qpos_indices,
    cube_lift,
)
from evgrasp.envs.sim_robot import static_view
from evgrasp.envs.world import SimScene


class SceneTwin:
    """The scene of seed ``seed`` (as ``evgrasp ursim --seed`` builds it), arm set from ``q``."""

    def __init__(self, seed: int) -> None:
        scene = SimScene.random(seed)
        self.options, self.model, self.data = scene.options, scene.model, scene.data
        self.renderer = SceneRenderer(self.model)
        self._qa = arm_qpos_indices(self.model)

    def pose(self, q: np.ndarray) -> mujoco.MjData:
        self.data.qpos[self._qa] = q
        mujoco.mj_forward(self.model, self.data)
        return self.data

    def cube_lift(self) -> float:
        """Cube bottom above the sponge top in [m] (this model's own physics state)."""
        return cube_lift(self.model, self.data)

    def close(self) -> None:
        self.renderer.close()


class TwinEventSource:
    """Emulated event camera on the twin; holds the robot still for the window."""

    def __init__(self, robot, twin: SceneTwin, seed: int = 0) -> None:
        from evgrasp.perception.events import EventEmulator

        self.robot, self.twin = robot, twin
        self.em = EventEmulator(seed=seed)

    def accumulate(self, window_s: float) -> np.ndarray:
        data = self.twin.pose(self.robot.joint_positions())
        counts = static_view(self.em, self.twin.renderer, data, window_s)
        self.robot.hold(window_s)
        return counts


class TwinDepthSource:
    def __init__(self, robot, twin: SceneTwin, seed: int = 0) -> None:
        self.robot, self.twin = robot, twin
        self.rng = np.random.default_rng(seed)

    def depth(self) -> np.ndarray:
        data = self.twin.pose(self.robot.joint_positions())
        return self.twin.renderer.depth(data, self.rng)


class FileEventSource:
    """ON/OFF counts from the first ``window_s`` of a recording of the static scene."""

    def __init__(self, robot, path: str, shape: tuple[int, int] = (480, 640)) -> None:
        from evgrasp.perception.events.io import read_events

        self.robot, self.path, self.shape = robot, path, shape
        try:
            self.events, _ = read_events(path)
        except (OSError, ValueError) as exc:
            raise ControllerError(f"cannot read event recording {path}: {exc}") from exc
        if len(self.events) == 0:
            raise ControllerError(f"event recording {path} has no events")

    def accumulate(self, window_s: float) -> np.ndarray:
        ev = self.events
        t = ev["t"] - ev["t"][0]
        if t[-1] < window_s * 1e6 * 0.99:
            raise ControllerError(
                f"{self.path} lasts {t[-1] / 1e6:.2f} s, shorter than the {window_s} s window"
            )
        sel = ev[t < window_s * 1e6]
        h, w = self.shape
        if sel["x"].max() >= w or sel["y"].max() >= h:
            raise ControllerError(f"{self.path} does not match the camera's {w}x{h} resolution")
        counts = np.zeros((2, h, w), np.int32)
        np.add.at(counts, (1 - sel["p"].astype(np.int64), sel["y"], sel["x"]), 1)
        self.robot.hold(window_s)
        return counts


def prophesee_source(robot, shape: tuple[int, int] = (480, 640)):
    """A live Prophesee camera through the Metavision SDK (``metavision_core``)."""
    try:
        from metavision_core.event_io import EventsIterator
    except ImportError as exc:
        raise ControllerError(
            '[camera.event] source = "prophesee" needs the Metavision SDK (metavision_core), '
            'which is not installed; record to a file and use source = "file" instead'
        ) from exc
    return PropheseeEventSource(robot, EventsIterator, shape)


class PropheseeEventSource:
    """Counts from the first live camera over the window (read while the arm holds still)."""

    def __init__(self, robot, iterator_cls, shape: tuple[int, int]) -> None:
        self.robot, self.iterator_cls, self.shape = robot, iterator_cls, shape

    def accumulate(self, window_s: float) -> np.ndarray:
        import threading

        h, w = self.shape
        counts = np.zeros((2, h, w), np.int32)
        us = int(window_s * 1e6)

        def read() -> None:
            it = self.iterator_cls(input_path="", mode="delta_t", delta_t=us, max_duration=us)
            for ev in it:
                ok = (ev["x"] < w) & (ev["y"] < h)
                ev = ev[ok]
                np.add.at(counts, (1 - ev["p"].astype(np.int64), ev["y"], ev["x"]), 1)

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        self.robot.hold(window_s)  # keeps the watchdog kicked meanwhile
        reader.join(timeout=window_s + 5.0)
        if reader.is_alive():
            raise ControllerError("the Prophesee camera did not deliver the window in time")
        return counts
