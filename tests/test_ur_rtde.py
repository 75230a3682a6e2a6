"""The real-arm path end to end: unmodified ur_rtde client <-> `evgrasp ursim` (subprocesses).

Every test runs its own emulator on its own loopback address and disconnects its clients
before stopping the emulator (a client left connected can hang for 30 s).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from evgrasp.assets import asset_path

TMP = tempfile.gettempdir()
_next_host = iter(range(20, 250))


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "evgrasp.cli", *args]


class Emulator:
    """``evgrasp ursim`` in a subprocess, with its dashboard for status and faults."""

    def __init__(self, seed: int = 0) -> None:
        self.host = f"127.0.0.{next(_next_host)}"
        self.proc = subprocess.Popen(_cli("ursim", "--host", self.host, "--seed", str(seed)),
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, cwd=TMP)  # fmt: skip
        line = self.proc.stdout.readline()
        assert "ready" in line, self.proc.stderr.read()

    def ask(self, command: str) -> str:
        with socket.create_connection((self.host, 29999), timeout=5) as s:
            f = s.makefile("rwb", buffering=0)
            f.readline()
            f.write(command.encode() + b"\n")
            return f.readline().decode().strip()

    def status(self) -> dict:
        return json.loads(self.ask("evgrasp status"))

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            self.proc.wait(timeout=10)


@pytest.fixture
def emulator():
    em = Emulator()
    yield em
    em.stop()


def _config(tmp_path: Path, host: str, backend: str = "ur_rtde", **robot) -> Path:
    text = asset_path("configs", "ursim.toml").read_text().replace("127.0.0.2", host)
    if backend == "sim":
        text = text.replace('backend = "ur_rtde"', 'backend = "sim"')
        text = text.replace('backend = "robotiq_socket"', 'backend = "sim"')
    for key, value in robot.items():
        lines = [ln for ln in text.splitlines() if not ln.startswith(f"{key} =")]
        i = lines.index("[robot]")
        lines.insert(i + 1, f"{key} = {_toml(value)}")
        text = "\n".join(lines) + "\n"
    path = tmp_path / f"{backend}.toml"
    path.write_text(text)
    return path


def _toml(value) -> str:
    """A TOML literal (json.dumps writes NaN, which TOML spells nan)."""
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)  # nan, inf, -inf
    return json.dumps(value)


def _run(config: Path, *flags: str, timeout: float = 240) -> tuple[int, dict | None, str]:
    out = subprocess.run(_cli("run", "--config", str(config), "--json", *flags),
                         capture_output=True, text=True, cwd=TMP, timeout=timeout)  # fmt: skip
    lines = out.stdout.strip().splitlines()
    return out.returncode, json.loads(lines[-1]) if lines else None, out.stderr


def test_ursim_binds_only_to_loopback():
    for host in ("0.0.0.0", "192.168.1.10", "localhost.example"):
        out = subprocess.run(_cli("ursim", "--host", host), capture_output=True, text=True,
                             cwd=TMP, timeout=60)  # fmt: skip
        assert out.returncode == 2
        assert "loopback" in out.stderr and "Traceback" not in out.stderr


def test_grasp_through_ur_rtde_and_the_same_in_sim(emulator, tmp_path):
    rc, res, err = _run(_config(tmp_path, emulator.host), "--execute", "--yes")
    assert rc == 0, err
    assert res["success"], res
    st = emulator.status()
    assert st["cube_lift_m"] > 0.1  # lifted in the emulator's own world
    assert st["commands"]["servoJ"] > 1000 and st["commands"]["moveJ"] >= 1
    rc, sim, err = _run(_config(tmp_path, emulator.host, "sim"), "--execute", "--yes")
    assert rc == 0, err
    assert sim["success"] and sim["cube_lift_m"] > 0.1
    assert sim["cube_position"] == pytest.approx(res["cube_position"], abs=0.002)


def test_dry_run_sends_no_motion(emulator, tmp_path):
    rc, res, err = _run(_config(tmp_path, emulator.host))
    assert rc == 0, err
    assert not res["executed"] and res["planned_motions"] >= 4
    assert {m["type"] for m in res["motions"]} >= {"moveJ", "servo_path", "gripper"}
    st = emulator.status()
    assert st["motion_commands"] == 0 and st["commands"] == {}


def test_target_outside_workspace_is_refused_before_sending(emulator, tmp_path):
    cfg = _config(tmp_path, emulator.host, workspace_max=[0.6, 0.85, 0.2])
    rc, res, err = _run(cfg, "--execute", "--yes")
    assert rc == 2, err  # refused before moving
    assert res["outcome"] == "refused" and not res["moved"]
    assert not res["success"] and "outside the workspace" in res["reason"]
    assert emulator.status()["motion_commands"] == 0


def _start_run(config: Path) -> subprocess.Popen:
    return subprocess.Popen(_cli("run", "--config", str(config), "--json", "--execute", "--yes"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=TMP)  # fmt: skip


def _wait_for_servo(em: Emulator, run: subprocess.Popen, n: int = 200,
                    timeout: float = 120) -> None:  # fmt: skip
    t_end = time.monotonic() + timeout
    while em.status()["commands"].get("servoJ", 0) < n:
        if run.poll() is not None:
            out, err = run.communicate()
            em.stop()
            log = em.proc.stderr.read()[-800:]
            pytest.fail(f"the run ended before servoing: {out[-500:]} {err[-500:]} emulator: {log}")
        assert time.monotonic() < t_end, "the run never started servoing"
        time.sleep(0.05)


def test_protective_stop_aborts_within_100ms_and_sends_nothing_more(emulator, tmp_path):
    run = _start_run(_config(tmp_path, emulator.host))
    try:
        _wait_for_servo(emulator, run)
        assert emulator.ask("evgrasp fault protective_stop") == "ok"
        out, err = run.communicate(timeout=30)
    finally:
        run.kill()
    res = json.loads(out.strip().splitlines()[-1])
    assert not res["success"] and "protective stop" in res["reason"]
    # stderr and the JSON tell the same dashboard stop (the link process, which may not open
    # connections, logged "dashboard unreachable" while the JSON said "Stopped").
    assert "dashboard unreachable" not in (err or "")
    assert res["dashboard_stop"] == "Stopped" and "dashboard stop: Stopped" in (err or "")
    time.sleep(0.5)
    st = emulator.status()
    print(f"stop request {st['stop_latency_ms']:.1f} ms after the protective stop")
    assert st["stop_latency_ms"] is not None and st["stop_latency_ms"] < 100
    assert st["commands_after_stop"] == 0, st["commands_after_stop_names"]


def test_emulator_killed_mid_move_gives_a_clear_error_within_3s(tmp_path):
    em = Emulator()
    run = _start_run(_config(tmp_path, em.host))
    try:
        _wait_for_servo(em, run)
        em.proc.kill()
        t0 = time.monotonic()
        out, _ = run.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        run.kill()
        em.proc.wait()
    res = json.loads(out.strip().splitlines()[-1])
    assert not res["success"]
    assert "connection" in res["reason"] or "communication" in res["reason"], res["reason"]
    print(f"run ended {elapsed:.2f} s after the emulator was killed: {res['reason']}")
    assert elapsed < 3.0, f"run ended {elapsed:.1f} s after the emulator died"


def test_stalled_stream_is_a_fault(emulator, tmp_path):
    run = _start_run(_config(tmp_path, emulator.host))
    try:
        _wait_for_servo(emulator, run)
        emulator.ask("evgrasp fault stall 1.5")
        out, _ = run.communicate(timeout=30)
    finally:
        run.kill()
    res = json.loads(out.strip().splitlines()[-1])
    assert not res["success"] and "stalled" in res["reason"]


# Moments of a run, read from the emulator's counters (see the ursim status): the first moveJ
# (observation), the accumulation hold (servoJ streaming in place), the pre-grasp path (after
# the gripper opened), the gripper closing, the lift after it.
PHASES = {
    "movej": lambda st, _: st["commands"].get("moveJ", 0) >= 1,
    "hold": lambda st, _: st["commands"].get("servoJ", 0) >= 200 and st["gripper_moves"] == 0,
    "pregrasp": lambda st, _: st["gripper_moves"] >= 1 and st["commands"].get("servoJ", 0) > 1100,
    "close": lambda st, _: st["gripper_moves"] >= 2,
    "lift": lambda st, at_close: (
        at_close is not None and st["commands"].get("servoJ", 0) > at_close + 250
    ),
}


def _wait_for_phase(em: Emulator, run: subprocess.Popen, phase: str, timeout: float = 120) -> dict:
    t_end, at_close = time.monotonic() + timeout, None
    while True:
        st = em.status()
        if at_close is None and st["gripper_moves"] >= 2:
            at_close = st["commands"].get("servoJ", 0)
        if PHASES[phase](st, at_close):
            return st
        if run.poll() is not None:
            out, err = run.communicate()
            pytest.fail(f"the run ended before {phase}: {out[-300:]} {err[-300:]}")
        assert time.monotonic() < t_end, f"the run never reached {phase}"
        time.sleep(0.02)


def _fault_run(tmp_path, phase: str, fault: str, delay: float = 0.0):
    """Run the grasp, inject ``fault`` at ``phase`` (+ ``delay`` s); returns what happened."""
    em = Emulator()
    run = _start_run(_config(tmp_path, em.host))
    try:
        before = _wait_for_phase(em, run, phase)
        time.sleep(delay)
        t0 = time.monotonic()
        if fault == "kill":
            em.proc.kill()
        elif fault == "stall":
            assert em.ask("evgrasp fault stall 4") == "ok"
        else:
            assert em.ask(f"evgrasp fault {fault}") == "ok"
        out, err = run.communicate(timeout=60)
        elapsed = time.monotonic() - t0
        after = em.status() if fault != "kill" else None
    finally:
        run.kill()
        em.stop()
    lines = out.strip().splitlines()
    assert lines, f"no JSON: {err[-1500:]}"
    return run.returncode, json.loads(lines[-1]), err, before, after, elapsed


def _assert_clean_fault(rc, res, err, before, after, fault: str) -> None:
    assert rc == 3, (rc, res, err[-800:])
    assert res["outcome"] == "fault" and not res["success"] and res["aborted"]
    assert "Traceback" not in err and "Segmentation" not in err
    if after is not None:
        # No reconnect and no second control script, whatever the fault.
        assert after["rtde_sessions"] == before["rtde_sessions"] == 2
        assert after["script_uploads"] == before["script_uploads"] == 1
        assert not after["program_running"]
    if fault == "drop":
        # Lost link, or ur_rtde crashing on it inside the link process (SIGSEGV / SIGABRT,
        # as it does now and then): both are contained and answered by a dashboard stop.
        reason = res["reason"]
        assert "connection" in reason or "link process died" in reason, reason
        assert res.get("dashboard_stop") == "Stopped"
    if fault == "protective_stop":
        assert "protective stop" in res["reason"]
        # stderr and the JSON tell the same dashboard stop (the link process, which may not
        # open connections, said "dashboard unreachable" while the JSON said "Stopped").
        assert "dashboard unreachable" not in err
        if "dashboard_stop" in res:
            assert f"dashboard stop: {res['dashboard_stop']}" in err
        assert after["stop_latency_ms"] is not None and after["stop_latency_ms"] < 100
        assert after["commands_after_stop"] == 0, after["commands_after_stop_names"]
    if fault == "stall":
        assert "stalled" in res["reason"], res["reason"]


@pytest.mark.parametrize(
    ("phase", "delay"),
    [("movej", 0.0), ("pregrasp", 0.3)]
    + [
        pytest.param(p, d, marks=pytest.mark.slow)
        for p, d in [("movej", 0.4), ("hold", 0.0), ("hold", 0.8), ("pregrasp", 1.2),
                     ("close", 0.0), ("close", 0.2), ("lift", 0.0), ("lift", 0.6)]
    ],
)  # fmt: skip
def test_dropped_link_is_a_clean_fault_without_reconnect(tmp_path, phase, delay):
    rc, res, err, before, after, elapsed = _fault_run(tmp_path, phase, "drop", delay)
    print(f"drop at {phase}+{delay}s: exit {rc} after {elapsed:.2f} s: {res['reason']}")
    _assert_clean_fault(rc, res, err, before, after, "drop")


@pytest.mark.slow
@pytest.mark.parametrize("phase", ["movej", "hold", "pregrasp", "close", "lift"])
@pytest.mark.parametrize("fault", ["protective_stop", "stall", "drop", "kill"])
def test_every_fault_at_every_phase(tmp_path, fault, phase):
    rc, res, err, before, after, elapsed = _fault_run(tmp_path, phase, fault)
    print(f"{fault} at {phase}: exit {rc} after {elapsed:.2f} s: {res['reason']}")
    _assert_clean_fault(rc, res, err, before, after, fault)
    if fault == "kill":
        assert elapsed < 3.0


def test_link_process_crash_is_contained(emulator):
    """A vendor crash (here: SIGSEGV sent to the link process) becomes a RobotFault."""
    from evgrasp.controllers.errors import RobotFault
    from evgrasp.controllers.ur_rtde_robot import UrRtdeConfig, UrRtdeRobot

    robot = UrRtdeRobot(UrRtdeConfig(host=emulator.host, armed=True), execute=True)
    try:
        q = robot.joint_positions()
        os.kill(robot._link.pid, signal.SIGSEGV)
        time.sleep(0.2)
        with pytest.raises(RobotFault, match=r"link process died.*SIGSEGV"):
            for _ in range(50):
                robot.servo_joints(q)
        assert robot._link.dashboard_reply == "Stopped"
        with pytest.raises(RobotFault):  # latched: nothing more is sent
            robot.servo_joints(q)
    finally:
        robot.close()
    st = emulator.status()
    assert not st["program_running"] and st["dashboard_stops"] == 1


def test_dashboard_answers_bad_arguments_and_keeps_serving(emulator):
    for line in ("evgrasp fault stall abc", "evgrasp fault stall nan", "evgrasp fault stall",
                 "evgrasp fault stall -1", "evgrasp fault melt"):  # fmt: skip
        assert emulator.ask(line).startswith("error:"), line
    assert emulator.status()["connections"] == 1  # the handler threads are still alive
    out = subprocess.run(_cli("ursim", "--host", emulator.host, "--send", "evgrasp status"),
                         capture_output=True, text=True, cwd=TMP, timeout=60)  # fmt: skip
    assert out.returncode == 0 and json.loads(out.stdout)["motion_commands"] == 0


def _threads_and_sockets() -> tuple[int, int]:
    sockets = 0
    for fd in os.listdir("/proc/self/fd"):
        with contextlib.suppress(FileNotFoundError):  # the fd of listdir itself
            sockets += os.readlink(f"/proc/self/fd/{fd}").startswith("socket:")
    return len(os.listdir("/proc/self/task")), sockets


@pytest.mark.parametrize(
    "cycles", [10, pytest.param(100, marks=pytest.mark.slow)], ids=["10", "100"]
)
def test_connect_disconnect_cycles_leave_nothing_behind(emulator, cycles):
    from evgrasp.controllers.ur_rtde_robot import UrRtdeConfig, UrRtdeRobot

    cfg = UrRtdeConfig(host=emulator.host, armed=True)
    with UrRtdeRobot(cfg, execute=True):  # warm-up: libraries load their own threads once
        pass
    time.sleep(0.5)
    before = _threads_and_sockets()
    for _ in range(cycles):
        robot = UrRtdeRobot(cfg, execute=True)
        robot.joint_positions()
        robot.close()
    time.sleep(1.0)
    assert _threads_and_sockets() == before
    assert threading.active_count() == 1
    assert emulator.status()["connections"] == 1  # only this status query


def test_robotiq_socket_protocol(emulator):
    from evgrasp.controllers.robotiq_socket import RobotiqSocketGripper

    g = RobotiqSocketGripper(emulator.host)
    try:
        g.activate()
        assert g.get("STA") == 3
        assert g.move(255) == 3  # nothing between the fingers: at the request
        assert g.get("POS") > 240 and g.get("PRE") == 255
        assert g.move(0) == 3 and g.get("POS") < 10
        assert not g.holding()
    finally:
        g.close()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("[robot]", "[robot]\nspeed_of_light = 3"), "unknown key [robot] speed_of_light"),
        (('backend = "ur_rtde"', 'backend = "ros"'), "[robot] backend"),
        (("max_joint_speed = 1.0", 'max_joint_speed = "fast"'), "[robot] max_joint_speed"),
        (("[scene]", "[scenery]"), "unknown section [scenery]"),
        (('source = "emulated"\nwindow_s', 'source = "file"\nwindow_s'), "[camera.event] path"),
    ],
)
def test_bad_config_is_a_one_line_error(tmp_path, edit, message):
    text = asset_path("configs", "ursim.toml").read_text().replace(*edit)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    rc, _, err = _run(path, timeout=120)
    assert rc == 2
    assert message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "robot",
    [{"workspace_min": [math.nan] * 3}, {"max_joint_speed": 0.0}, {"servo_gain": 1e6},
     {"stall_timeout_s": 1e9}, {"frequency": 1e9}],
    ids=["nan-workspace", "zero-speed", "huge-gain", "huge-stall", "huge-frequency"],
)  # fmt: skip
def test_bad_config_values_never_reach_the_robot(emulator, tmp_path, robot):
    cfg = _config(tmp_path, emulator.host, **robot)
    rc, res, err = _run(cfg, "--execute", "--yes", timeout=120)
    assert rc == 2 and res["outcome"] == "refused" and res["exit_code"] == 2, err
    key = next(iter(robot))
    assert f"[robot] {key}" in err and "out of range" in err and len(err.strip().splitlines()) == 1
    st = emulator.status()
    assert st["rtde_sessions"] == 0 and st["script_uploads"] == 0 and st["motion_commands"] == 0


def test_missing_config_and_unarmed_execute(tmp_path):
    rc, res, err = _run(tmp_path / "nope.toml", timeout=120)
    assert rc == 2 and "does not exist" in err
    assert res["outcome"] == "refused" and "does not exist" in res["error"]
    cfg = _config(tmp_path, "127.0.0.250", armed=False)
    rc, _, err = _run(cfg, "--execute", "--yes", timeout=120)
    assert rc == 2 and "armed" in err
