"""``evgrasp ursim``: a loopback UR e-Series controller that the unmodified ur_rtde client drives.

Ports (fixed by the client): RTDE 30004, dashboard 29999, script 30003 (30001 / 30002 accept
and drain), Robotiq URCap socket 63352. It binds only to loopback addresses; run parallel
instances on 127.0.0.2, 127.0.0.3, ...

Instead of executing the uploaded URScript it emulates the script's register handshake:
the command id arrives in ``input_int_register_0`` and arguments in
``input_double_register_0..``; ``output_int_register_0`` answers 1 (ready), 0 (busy) and 2
(done). Real-time commands (servoJ, speedJ, watchdog) keep it at 1.

Emulator-only dashboard strings (for tests and rehearsals; lines sent to port 29999, e.g.
with ``evgrasp ursim --host H --send "evgrasp status"``), one line each:
``evgrasp status`` (one JSON line: command counts, RTDE sessions, script uploads, dashboard
stops, cube lift, stop latency), ``evgrasp fault protective_stop``, ``evgrasp fault stall
SECONDS`` (RTDE streams pause; 0 < SECONDS <= 60), ``evgrasp fault drop`` (close every client
connection). A bad argument is answered with one ``error: ...`` line.
``EVGRASP_URSIM_DEBUG=1`` logs every RTDE setup package and non-servo command to stderr.
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import math
import os
import socket
import struct
import threading
import time
from collections import Counter

import numpy as np

from evgrasp.controllers.errors import ControllerError
from evgrasp.envs.ursim import rtde_protocol as rp
from evgrasp.envs.ursim.plant import UrPlant

PORTS = {
    "rtde": 30004,
    "dashboard": 29999,
    "script": 30003,
    "primary": 30001,
    "secondary": 30002,
    "gripper": 63352,
}
CONTROLLER_VERSION = (5, 15, 0, 0)
"""Reported controller version: 5.0-5.3 make ur_rtde 1.6.5 skip the output registers."""
POLYSCOPE = "URSoftware 5.15.0.0 (Jan 01 2025)"
SERIAL = "20255500001"

NAMES = {
    0: "clear",
    1: "moveJ",
    3: "moveL",
    9: "speedJ",
    11: "servoJ",
    15: "speedStop",
    16: "servoStop",
    31: "protectiveStop",
    33: "stopL",
    34: "stopJ",
    35: "watchdog",
    43: "forwardKinematics",
    44: "forwardKinematics",
    46: "inverseKinematics",
    255: "stopScript",
}
MOTION = {1, 2, 3, 4, 9, 10, 11, 12, 24, 45}
"""Command ids that move the arm."""
STOPS = {15, 16, 33, 34, 255}
REALTIME = {9, 10, 11, 12, 24}
WATCHDOG_SLACK_S = 1.0
"""Extra time the emulator allows past 1 / watchdog frequency before it stops the script."""


def check_loopback(host: str) -> str:
    """Return ``host`` if it is a loopback IP address; raise ControllerError otherwise."""
    try:
        ok = ipaddress.ip_address(host).is_loopback
    except ValueError:
        ok = False
    if not ok:
        raise ControllerError(
            f"ursim binds only to loopback addresses (127.x.x.x or ::1), got {host!r}"
        )
    return host


class UrSimServer:
    """The emulator: one plant, one listener thread per port, one thread per connection.

    Args:
        host: Loopback address to bind.
        seed: Scene seed of the plant (see :class:`UrPlant`).
        log: Optional callable taking one line of text per event.
    """

    def __init__(self, host: str = "127.0.0.2", seed: int | None = 0, log=None) -> None:
        self.host = check_loopback(host)
        self.plant = UrPlant(seed)
        self.log = log or (lambda line: None)
        # Counters only: servoJ arrives at 500 Hz, a record per command would grow without end.
        self.accepted: Counter[str] = Counter()
        self.motion_commands = 0
        self.rejected = 0
        self.regs_out = {f"output_int_register_{i}": 0 for i in range(48)}
        self.regs_out.update({f"output_double_register_{i}": 0.0 for i in range(48)})
        self.program_running = False
        self.busy: int | None = None
        self.stall_until = 0.0
        self.fault_time: float | None = None
        self.stop_latency_ms: float | None = None
        self.after_stop, self.after_stop_names = 0, []
        self.rtde_sessions = 0
        self.script_uploads = 0
        self.dashboard_stops = 0
        self.gripper_moves = 0
        self.watchdog_hz = 0.0
        self.last_kick = 0.0
        self._listeners: list[socket.socket] = []
        self._conns: set[socket.socket] = set()
        self._threads: list[threading.Thread] = []
        self._lock = threading.Lock()
        self._running = False
        self.debug = bool(os.environ.get("EVGRASP_URSIM_DEBUG"))

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        self.plant.start()
        self._running = True
        for name, port in PORTS.items():
            srv = socket.socket(socket.AF_INET6 if ":" in self.host else socket.AF_INET)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                srv.bind((self.host, port))
            except OSError as exc:
                self.close()
                raise ControllerError(f"cannot bind {self.host}:{port} ({name}): {exc}") from exc
            srv.listen(8)
            srv.settimeout(0.2)
            self._listeners.append(srv)
            self._spawn(self._accept, srv, name)
        self._spawn(self._monitor)
        self.log(f"ursim listening on {self.host} (RTDE 30004, dashboard 29999, script 30003)")

    def close(self) -> None:
        self._running = False
        for s in self._listeners:
            s.close()
        self.drop_connections()
        for t in self._threads:
            t.join(timeout=2.0)
        self.plant.close()

    def drop_connections(self) -> None:
        with self._lock:
            conns = list(self._conns)
        for c in conns:
            with contextlib.suppress(OSError):
                c.shutdown(socket.SHUT_RDWR)
            c.close()

    def _spawn(self, fn, *args) -> None:
        t = threading.Thread(target=fn, args=args, daemon=True)
        t.start()
        self._threads = [x for x in self._threads if x.is_alive()] + [t]

    def _accept(self, srv: socket.socket, name: str) -> None:
        handler = {
            "rtde": self._rtde,
            "dashboard": self._dashboard,
            "script": self._script,
            "gripper": self._gripper,
        }.get(name, self._drain)
        while self._running:
            try:
                conn, _ = srv.accept()
            except (TimeoutError, OSError):
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._conns.add(conn)
            self._spawn(self._serve, handler, conn)

    def _serve(self, handler, conn: socket.socket) -> None:
        try:
            handler(conn)
        except (ConnectionError, OSError, struct.error, ControllerError):
            pass
        finally:
            with self._lock:
                self._conns.discard(conn)
            conn.close()

    def connection_count(self) -> int:
        with self._lock:
            return len(self._conns)

    # ------------------------------------------------------------------ status
    def status(self) -> dict:
        return {
            "motion_commands": self.motion_commands,
            "commands": dict(self.accepted),
            "rejected": self.rejected,
            "cube_lift_m": self.plant.cube_lift(),
            "q": self.plant.state["actual_q"],
            "protective_stop": self.plant.protective_stop,
            "stop_latency_ms": self.stop_latency_ms,
            "commands_after_stop": self.after_stop,
            "commands_after_stop_names": self.after_stop_names[:20],
            "program_running": self.program_running,
            "connections": self.connection_count(),
            "rtde_sessions": self.rtde_sessions,
            "script_uploads": self.script_uploads,
            "dashboard_stops": self.dashboard_stops,
            "gripper_moves": self.gripper_moves,
        }

    def protective_stop(self) -> None:
        self.plant.protective_stop = True
        self.fault_time = time.monotonic()
        self.stop_latency_ms, self.after_stop, self.after_stop_names = None, 0, []
        self.log("fault: protective stop")

    # ------------------------------------------------------------------ RTDE
    def _robot_values(self) -> dict:
        s = dict(self.plant.state)
        stopped = self.plant.protective_stop
        s.update(self.regs_out)
        s.update(
            robot_mode=7,
            safety_mode=3 if stopped else 1,
            safety_status=3 if stopped else 1,
            # Bits: 0 normal mode, 2 protective stop.
            safety_status_bits=(1 << 2) if stopped else 1,
            # Bits: 0 power on, 1 program running.
            robot_status_bits=1 | (2 if self.program_running else 0),
            runtime_state=2 if self.program_running else 1,
            speed_scaling=1.0,
            target_speed_fraction=1.0,
            joint_mode=[253] * 6,
            actual_main_voltage=48.0,
            actual_robot_voltage=48.0,
        )
        return s

    def _rtde(self, conn: socket.socket) -> None:
        self.rtde_sessions += 1
        self.log(f"rtde: client connected (session {self.rtde_sessions})")
        inputs: dict[int, rp.Recipe] = {}
        stream = {"recipe": None, "freq": 500.0, "on": False}
        send_lock = threading.Lock()

        def send(kind: int, payload: bytes = b"") -> None:
            with send_lock:
                conn.sendall(rp.pack(kind, payload))

        try:
            self._rtde_loop(conn, inputs, stream, send)
        finally:
            stream["on"] = False

    def _rtde_loop(self, conn, inputs: dict, stream: dict, send) -> None:
        while self._running:
            kind, payload = rp.read_package(conn)
            if self.debug and kind != rp.DATA_PACKAGE:
                self.log(f"rtde <- {chr(kind)} {payload!r}")
            if kind == rp.REQUEST_PROTOCOL_VERSION:
                send(kind, b"\x01")
            elif kind == rp.GET_URCONTROL_VERSION:
                send(kind, struct.pack(">IIII", *CONTROLLER_VERSION))
            elif kind == rp.SETUP_OUTPUTS:
                freq = struct.unpack(">d", payload[:8])[0]
                names = [n for n in payload[8:].decode().split(",") if n]
                recipe = rp.Recipe(1, names)
                stream.update(recipe=recipe, freq=min(max(freq, 1.0), 500.0))
                send(kind, bytes([recipe.id]) + ",".join(recipe.types).encode())
            elif kind == rp.SETUP_INPUTS:
                names = [n for n in payload.decode().split(",") if n]
                recipe = rp.Recipe(len(inputs) + 1, names)
                inputs[recipe.id] = recipe
                send(kind, bytes([recipe.id]) + ",".join(recipe.types).encode())
            elif kind == rp.START:
                send(kind, b"\x01")
                if not stream["on"] and stream["recipe"] is not None:
                    stream["on"] = True
                    self._spawn(self._stream, conn, stream, send)
            elif kind == rp.PAUSE:
                stream["on"] = False
                send(kind, b"\x01")
            elif kind == rp.DATA_PACKAGE:
                recipe = inputs.get(payload[0])
                if recipe is not None and recipe.valid:
                    self._on_input(recipe.decode(payload[1:]))

    def _stream(self, conn: socket.socket, stream: dict, send) -> None:
        try:
            self._stream_loop(stream, send)
        except OSError:  # the session ended (client left or the connection was dropped)
            stream["on"] = False

    def _stream_loop(self, stream: dict, send) -> None:
        # Keep streaming at the recipe rate whatever the plant does: the client drops a
        # connection whose data pauses for more than 2.5 s.
        period = 1.0 / stream["freq"]
        next_t = time.perf_counter()
        while self._running and stream["on"]:
            if time.monotonic() >= self.stall_until:
                send(rp.DATA_PACKAGE, stream["recipe"].encode(self._robot_values()))
            next_t += period
            delay = next_t - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.1:
                next_t = time.perf_counter()

    def _on_input(self, values: dict) -> None:
        # Like rtde_set_watchdog on the input registers: any input update is a kick.
        self.last_kick = time.monotonic()
        if "input_int_register_0" not in values:
            return
        cmd = int(values["input_int_register_0"])
        if self.debug and cmd != 11:
            self.log(f"rtde <- command {cmd} {values}")
        args = [float(values.get(f"input_double_register_{i}", 0.0)) for i in range(18)]
        reg0 = "output_int_register_0"
        if cmd == 0:
            if self.program_running and self.busy is None:
                self.regs_out[reg0] = 1
            return
        if not self.program_running:
            return
        if cmd in REALTIME:
            self._record(cmd, self._realtime(cmd, args))
            return
        if self.busy is not None or self.regs_out[reg0] != 1:
            return  # the client repeats a command until it sees "done"; run it once
        accepted = not (self.plant.protective_stop and cmd in MOTION)
        self._record(cmd, accepted)
        self.regs_out[reg0] = 0
        if not accepted:
            self.regs_out[reg0] = 2
            return
        self.busy = cmd
        p = self.plant
        asynchronous = int(values.get("input_int_register_1", 0)) == 1
        if cmd == 1:
            p.move_joints(np.array(args[:6]), args[6], args[7])
            if asynchronous:  # done with the command at once; the motion goes on
                self.busy = None
        elif cmd == 3:
            if not p.move_linear(args[:6], args[6], args[7]):
                self.log("moveL: IK failed; command rejected")
                self.busy = None
        elif cmd in (15, 16, 33, 34):
            p.stop(args[0] if args[0] > 0 else 2.0)
        elif cmd == 255:
            p.stop()
            self.program_running = False
            self.busy = None
            return
        elif cmd == 35:  # setWatchdog(min_frequency); kicks are any later input update
            self.watchdog_hz, self.last_kick = args[0], time.monotonic()
            self.busy = None
        elif cmd in (43, 44):
            q = args[:6] if cmd == 44 else p.state["actual_q"]
            for i, v in enumerate(p.forward_kinematics(q)):
                self.regs_out[f"output_double_register_{i}"] = v
            self.busy = None
        else:
            self.busy = None  # other commands: acknowledged, no effect here
        if self.busy is None:
            self.regs_out[reg0] = 2

    def _realtime(self, cmd: int, args: list[float]) -> bool:
        p = self.plant
        if p.protective_stop:
            return False
        if cmd == 11:
            p.servo(np.array(args[:6]))
        elif cmd == 9:
            p.speed_joints(np.array(args[:6]), args[6])
        else:
            return False
        return True

    def _record(self, cmd: int, accepted: bool) -> None:
        now = time.monotonic()
        if accepted:
            self.accepted[NAMES.get(cmd, f"cmd{cmd}")] += 1
            self.motion_commands += cmd in MOTION
        else:
            self.rejected += 1
        if self.stop_latency_ms is not None and cmd not in STOPS:
            self.after_stop += 1
            self.after_stop_names.append(
                f"{NAMES.get(cmd, cmd)}{'' if accepted else ' (rejected)'}"
            )
        if cmd in STOPS:
            self._stop_requested(str(NAMES.get(cmd)), now)

    def _stop_requested(self, name: str, now: float) -> None:
        """Latency of the first stop request (RTDE or dashboard) after an injected fault."""
        if self.fault_time is not None and self.stop_latency_ms is None:
            self.stop_latency_ms = (now - self.fault_time) * 1e3
            self.log(f"stop request {name} {self.stop_latency_ms:.1f} ms after fault")

    def _monitor(self) -> None:
        """Completes blocking commands and enforces the watchdog."""
        while self._running:
            time.sleep(0.002)
            p = self.plant
            if self.busy is not None:
                done = (self.busy in (1, 3) and not p.moving()) or (
                    self.busy in (15, 16, 33, 34) and p.mode == "hold"
                )
                if done or p.protective_stop:
                    self.busy = None
                    self.regs_out["output_int_register_0"] = 2
            # 1 s of slack over the client's period: this Python emulator's own threads can
            # lag that much on a loaded machine, and a false expiry stops a healthy client.
            if (
                self.watchdog_hz > 0
                and self.program_running
                and time.monotonic() - self.last_kick > 1.0 / self.watchdog_hz + WATCHDOG_SLACK_S
            ):
                self.log("watchdog expired: stopping the program")
                p.stop()
                self.program_running = False
                self.watchdog_hz = 0.0

    # ------------------------------------------------------------------ script port
    def _script(self, conn: socket.socket) -> None:
        buf = b""
        conn.settimeout(0.05)
        while self._running:
            try:
                chunk = conn.recv(65536)
            except TimeoutError:
                if buf:
                    self._run_script(buf)
                    buf = b""
                continue
            if not chunk:
                if buf:
                    self._run_script(buf)
                return
            buf += chunk

    def _run_script(self, text: bytes) -> None:
        self.script_uploads += 1
        self.log(f"script received ({len(text)} bytes, upload {self.script_uploads}); running")
        self.plant.stop()
        self.busy = None
        self.regs_out["output_int_register_0"] = 1
        self.program_running = True

    def _drain(self, conn: socket.socket) -> None:
        while self._running and conn.recv(4096):
            pass

    # ------------------------------------------------------------------ dashboard
    def _dashboard(self, conn: socket.socket) -> None:
        f = conn.makefile("rwb", buffering=0)
        f.write(b"Connected: Universal Robots Dashboard Server\n")
        while self._running:
            line = f.readline()
            if not line:
                return
            text = line.decode(errors="replace").strip()
            try:
                reply = self._dashboard_reply(text)
            except Exception as exc:  # a bad line never kills the handler
                reply = f"error: {type(exc).__name__}: {exc}"
            f.write(reply.encode() + b"\n")

    def _dashboard_reply(self, cmd: str) -> str:
        low = cmd.lower()
        if low == "polyscopeversion":
            return POLYSCOPE
        if low == "get serial number":
            return SERIAL
        if low == "is in remote control":
            return "true"
        if low == "robotmode":
            return "Robotmode: RUNNING"
        if low == "safetystatus" or low == "safetymode":
            return "Safetystatus: " + (
                "PROTECTIVE_STOP" if self.plant.protective_stop else "NORMAL"
            )
        if low == "unlock protective stop":
            self.plant.protective_stop = False
            return "Protective stop releasing"
        if low == "stop":
            self._stop_requested("dashboard stop", time.monotonic())
            self.plant.stop()
            self.program_running = False
            self.dashboard_stops += 1
            self.log("dashboard: stop (program stopped)")
            return "Stopped"
        if low in ("power on", "brake release", "close safety popup", "play"):
            return {
                "power on": "Powering on",
                "brake release": "Brake releasing",
                "close safety popup": "closing safety popup",
                "play": "Starting program",
            }[low]
        if low == "quit":
            return "Disconnected"
        if low == "evgrasp status":
            return json.dumps(self.status())
        if low == "evgrasp fault protective_stop":
            self.protective_stop()
            return "ok"
        if low.startswith("evgrasp fault stall"):
            words = low.split()
            try:
                seconds = float(words[3]) if len(words) == 4 else math.nan
            except ValueError:
                seconds = math.nan
            if not 0 < seconds <= 60:  # also refuses nan and inf
                return "error: usage: evgrasp fault stall SECONDS (0 < SECONDS <= 60)"
            self.stall_until = time.monotonic() + seconds
            self.log(f"fault: RTDE streams stall for {seconds:g} s")
            return "ok"
        if low == "evgrasp fault drop":
            self.log("fault: dropping every connection")
            threading.Timer(0.05, self.drop_connections).start()
            return "ok"
        if low.startswith("evgrasp"):
            return (
                "error: evgrasp dashboard strings: evgrasp status | evgrasp fault "
                "protective_stop | evgrasp fault stall SECONDS | evgrasp fault drop"
            )
        return f"could not understand: '{cmd}'"

    # ------------------------------------------------------------------ gripper
    def _gripper(self, conn: socket.socket) -> None:
        f = conn.makefile("rwb", buffering=0)
        while self._running:
            line = f.readline()
            if not line:
                return
            words = line.decode(errors="replace").split()
            pairs = list(zip(words[1::2], words[2::2], strict=False))
            valid = all(v.isdigit() and int(v) <= 255 for _, v in pairs)
            if len(words) >= 3 and words[0] == "SET" and len(words) % 2 == 1 and valid:
                for var, value in pairs:
                    self.plant.gripper_set(var, int(value))
                self.gripper_moves += any(var == "POS" for var, _ in pairs)
                f.write(b"ack\n")
            elif len(words) == 2 and words[0] == "GET":
                f.write(f"{words[1]} {self.plant.gripper_get(words[1])}\n".encode())
            else:
                f.write(b"?\n")
