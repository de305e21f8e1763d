"""``mav-slave``: the companion computer on drone 2. It runs no inference."""

from __future__ import annotations

import argparse
import json
import select
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from mav_common.cli import ArgumentParser, run_command
from mav_common.signed_link import load_key, open_link
from mav_common.tlog import companion_tlogs
from mav_slave.config import DEFAULT_SLAVE, load_slave
from mav_slave.relay import Relay

POLL_S = 0.02  # wall-clock wait for input; every timeout runs on the autopilot's clock


def _parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="mav-slave",
        description="Relay the master's signed, checked commands to this drone's autopilot, "
        "send its telemetry up the radio link, and hold then land if the master goes silent.",
    )
    parser.add_argument(
        "--autopilot", default="tcp:127.0.0.1:5770", help="this drone's autopilot (pymavlink URL)"
    )
    parser.add_argument(
        "--listen", default="udpin:0.0.0.0:14700", help="the radio link to the master"
    )
    parser.add_argument(
        "--key-file", type=Path, required=True, help="signing key: 64 hex chars or a passphrase"
    )
    parser.add_argument("--params", type=Path, default=DEFAULT_SLAVE, help="slave TOML file")
    parser.add_argument("--tlog", type=Path, default=None, metavar="DIR", help="write tlogs here")
    parser.add_argument("--stats", type=Path, default=None, metavar="FILE", help="JSON summary")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    return run_command("mav-slave", lambda: _run(args))


def _run(args: argparse.Namespace) -> int:
    config = load_slave(args.params)
    key = load_key(args.key_file)
    link = config.link
    autopilot = open_link(args.autopilot, link.sysid, link.compid, "autopilot")
    radio = open_link(args.listen, link.sysid, link.compid, "radio")
    tlogs = companion_tlogs(args.tlog, "slave")
    relay = Relay(
        config,
        autopilot,
        radio,
        key,
        tlogs,
        on_failsafe=lambda line: print(f"mav-slave: failsafe: {line}", flush=True),
        say=lambda line: print(f"mav-slave: {line}", flush=True),
    )
    stopping = False

    def stop(*_: object) -> None:
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    print(f"mav-slave: relaying {args.listen} -> {args.autopilot}", flush=True)
    code = 0
    try:
        while not stopping:
            select.select([autopilot.fd, radio.fd], [], [], POLL_S)
            relay.poll()
    except OSError as exc:
        print(f"mav-slave: error: a link failed: {exc.strerror or exc}", file=sys.stderr)
        code = 2
    finally:
        for tlog in tlogs.values():
            tlog.close()
    summary = relay.stats.as_dict()
    print(f"mav-slave: {json.dumps(summary)}", flush=True)
    if args.stats is not None:
        args.stats.write_text(json.dumps(summary, indent=2))
    return code


if __name__ == "__main__":
    sys.exit(main())
