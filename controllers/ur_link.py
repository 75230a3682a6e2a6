"""The robot link: ur_rtde's client in a process of its own, so that its faults stay there.

Why a process: ur_rtde 1.6.5 can crash its host process when the link drops (SIGSEGV /
SIGABRT from its receive thread racing a command that triggers ``reconnect()``), and its
``sendCommand`` reconnects and re-uploads the control script by itself (see
:mod:`evgrasp.controllers.connection_lock`). The link process connects, then forbids itself
any new connection, and serves one request at a time from the parent over a pipe; it is the
only user of the vendor objects (one thread), and it kicks the controller's watchdog while the
parent is alive and calling. The parent (:class:`UrLink`) waits for every answer with a
timeout; when the link process dies, hangs or reports a lost link, the parent latches the
fault, kills it and asks the controller to stop over the dashboard (port 29999, ``stop``).

Health, checked before every command the link sends: both RTDE connections up, fresh data
(the RTDE timestamp advances within ``stall_timeout_s``), no protective / emergency stop or
safety fault, also every 10 ms between requests. A fault is latched: the link tells the
parent, then sends one stop request (servoStop, stopJ, stopScript) unless the link is lost,
followed by ``stop`` over the dashboard when ur_rtde cannot confirm it (while the robot is
protective-stopped it may not send it at all), and answers every later request with the same
fault; the parent also sends ``stop`` over the dashboard when the link is lost, dead or hung.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import socket
import sys
import time
from typing import ClassVar

from evgrasp.controllers.errors import ControllerError, RobotFault
from evgrasp.controllers.ur_rtde_config import UrRtdeConfig

PROTECTIVE_STOP_BIT = 2
EMERGENCY_STOP_BITS = (5, 6, 7)  # system / robot / (any) emergency stop
FAULT_BITS = (8, 9, 10)  # violation, fault, stopped due to safety
DASHBOARD_PORT = 29999


# ------------------------------------------------------------------------- link process side
class _Link:
    """The vendor objects and the fault latch, inside the link process."""

    def __init__(self, conn, s: UrRtdeConfig, recv, ctrl) -> None:
        self.conn, self.s, self.recv, self.ctrl = conn, s, recv, ctrl
        self.fault: str | None = None
        self.lost = False
        self._stop_due = False
        now = time.monotonic()
        self.last_ts, self.last_ts_change = recv.getTimestamp(), now
        self.last_request = self.last_sent = self.last_health = now
        self.period = 1.0 / s.frequency

    def health(self) -> tuple[str | None, bool]:
        """(problem or None, link lost)."""
        self.last_health = time.monotonic()
        try:
            if not self.recv.isConnected() or (
                self.ctrl is not None and not self.ctrl.isConnected()
            ):
                return "lost the RTDE connection to the robot", True
            now = time.monotonic()
            ts = self.recv.getTimestamp()
            if ts != self.last_ts:
                self.last_ts, self.last_ts_change = ts, now
            elif now - self.last_ts_change > self.s.stall_timeout_s:
                return f"robot data stalled for {now - self.last_ts_change:.1f} s", False
            bits = int(self.recv.getSafetyStatusBits())
        except Exception as exc:  # any vendor failure here means the link is unusable
            return f"robot communication failed: {exc}", True
        if bits & (1 << PROTECTIVE_STOP_BIT):
            return "protective stop on the robot", False
        if any(bits & (1 << b) for b in EMERGENCY_STOP_BITS):
            return "emergency stop on the robot", False
        if any(bits & (1 << b) for b in FAULT_BITS):
            return f"robot safety fault (safety status bits {bits:#x})", False
        return None, False

    def latch(self, problem: str, lost: bool) -> None:
        """Latch the first fault; the stop request follows :meth:`stop_if_due` (after the
        parent has its answer: a stop can block for as long as a stalled stream)."""
        if self.fault is None:
            self.fault, self.lost = problem, lost
            self._stop_due = not lost

    def stop_if_due(self) -> bool:
        """The stop request of a latched fault; False if it was unconfirmed."""
        if self._stop_due:
            self._stop_due = False
            return self.stop(end_script=True)
        return True

    def stop(self, end_script: bool) -> bool:
        """servoStop + stopJ (+ stopScript); the first failure ends the sequence. Returns
        whether the stop was confirmed (a lost link counts: nothing more can be sent).

        While the robot is protective- or emergency-stopped, ur_rtde's servoStop gives up
        waiting for the script's answer and returns False; when the script was not ready for
        a command it gives up before sending anything (measured against ``evgrasp ursim``:
        under load, now and then no stop request arrived). An unconfirmed stop is therefore
        followed by ``stop`` over the dashboard, which ends the program either way."""
        if self.ctrl is None:
            return True
        c = self.ctrl
        calls = [c.servoStop, lambda: c.stopJ(2.0)] + ([c.stopScript] if end_script else [])
        for call in calls:
            try:
                if call() is False:  # unconfirmed, maybe not sent (see above)
                    break
            except Exception:
                break
        else:
            return True
        # This process may not open connections (the seccomp lock): the parent sends the
        # dashboard stop when it hears "unconfirmed" (or the fault).
        return self.lost

    def state(self) -> tuple[list[float], list[float]]:
        return list(self.recv.getActualQ()), list(self.recv.getActualQd())

    def _send(self, name: str, fn, *args):
        """One vendor control call; an exception from it is a fault (the state is unknown)."""
        try:
            out = fn(*args)
        except Exception as exc:
            lost = self.health()[1]
            if lost:
                problem = f"lost the connection to the robot during {name} (not reconnected; {exc})"
            else:
                problem = f"the robot refused {name} ({exc})"
            self.latch(problem, lost)
            raise _Latched from None
        self.last_sent = time.monotonic()
        return out

    def handle(self, kind: str, args: tuple) -> tuple:
        self.last_request = time.monotonic()
        if self.fault is None:
            problem, lost = self.health()
            if problem is not None:
                self.latch(problem, lost)
        if self.fault is not None:
            return ("fault", self.fault, self.lost)
        if kind == "state":
            return ("ok", self.state())
        if kind == "halt":  # the parent found a fault elsewhere (e.g. the gripper socket)
            self.latch(str(args[0]), False)
            return ("fault", self.fault, self.lost)
        if self.ctrl is None:
            return ("error", "read-only robot connection (dry run): motion not sent")
        s = self.s
        try:
            if kind == "servo":
                q = list(args[0])
                self._send(
                    "servoJ",
                    self.ctrl.servoJ,
                    q,
                    0.5,
                    0.5,
                    self.period,
                    s.servo_lookahead,
                    s.servo_gain,
                )
                return ("ok", self.state())
            if kind == "move":
                q, speed, accel = list(args[0]), float(args[1]), float(args[2])
                self._send("servoStop", self.ctrl.servoStop)
                if not self._send("moveJ", self.ctrl.moveJ, q, speed, accel, True):
                    self.latch("the controller refused moveJ", False)
                    return ("fault", self.fault, self.lost)
                return ("ok", None)
            if kind == "stop":
                return ("ok", None if self.stop(end_script=False) else UNCONFIRMED)
        except _Latched:
            return ("fault", self.fault, self.lost)
        return ("error", f"unknown robot link request {kind!r}")

    def watch(self) -> None:
        """Between requests: check health (a protective stop while the parent is busy, e.g.
        in a gripper move, is answered within ``IDLE_POLL_S``), and kick the watchdog when
        nothing was sent for a quarter of its period while the parent is calling (a hung
        parent stops the kicks, and the controller the arm)."""
        if self.fault is not None:
            return
        # A request has just checked health (each servo cycle does): no second check then.
        if time.monotonic() - self.last_health >= self.IDLE_POLL_S:
            problem, lost = self.health()  # never send over a lost link
            if problem is not None:
                self.latch(problem, lost)
                self.notify()
                self.stop_if_due()
                return
        if self.ctrl is None or self.s.watchdog_hz <= 0:
            return
        now = time.monotonic()
        if now - self.last_sent < 0.25 / self.s.watchdog_hz:
            return
        if now - self.last_request > self.s.heartbeat_timeout_s:
            return
        try:
            self._send("kickWatchdog", self.ctrl.kickWatchdog)
        except _Latched:
            self.notify()
        self.stop_if_due()

    def notify(self) -> None:
        """Tell the parent about a fault found between requests, before the stop request
        (which may block): its next request is answered with this fault first."""
        with contextlib.suppress(OSError):
            self.conn.send(("fault", self.fault, self.lost))

    def close(self) -> bool:
        """Stop the script (if healthy) and disconnect; nothing is called over a lost link.
        Returns whether the stop was confirmed."""
        confirmed = self.stop_if_due()
        if self.fault is None:
            confirmed = self.stop(end_script=True) and confirmed
        if not self.lost:
            for iface in (self.ctrl, self.recv):
                if iface is not None:
                    with contextlib.suppress(Exception):
                        iface.disconnect()
        return confirmed

    IDLE_POLL_S = 0.01
    """How often the link checks health while the parent sends nothing [s]."""

    def serve(self) -> None:
        while True:
            try:
                msg = self.conn.recv() if self.conn.poll(self.IDLE_POLL_S) else None
            except (EOFError, OSError):  # the parent is gone: stop the arm
                self.close()
                return
            if msg is not None:
                if msg[0] == "close":
                    confirmed = self.close()
                    with contextlib.suppress(OSError):
                        self.conn.send(("ok", None if confirmed else UNCONFIRMED))
                    return
                reply = self.handle(msg[0], tuple(msg[1:]))
                try:
                    self.conn.send(reply)
                except OSError:
                    self.close()
                    return
                self.stop_if_due()
            self.watch()


class _Latched(Exception):
    """Internal: a vendor call failed and the fault is latched."""


def serve(conn, s: UrRtdeConfig, execute: bool) -> None:
    """Entry point of the link process: connect, lock, serve, exit without vendor destructors."""
    code = 0
    # ur_rtde prints progress to stdout; the parent's stdout carries results (JSON) only.
    sys.stdout.flush()
    os.dup2(2, 1)
    try:
        _connect_and_serve(conn, s, execute)
    except BaseException as exc:  # report, never hang the parent
        with contextlib.suppress(Exception):
            conn.send(("error", f"robot link failed: {type(exc).__name__}: {exc}"))
        code = 1
    sys.stderr.flush()
    # The vendor's destructors join its threads and may touch dead sockets: skip them.
    os._exit(code)


def _connect_and_serve(conn, s: UrRtdeConfig, execute: bool) -> None:
    from evgrasp.controllers.connection_lock import forbid_new_connections

    try:
        import rtde_control
        import rtde_receive
    except ImportError as exc:
        conn.send(("error", f"ur_rtde is not installed ({exc}); pip install ur-rtde"))
        return
    try:
        recv = rtde_receive.RTDEReceiveInterface(s.host, s.frequency)
    except RuntimeError as exc:
        conn.send(("error", f"cannot connect to the robot at {s.host}: {exc}"))
        return
    ctrl = None
    if execute:
        try:
            ctrl = rtde_control.RTDEControlInterface(s.host, s.frequency)
            if s.watchdog_hz > 0:
                ctrl.setWatchdog(s.watchdog_hz)
        except RuntimeError as exc:
            with contextlib.suppress(Exception):
                recv.disconnect()
            conn.send(("error", f"cannot start robot control at {s.host}: {exc}"))
            return
    lock_problem = forbid_new_connections()
    link = _Link(conn, s, recv, ctrl)
    conn.send(("ready", {"lock": lock_problem, "state": link.state()}))
    link.serve()


# ------------------------------------------------------------------------- parent side
UNCONFIRMED = "unconfirmed"
"""The link's answer to ``stop`` / ``close`` when the stop request was not confirmed: the
parent then stops over the dashboard (the link process may not open connections)."""


def dashboard_stop(host: str, timeout_s: float = 1.0) -> str:
    """Send ``stop`` to the controller's dashboard server; returns its answer or the error."""
    try:
        with socket.create_connection((host, DASHBOARD_PORT), timeout=timeout_s) as sock:
            f = sock.makefile("rwb", buffering=0)
            f.readline()  # banner
            f.write(b"stop\n")
            return f.readline().decode(errors="replace").strip() or "no answer"
    except OSError as exc:
        return f"dashboard unreachable ({exc})"


