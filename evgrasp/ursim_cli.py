"""``evgrasp ursim``: run the loopback UR controller emulator until Ctrl-C (or SIGTERM)."""

from __future__ import annotations

import argparse
import signal
import threading

from evgrasp.io_utils import log


def cmd_ursim(args: argparse.Namespace) -> None:
    from evgrasp.controllers.ursim.server import UrSimServer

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
    p.add_argument("--seed", type=int, default=0, help="scene seed (match the run config)")
    p.set_defaults(func=cmd_ursim)
