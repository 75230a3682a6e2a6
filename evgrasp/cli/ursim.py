"""``evgrasp ursim``: the loopback UR controller emulator until Ctrl-C (or SIGTERM), or
one dashboard line sent to a running one (``--send``)."""

from __future__ import annotations

import argparse
import signal
import threading

from evgrasp.cli import types as t
from evgrasp.core.files import log


def send_dashboard_line(host: str, line: str, timeout_s: float = 5.0) -> str:
    """Send one line to a running emulator's (or robot's) dashboard; return the answer."""
    import socket

    try:
        with socket.create_connection((host, 29999), timeout=timeout_s) as sock:
            f = sock.makefile("rwb", buffering=0)
            f.readline()  # banner
            f.write(line.encode() + b"\n")
            return f.readline().decode(errors="replace").strip()
    except OSError as exc:
        # The socket's own message names neither the host nor the port.
        reason = exc.strerror or str(exc) or type(exc).__name__
        raise OSError(
            f"no dashboard at {host}:29999 ({reason}): is `evgrasp ursim` running?"
        ) from None


def run(args: argparse.Namespace) -> int | None:
    from evgrasp.envs.ursim.server import UrSimServer, check_loopback

    if args.send is not None:
        reply = send_dashboard_line(check_loopback(args.host), args.send)
        print(reply)
        return 2 if reply.startswith("error") else None

    server = UrSimServer(args.host, seed=args.seed, log=log)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    server.start()
    # A line on stdout tells scripts (and tests) that the ports are open.
    print(f"ursim ready on {args.host}", flush=True)
    try:
        while not done.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        log("ursim stopped")


def register(sub) -> None:
    p = sub.add_parser(
        "ursim", help="loopback UR5e controller emulator for ur_rtde (rehearse a deployment)"
    )
    p.add_argument("--host", default="127.0.0.2", help="loopback address to bind (127.x.x.x)")
    p.add_argument("--seed", type=t.seed, default=0, help="scene seed (match the run config)")
    p.add_argument(
        "--send",
        metavar="LINE",
        help="instead of serving: send one dashboard line to the emulator at --host and print "
        "the answer (e.g. 'evgrasp status', 'evgrasp fault drop', 'evgrasp fault stall 2')",
    )
    p.set_defaults(func=run)