def _exit_description(code: int | None) -> str:
    if code is None:
        return "still running"
    if code < 0:
        with contextlib.suppress(ValueError):
            return signal.Signals(-code).name
        return f"signal {-code}"
    return f"exit code {code}"


class UrLink:
    """Parent side of the robot link. Raises :class:`RobotFault` on every call once faulted.

    Args:
        settings: The ``[robot]`` settings (host, rates, timeouts, servo parameters).
        execute: Open the control interface (upload the control script); False = read only.
        connect_timeout_s: How long connecting may take [s].
    """

    REPLY_TIMEOUT_S: ClassVar[dict[str, float]] = {
        "state": 1.0,
        "servo": 1.0,
        "move": 3.0,
        "stop": 5.0,
        "halt": 5.0,
    }
    """How long each request may take before the link counts as hung [s]."""

    def __init__(
        self, settings: UrRtdeConfig, execute: bool, connect_timeout_s: float = 30.0
    ) -> None:
        self.settings = settings
        self.fault: str | None = None
        self.link_lost = False
        self.dashboard_reply: str | None = None
        ctx = multiprocessing.get_context("spawn")  # never fork a process that renders
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=serve, args=(child, settings, execute), daemon=True)
        self._proc.name = "evgrasp-ur-link"
        self._proc.start()
        child.close()
        try:
            reply = self._answer("connect", connect_timeout_s)
        except RobotFault as exc:
            self.close()
            raise ControllerError(str(exc)) from None
        if reply[0] != "ready":
            self.close()
            raise ControllerError(reply[1])
        self.lock_problem: str | None = reply[1]["lock"]
        self.initial_state = reply[1]["state"]

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def request(self, kind: str, *args):
        """One request (``state``, ``servo``, ``move``, ``stop``, ``halt``); returns its value.
        RobotFault on a fault, ControllerError otherwise."""
        if self.fault is not None:
            raise RobotFault(self.fault)
        try:
            self._conn.send((kind, *args))
        except (OSError, ValueError):
            self._abandon(f"the robot link process died ({self._exit()}) before {kind}")
        reply = self._answer(kind, self.REPLY_TIMEOUT_S.get(kind, 1.0))
        if reply[0] == "ok":
            if kind == "stop" and reply[1] == UNCONFIRMED:
                self._dashboard_stop("stop request unconfirmed over RTDE")
                return None
            return reply[1]
        if reply[0] == "fault":
            self.fault, self.link_lost = reply[1], bool(reply[2])
            # Belt and braces: the link's own stop request can block (a stalled stream) or
            # be impossible (a lost link); the dashboard is a separate connection.
            self._dashboard_stop(self.fault)
            raise RobotFault(self.fault)
        raise ControllerError(reply[1])

    def _answer(self, what: str, timeout_s: float) -> tuple:
        try:
            if self._conn.poll(timeout_s):
                return self._conn.recv()
        except (EOFError, OSError):
            self._abandon(f"the robot link process died ({self._exit()}) during {what}")
        self._abandon(f"the robot link did not answer {what} within {timeout_s:g} s")
        raise AssertionError  # unreachable: _abandon raises

    def _dashboard_stop(self, why: str) -> None:
        """``stop`` over the dashboard; its answer is kept (``dashboard_reply``) and logged."""
        self.dashboard_reply = dashboard_stop(self.settings.host)
        print(f"robot link: {why}; dashboard stop: {self.dashboard_reply}",
              file=sys.stderr, flush=True)  # fmt: skip

    def _exit(self) -> str:
        self._proc.join(1.0)
        return _exit_description(self._proc.exitcode)

    def _abandon(self, problem: str) -> None:
        """The link process is dead or hung: kill it, stop over the dashboard, latch, raise."""
        self.fault, self.link_lost = problem, True
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(2.0)
        self._dashboard_stop(problem)
        raise RobotFault(problem)

    def close(self) -> None:
        """Stop the script (when healthy) and end the link process (safe to call twice)."""
        if self._proc is None:
            return
        if self._proc.is_alive():
            # Healthy: let it stop the script and disconnect (ur_rtde sleeps 0.5 s per
            # interface). Faulted: the arm was stopped over the dashboard already, and the
            # link may be stuck in a stop request: do not wait long.
            wait_s = 5.0 if self.fault is None else 2.0
            with contextlib.suppress(OSError, EOFError, ValueError):
                self._conn.send(("close",))
                # Its answer (after any fault it reported meanwhile) says if the stop held.
                while self._conn.poll(wait_s):
                    reply = self._conn.recv()
                    if reply[0] == "fault" and self.fault is None:
                        self.fault, self.link_lost = reply[1], bool(reply[2])
                        self._dashboard_stop(self.fault)
                    elif reply[0] == "ok":
                        if reply[1] == UNCONFIRMED and self.dashboard_reply is None:
                            self._dashboard_stop("stop request unconfirmed over RTDE")
                        break
            self._proc.join(wait_s)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(2.0)
                if self.fault is None:
                    self._dashboard_stop("the robot link did not close")
        self._conn.close()
        self._proc.close()
        self._proc = None
