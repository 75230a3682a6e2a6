"""Robotiq 2F gripper over the URCap's text socket (port 63352 on the robot).

``SET VAR value [VAR value ...]`` is answered ``ack``; ``GET VAR`` is answered ``VAR value``.
Variables: ACT (activate), GTO (go to), ATR / ADR (automatic release), FOR (force), SPE (speed),
POS (position 0..255, 0 = open), STA (status, 3 = activated), PRE (position request echo),
OBJ (0 moving, 1 stopped on an object while opening, 2 while closing, 3 at the request),
FLT (fault). Every call has a timeout.
"""

from __future__ import annotations

import socket
import time

from evgrasp.controllers.errors import ControllerError, RobotFault

VARIABLES = ("ACT", "GTO", "ATR", "ADR", "FOR", "SPE", "POS", "STA", "PRE", "OBJ", "FLT")


class RobotiqSocketGripper:
    """Args: host, port (63352), timeout per call in [s], timeout of a whole motion in [s]."""

    def __init__(
        self, host: str, port: int = 63352, timeout_s: float = 2.0, motion_timeout_s: float = 5.0
    ) -> None:
        self.host, self.port = host, port
        self.timeout_s, self.motion_timeout_s = timeout_s, motion_timeout_s
        try:
            self._sock = socket.create_connection((host, port), timeout=timeout_s)
        except OSError as exc:
            raise ControllerError(f"cannot reach the gripper at {host}:{port}: {exc}") from exc
        self._file = self._sock.makefile("rwb", buffering=0)

    def _call(self, line: str) -> str:
        try:
            self._file.write(line.encode() + b"\n")
            reply = self._file.readline().decode().strip()
        except OSError as exc:
            raise RobotFault(f"gripper socket failed on {line!r}: {exc}") from exc
        if not reply:
            raise RobotFault(f"gripper closed the connection on {line!r}")
        return reply

    def set(self, **values: int) -> None:
        """``SET`` one or more variables (0..255)."""
        for name, v in values.items():
            if name not in VARIABLES or not 0 <= int(v) <= 255:
                raise ControllerError(f"gripper variable {name}={v} is not valid")
        line = "SET " + " ".join(f"{k} {int(v)}" for k, v in values.items())
        if self._call(line) != "ack":
            raise ControllerError(f"gripper did not acknowledge {line!r}")

    def get(self, name: str) -> int:
        if name not in VARIABLES:
            raise ControllerError(f"unknown gripper variable {name!r}")
        reply = self._call(f"GET {name}").split()
        if len(reply) != 2 or reply[0] != name:
            raise ControllerError(f"unexpected gripper reply {' '.join(reply)!r} to GET {name}")
        return int(reply[1])

    def activate(self) -> None:
        """Activate (if needed) and wait for STA = 3."""
        if self.get("STA") == 3:
            return
        self.set(ACT=1, GTO=1)
        t_end = time.monotonic() + self.motion_timeout_s
        while self.get("STA") != 3:
            if time.monotonic() > t_end:
                raise ControllerError("gripper did not finish activating")
            time.sleep(0.05)

    def move(self, position: int, speed: int = 255, force: int = 150) -> int:
        """Move to ``position`` and wait until it stops; returns OBJ."""
        self.set(POS=position, SPE=speed, FOR=force, GTO=1)
        t_end = time.monotonic() + self.motion_timeout_s
        time.sleep(0.05)  # let the request register before polling
        while True:
            obj = self.get("OBJ")
            if obj != 0:
                return obj
            if time.monotonic() > t_end:
                raise ControllerError(f"gripper did not stop moving to {position}")
            time.sleep(0.02)

    def holding(self) -> bool:
        return self.get("OBJ") in (1, 2)

    def close(self) -> None:
        try:
            self._file.close()
            self._sock.close()
        except OSError:
            pass
