"""RTDE wire format (server side), as documented in UR's "Real-Time Data Exchange (RTDE) Guide".

A package is ``uint16 size`` (big-endian, including the 3-byte header) + ``uint8 type`` +
payload. Values are big-endian and typed by UR's own table (:func:`variable_type`); the client
decodes a data package by that table, not by the types the server replied, so the server must
pack each variable with UR's type.
"""

from __future__ import annotations

import re
import socket
import struct

from evgrasp.controllers.errors import ControllerError

REQUEST_PROTOCOL_VERSION = 86  # 'V'
GET_URCONTROL_VERSION = 118  # 'v'
TEXT_MESSAGE = 77  # 'M'
DATA_PACKAGE = 85  # 'U'
SETUP_OUTPUTS = 79  # 'O'
SETUP_INPUTS = 73  # 'I'
START = 83  # 'S'
PAUSE = 80  # 'P'

FORMATS = {
    "BOOL": "?",
    "UINT8": "B",
    "UINT32": "I",
    "UINT64": "Q",
    "INT32": "i",
    "DOUBLE": "d",
    "VECTOR3D": "3d",
    "VECTOR6D": "6d",
    "VECTOR6INT32": "6i",
    "VECTOR6UINT32": "6I",
}
"""struct codes of RTDE's types."""

_VECTOR6D = {"target_q", "target_qd", "target_qdd", "target_current", "target_moment",
             "actual_q", "actual_qd", "actual_current", "joint_control_output",
             "actual_TCP_pose", "actual_TCP_speed", "actual_TCP_force", "target_TCP_pose",
             "target_TCP_speed", "joint_temperatures", "actual_joint_voltage", "ft_raw_wrench",
             "payload_inertia", "external_force_torque", "actual_current_window",
             "actual_current_as_torque", "joint_position_deviation_ratio"}  # fmt: skip
_VECTOR3D = {"actual_tool_accelerometer", "payload_cog", "elbow_position", "elbow_velocity"}
_INT32 = {"robot_mode", "safety_mode", "safety_status", "tool_output_voltage"}
_UINT32 = {"runtime_state", "robot_status_bits", "safety_status_bits", "analog_io_types",
           "tool_mode", "tool_analog_input_types", "output_bit_registers0_to_31",
           "output_bit_registers32_to_63", "input_bit_registers0_to_31",
           "input_bit_registers32_to_63", "speed_slider_mask", "script_control_line",
           "euromap67_input_bits", "euromap67_output_bits"}  # fmt: skip
_UINT64 = {"actual_digital_input_bits", "actual_digital_output_bits"}
_UINT8 = {"tool_output_mode", "tool_digital_output0_mode", "tool_digital_output1_mode",
          "standard_digital_output_mask", "standard_digital_output",
          "configurable_digital_output_mask", "configurable_digital_output",
          "tool_digital_output_mask", "tool_digital_output", "standard_analog_output_mask",
          "standard_analog_output_type"}  # fmt: skip
_VECTOR6INT32 = {"joint_mode"}


def variable_type(name: str) -> str:
    """UR's RTDE type of a variable, or ``"NOT_FOUND"``."""
    if name in _VECTOR6D:
        return "VECTOR6D"
    if name in _VECTOR3D:
        return "VECTOR3D"
    if name in _INT32 or re.fullmatch(r"(in|out)put_int_register_\d+", name):
        return "INT32"
    if name in _UINT32:
        return "UINT32"
    if name in _UINT64:
        return "UINT64"
    if name in _UINT8:
        return "UINT8"
    if name in _VECTOR6INT32:
        return "VECTOR6INT32"
    if re.fullmatch(r"(in|out)put_bit_register_\d+", name):
        return "BOOL"
    if name == "timestamp" or re.fullmatch(r"(in|out)put_double_register_\d+", name):
        return "DOUBLE"
    doubles = {"actual_execution_time", "speed_scaling", "target_speed_fraction",
               "actual_momentum", "actual_main_voltage", "actual_robot_voltage",
               "actual_robot_current", "standard_analog_input0", "standard_analog_input1",
               "standard_analog_output0", "standard_analog_output1", "io_current",
               "tool_analog_input0", "tool_analog_input1", "tool_output_current",
               "tool_temperature", "tcp_force_scalar", "payload", "speed_slider_fraction",
               "standard_analog_output_0", "standard_analog_output_1", "euromap67_24V_voltage",
               "euromap67_24V_current", "collision_detection_ratio"}  # fmt: skip
    return "DOUBLE" if name in doubles else "NOT_FOUND"


def pack(kind: int, payload: bytes = b"") -> bytes:
    """One package: header + payload."""
    return struct.pack(">HB", len(payload) + 3, kind) + payload


def recv_exact(sock: socket.socket, n: int) -> bytes:
    """Read exactly ``n`` bytes; raises ``ConnectionError`` when the peer closes."""
    buf = bytearray()
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise ConnectionError("peer closed the connection")
        buf += chunk
    return bytes(buf)


def read_package(sock: socket.socket) -> tuple[int, bytes]:
    """(type, payload) of the next package."""
    size, kind = struct.unpack(">HB", recv_exact(sock, 3))
    if size < 3:
        raise ControllerError(f"RTDE package with size {size} < 3")
    return kind, recv_exact(sock, size - 3)


class Recipe:
    """An RTDE recipe: variable names and their struct layout."""

    def __init__(self, recipe_id: int, names: list[str]) -> None:
        self.id, self.names = recipe_id, names
        self.types = [variable_type(n) for n in names]
        self.valid = "NOT_FOUND" not in self.types
        self._struct = (
            struct.Struct(">" + "".join(FORMATS[t] for t in self.types)) if self.valid else None
        )

    def encode(self, values: dict[str, object]) -> bytes:
        """A data package payload: recipe id + values (missing ones 0)."""
        flat: list = []
        for name, kind in zip(self.names, self.types, strict=True):
            v = values.get(name, 0)
            if kind.startswith("VECTOR"):
                n = 3 if kind == "VECTOR3D" else 6
                flat.extend(v if v != 0 else [0] * n)
            else:
                flat.append(v)
        return struct.pack(">B", self.id) + self._struct.pack(*flat)

    def decode(self, payload: bytes) -> dict[str, object]:
        """Values of an incoming data package (recipe id already removed)."""
        vals = self._struct.unpack(payload)
        out, i = {}, 0
        for name, kind in zip(self.names, self.types, strict=True):
            n = 3 if kind == "VECTOR3D" else 6 if kind.startswith("VECTOR") else 1
            out[name] = vals[i] if n == 1 else list(vals[i : i + n])
            i += n
        return out
