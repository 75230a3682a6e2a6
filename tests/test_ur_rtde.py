"""The real-arm path end to end: unmodified ur_rtde client <-> `evgrasp ursim` (subprocesses).

Every test runs its own emulator on its own loopback address and disconnects its clients
before stopping the emulator (a client left connected can hang for 30 s).
"""

from __future__ import annotations

import contextlib
import json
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
        lines.insert(i + 1, f"{key} = {json.dumps(value)}")
        text = "\n".join(lines) + "\n"
    path = tmp_path / f"{backend}.toml"
    path.write_text(text)
    return path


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
    assert rc == 0, err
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
        out, _ = run.communicate(timeout=30)
    finally:
        run.kill()
    res = json.loads(out.strip().splitlines()[-1])
    assert not res["success"] and "protective stop" in res["reason"]
    time.sleep(0.5)
    st = emulator.status()
    print(f"stop request {st['stop_latency_ms']:.1f} ms after the protective stop")
    assert st["stop_latency_ms"] is not None and st["stop_latency_ms"] < 100
    assert st["commands_after_stop"] == 0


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


def test_missing_config_and_unarmed_execute(tmp_path):
    rc, _, err = _run(tmp_path / "nope.toml", timeout=120)
    assert rc == 2 and "does not exist" in err
    cfg = _config(tmp_path, "127.0.0.250", armed=False)
    rc, _, err = _run(cfg, "--execute", "--yes", timeout=120)
    assert rc == 2 and "armed" in err
