"""Live iniVation event cameras (DVXplorer, DAVIS) through dv-processing: the
:class:`~evgrasp.controllers.interfaces.EventSource` of ``[camera.event] source = "inivation"``.

:func:`inivation_source` opens the first camera dv-processing discovers (or the one with
``serial``); :class:`DvEventSource` accumulates ON/OFF counts from anything with
dv-processing's event-batch interface (``getNextEventBatch()`` returning a ``dv.EventStore``
or None, ``isRunning()``, ``getEventResolution()``): a live ``dv.io.camera`` capture, or a
``dv.io.MonoCameraRecording`` of one (how the tests drive it). Events convert as evgrasp's
AEDAT 4 reader converts DV's (:mod:`evgrasp.perception.events.aedat4`): timestamps int64 in
[us] as the camera stamps them (Unix time), polarity True = ON (p = 1).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from evgrasp.controllers.errors import ControllerError

SOURCE = '[camera.event] source = "inivation"'
"""How messages name this source (the config key and value)."""


def store_events(store) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Columns ``(t, x, y, p)`` of a ``dv.EventStore``: t int64 in [us], x, y int64 in [px],
    p uint8 1 ON / 0 OFF. Shapes (N,)."""
    a = store.numpy()
    return (
        a["timestamp"].astype(np.int64),
        a["x"].astype(np.int64),
        a["y"].astype(np.int64),
        (a["polarity"] != 0).astype(np.uint8),
    )


class DvEventSource:
    """ON/OFF counts over a window, read from a dv-processing event reader while the arm holds
    still.

    Args:
        robot: Held still for the window (``robot.hold``; keeps its watchdog kicked).
        reader: A dv-processing camera capture or recording (the event-batch interface).
        shape: The image size the perception needs, (H, W) in [px].
        clock: The camera's clock in [us] (``dv.now`` for live cameras, whose timestamps are
            host Unix time): the window starts when :meth:`accumulate` is called and older,
            buffered events (the arm still moving) are dropped. None (recordings): the window
            starts at the next event.
        name: The camera, for messages.
    """

    def __init__(
        self,
        robot,
        reader,
        shape: tuple[int, int] = (480, 640),
        clock: Callable[[], int] | None = None,
        name: str = "the iniVation camera",
    ) -> None:
        self.robot, self.reader, self.shape = robot, reader, shape
        self.clock, self.name = clock, name
        w, h = (int(v) for v in reader.getEventResolution())
        if (h, w) != tuple(shape):
            raise ControllerError(
                f"{SOURCE}: {name} is {w}x{h}; the grasp's perception needs {shape[1]}x{shape[0]}"
            )

    def accumulate(self, window_s: float) -> np.ndarray:
        """ON/OFF counts (channel 0 ON, 1 OFF) over the next ``window_s`` [s]. (2, H, W) int32."""
        if not np.isfinite(window_s) or window_s <= 0:
            raise ControllerError(f"{SOURCE}: the window must be positive, got {window_s} s")
        h, w = self.shape
        flat = np.zeros(2 * h * w, np.int64)
        state: dict = {"done": False, "error": None}
        stop = threading.Event()
        window_us = round(window_s * 1e6)

        def read() -> None:
            try:
                self._read(window_us, flat, state, stop)
            except Exception as exc:  # a driver failure, reported on the calling thread
                state["error"] = f"{self.name} failed: {exc}".splitlines()[0]

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        self.robot.hold(window_s)
        reader.join(timeout=window_s + 5.0)
        stop.set()
        if state["error"]:
            raise ControllerError(f"{SOURCE}: {state['error']}")
        if not state["done"]:
            raise ControllerError(f"{SOURCE}: {self.name} did not deliver the window in time")
        return flat.reshape(2, h, w).astype(np.int32)

    def _read(self, window_us: int, flat: np.ndarray, state: dict, stop: threading.Event) -> None:
        """Add the window's events to ``flat`` (2 * H * W); ``state["done"]`` once an event (or,
        live, the clock) passes the window's end."""
        h, w = self.shape
        start = self.clock() if self.clock is not None else None
        end = start + window_us if start is not None else None
        while not stop.is_set():
            if end is not None and self.clock is not None and self.clock() >= end + 50_000:
                state["done"] = True  # live: the window is over even if the scene is quiet
                return
            batch = self.reader.getNextEventBatch()
            if batch is None or batch.size() == 0:
                if not self.reader.isRunning():
                    state["error"] = f"{self.name} stopped before the window ended"
                    return
                time.sleep(0.001)
                continue
            t, x, y, p = store_events(batch)
            if start is not None:
                keep = t >= start  # drop what was buffered before the window
                t, x, y, p = t[keep], x[keep], y[keep], p[keep]
                if len(t) == 0:
                    continue
            if end is None:
                end = int(t[0]) + window_us
            inside = (t < end) & (x < w) & (y < h)
            idx = (1 - p[inside].astype(np.int64)) * (h * w) + y[inside] * w + x[inside]
            flat += np.bincount(idx, minlength=flat.size)
            if t[-1] >= end:
                state["done"] = True
                return


def _serials(dv) -> list[str]:
    try:
        return [str(d.serialNumber) for d in dv.io.camera.discover()]
    except Exception:  # discovery itself failing: report as none found
        return []


def inivation_source(robot, serial: str = "", shape: tuple[int, int] = (480, 640)) -> DvEventSource:
    """The first iniVation camera dv-processing finds, or the one with ``serial``. Raises
    :class:`ControllerError` (one line naming the source) when dv-processing is missing or no
    such camera is attached."""
    try:
        import dv_processing as dv
    except ImportError as exc:
        raise ControllerError(
            f"{SOURCE} needs dv-processing (pip install dv-processing), which is not installed"
        ) from exc
    try:
        camera = dv.io.camera.open(serial) if serial else dv.io.camera.open()
    except (RuntimeError, IndexError) as exc:  # IndexError: none attached (first of none)
        found = _serials(dv)
        seen = f"found: {', '.join(found)}" if found else "dv-processing finds none attached"
        wanted = f'camera with serial "{serial}"' if serial else "camera"
        raise ControllerError(
            f"{SOURCE}: no iniVation {wanted} ({seen}); connect one, or record to a file and "
            'use source = "file"'
        ) from exc
    if not camera.isEventStreamAvailable():
        raise ControllerError(f"{SOURCE}: camera {camera.getCameraName()} has no event stream")
    return DvEventSource(
        robot, camera, shape, clock=dv.now, name=f"camera {camera.getCameraName()}"
    )
