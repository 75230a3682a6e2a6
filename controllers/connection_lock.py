"""Forbid new outgoing connections in this process, for good (Linux seccomp filter).

Why: ur_rtde 1.6.5's ``RTDEControlInterface::sendCommand`` catches any send error, and when the
link is down it calls ``reconnect()``, which opens new sockets, uploads the control script
again and re-sends the command that failed: a dropped link would turn into a new program and
a new motion. Nothing in its API turns this off. The robot link process
(:mod:`evgrasp.controllers.ur_link`) calls :func:`forbid_new_connections` once its
connections are up; afterwards every ``connect()`` in any thread of the process fails with
ECONNREFUSED, so the vendor's reconnect raises instead of reaching the robot.

The filter is a classic BPF program for ``seccomp(SECCOMP_SET_MODE_FILTER)`` with
``SECCOMP_FILTER_FLAG_TSYNC`` (all threads, including the vendor's own): it compares the
architecture and the syscall number and allows everything but ``connect``. Layout of the
structures and constants from the Linux UAPI headers ``linux/filter.h``, ``linux/seccomp.h``
and ``linux/audit.h``.
"""

from __future__ import annotations

import ctypes
import errno
import platform
import struct
import sys

_PR_SET_NO_NEW_PRIVS = 38
_SECCOMP_SET_MODE_FILTER = 1
_SECCOMP_FILTER_FLAG_TSYNC = 1
_SECCOMP_RET_ALLOW = 0x7FFF0000
_SECCOMP_RET_ERRNO = 0x00050000
_BPF_LD_W_ABS = 0x20  # BPF_LD | BPF_W | BPF_ABS
_BPF_JEQ_K = 0x15  # BPF_JMP | BPF_JEQ | BPF_K
_BPF_RET_K = 0x06  # BPF_RET | BPF_K
_OFFSET_NR, _OFFSET_ARCH = 0, 4  # struct seccomp_data: int nr; __u32 arch; ...

# machine -> (AUDIT_ARCH_*, __NR_seccomp, __NR_connect)
_ARCHES = {
    "x86_64": (0xC000003E, 317, 42),
    "aarch64": (0xC00000B7, 277, 203),
}


class _SockFprog(ctypes.Structure):
    _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.c_void_p)]


def _insn(code: int, k: int, jt: int = 0, jf: int = 0) -> bytes:
    return struct.pack("HBBI", code, jt, jf, k)


def _program(arch: int, nr_connect: int) -> bytes:
    return b"".join(
        [
            _insn(_BPF_LD_W_ABS, _OFFSET_ARCH),
            _insn(_BPF_JEQ_K, arch, jt=1),  # another ABI: leave it alone
            _insn(_BPF_RET_K, _SECCOMP_RET_ALLOW),
            _insn(_BPF_LD_W_ABS, _OFFSET_NR),
            _insn(_BPF_JEQ_K, nr_connect, jf=1),
            _insn(_BPF_RET_K, _SECCOMP_RET_ERRNO | errno.ECONNREFUSED),
            _insn(_BPF_RET_K, _SECCOMP_RET_ALLOW),
        ]
    )


def forbid_new_connections() -> str | None:
    """Make every later ``connect()`` of this process fail. Irreversible.

    Returns:
        None on success, else why it could not be installed (not Linux, unknown machine,
        the kernel refused): the caller must then guard reconnects by other means.
    """
    if not sys.platform.startswith("linux"):
        return f"connection lock needs Linux (this is {sys.platform})"
    arches = _ARCHES.get(platform.machine())
    if arches is None:
        return f"connection lock does not know machine {platform.machine()!r}"
    arch, nr_seccomp, nr_connect = arches
    libc = ctypes.CDLL(None, use_errno=True)
    libc.syscall.restype = ctypes.c_long
    code = _program(arch, nr_connect)
    buf = ctypes.create_string_buffer(code, len(code))
    prog = _SockFprog(len(code) // 8, ctypes.cast(buf, ctypes.c_void_p))
    if libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0:
        return f"prctl(PR_SET_NO_NEW_PRIVS) failed: errno {ctypes.get_errno()}"
    rc = libc.syscall(
        nr_seccomp, _SECCOMP_SET_MODE_FILTER, _SECCOMP_FILTER_FLAG_TSYNC, ctypes.byref(prog)
    )
    if rc != 0:
        return f"seccomp filter refused: errno {ctypes.get_errno()}"
    return None
