"""``mav-master``: the companion computer on drone 1, which decides for the pair.

Each subcommand imports what it needs when it runs: ``fly``, ``replay``, ``map`` and ``keygen``
load no torch, no jsbsim and no gymnasium; ``train``, ``eval``, ``compare`` and ``export``
are the lab's.
"""

from __future__ import annotations

import argparse
import json
import math
import secrets
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from mav_common.cli import ArgumentParser, goal_ne_alt, number, run_command
from mav_common.errors import UserError
from mav_master.config import DEFAULT_MASTER, MasterConfig, load_master
from mav_master.mission.outcome import ExitCode
from mav_master.policy.actions import Action
from mav_master.policy.policy_choice import DEFAULT, load_policy


def _parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="mav-master",
        description="The master companion computer: estimates both drones, decides one action "
        "for the pair, flies its own drone and commands the slave over a signed MAVLink link.",
    )
    parser.add_argument("--params", type=Path, default=DEFAULT_MASTER, help="master TOML file")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    mapping = sub.add_parser("map", help="print, offline, the setpoint each drone gets")
    mapping.add_argument("--action", required=True, choices=[a.name.lower() for a in Action])
    mapping.add_argument(
        "--heading-deg", type=number(-360.0, 360.0), default=0.0, help="formation heading"
    )
    mapping.add_argument("--json", action="store_true", help="print one JSON object")

    fly = sub.add_parser(
        "fly",
        help="fly the mission: take off, carry the object, land",
        description="Fly the mission: take off, carry the object, land. Exit code 0: "
        f"delivered; {ExitCode.DROPPED}: the object dropped (both landed); {ExitCode.ABORTED}: "
        "aborted otherwise.",
    )
    fly.add_argument(
        "--policy",
        default=DEFAULT,
        help="'default' (the shipped policy), 'scripted' (the geometric oracle) or a file",
    )
    fly.add_argument("--autopilot", default="tcp:127.0.0.1:5760", help="own autopilot URL")
    fly.add_argument("--slave", default="udpout:127.0.0.1:14700", help="radio link to the slave")
    fly.add_argument(
        "--goal",
        type=goal_ne_alt,
        default=None,
        help="N,E[,ALT] metres from home (default: params)",
    )
    fly.add_argument("--key-file", type=Path, required=True, help="the radio link's signing key")
    fly.add_argument("--tlog", type=Path, default=None, metavar="DIR", help="write tlogs here")
    fly.add_argument("--stats", type=Path, default=None, metavar="FILE", help="JSON summary")
    fly.add_argument(
        "--progress",
        choices=("text", "json"),
        default="text",
        help="each phase and decision as a line of text, or as one JSON object a line",
    )

    rep = sub.add_parser("replay", help="run the estimator over tlogs: 7-D states and a plot")
    rep.add_argument("logs", nargs="+", type=Path, metavar="LOG.tlog", help="one or more tlogs")
    rep.add_argument("--policy", default=None, help="compare its actions with the recorded ones")
    rep.add_argument("--out", type=Path, default=Path("runs/replay"), help="output folder")
    rep.add_argument(
        "--goal",
        type=goal_ne_alt,
        default=None,
        help="N,E[,ALT] metres from home (default: the goal the master recorded in its logs; "
        "home if none)",
    )

    keygen = sub.add_parser("keygen", help="write a fresh 32-byte signing key (owner-only file)")
    keygen.add_argument("path", type=Path)

    # The lab's commands and the whole stack's, parsed here and run by their own modules:
    # only their options are read until one of them runs.
    from mav_master.lab.cli import add_commands as add_lab_commands
    from mav_master.stack.cli import add_commands as add_stack_commands

    for name, run in (("map", _map), ("fly", _fly), ("replay", _replay), ("keygen", _keygen)):
        sub.choices[name].set_defaults(run=run)
    add_stack_commands(sub)
    add_lab_commands(sub)
    return parser


def _map(args: argparse.Namespace, config: MasterConfig) -> int:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from mav_common.protocol import pack_frame
    from mav_master.policy.actions import setpoints, wheel_speeds

    action = Action[args.action.upper()]
    encoder = mavlink.MAVLink(None, srcSystem=config.link.sysid, srcComponent=config.link.compid)
    speeds = wheel_speeds(action, config.actions)
    msgs = setpoints(
        speeds, math.radians(args.heading_deg), config.link.sysid, config.link.slave_sysid
    )
    out = [{**msg.to_dict(), "frame_hex": pack_frame(encoder, msg).hex()} for msg in msgs]
    if args.json:
        print(json.dumps({"action": action.name.lower(), "messages": out}))
        return 0
    print(f"action {action.name.lower()} at heading {args.heading_deg:g} deg:")
    for role, m in zip(("left, master", "right, slave"), out, strict=True):
        print(
            f"  drone {m['target_system']} ({role}): {m['mavpackettype']} frame "
            f"{m['coordinate_frame']} (LOCAL_NED) mask {m['type_mask']:#06x} "
            f"vx={m['vx']:+.3f} vy={m['vy']:+.3f} vz={m['vz']:+.3f} m/s "
            f"yaw_rate={m['yaw_rate']:+.4f} rad/s"
        )
        print(f"    frame {m['frame_hex']}")
    return 0


def _fly(args: argparse.Namespace, config: MasterConfig) -> int:
    import numpy as np

    from mav_common.cpu import CpuAccount
    from mav_common.signed_link import load_key, open_link
    from mav_common.tlog import companion_tlogs
    from mav_master.link.pair_link import PairLink
    from mav_master.link.socket_transport import SocketTransport
    from mav_master.mission.mission import Mission, Progress

    goal_ned = np.array(config.mission.goal_ned_m(args.goal))
    key = load_key(args.key_file)
    policy = load_policy(args.policy, config.state.frame)
    if policy.action_mode != "master":
        raise UserError(f"{policy.name} is an independent learners' policy: the master flies")
    sysid, compid = config.link.sysid, config.link.compid
    own = open_link(args.autopilot, sysid, compid, "autopilot")
    radio = open_link(args.slave, sysid, compid, "radio")
    tlogs = companion_tlogs(args.tlog, "master")
    cpu = CpuAccount()
    transport = SocketTransport(
        own, radio, config.link.sysid, config.link.slave_sysid, key, tlogs, cpu
    )
    link = PairLink(config, transport, cpu)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))

    def report(progress: Progress) -> None:
        print(progress.as_json() if args.progress == "json" else progress.text, flush=True)

    try:
        log = Mission(config, link, goal_ned, report).fly(policy)
    finally:
        for tlog in tlogs.values():
            tlog.close()
    summary = log.as_dict(link)
    if args.stats is not None:
        args.stats.write_text(json.dumps(summary, indent=2))
    brief = {k: v for k, v in summary.items() if k != "actions"}
    if args.progress == "json":
        print(json.dumps({"summary": brief}), flush=True)
    else:
        print(f"mav-master: {json.dumps(brief)}", flush=True)
    if log.delivered:
        return ExitCode.DELIVERED
    return ExitCode.DROPPED if link.pair.object.state == "dropped" else ExitCode.ABORTED


def _replay(args: argparse.Namespace, config: MasterConfig) -> int:
    from mav_master.replay import replay

    goal = config.mission.goal_ned_m(args.goal) if args.goal is not None else None
    policy = load_policy(args.policy, config.state.frame) if args.policy else None
    result = replay(args.logs, config, args.out, goal, policy)
    result.plot(args.out / "trajectory.png")
    print(
        f"read {result.frames} frames ({result.bad_frames} bad"
        f"{', truncated' if result.truncated else ''}); vehicles {result.vehicles}"
    )
    for sysid, (accepted, rejected) in sorted(result.per_vehicle_gps.items()):
        print(f"  vehicle {sysid}: {accepted} GPS fixes fused, {rejected} rejected by the gate")
    where = "recorded by the master" if result.goal_recorded else "given" if args.goal else "home"
    north, east = result.goal_ne_m
    print(f"goal {north:g} N, {east:g} E ({where})")
    print(f"wrote {result.rows} states to {args.out / 'states.csv'}")
    print(f"and the tracks to {args.out / 'trajectory.png'}")
    if result.shares:
        print(f"and the master's {result.shares} estimates of each drone's share of the object")
        print(f"  (NAMED_VALUE_FLOAT load1_n, load2_n) to {args.out / 'loads.csv'}")
    if policy is not None:
        if result.agreement is None:
            print("no recorded setpoints of a pair to compare the policy with")
        else:
            print(
                f"policy {policy.name} agrees with {result.agreement:.1%} of "
                f"{result.compared} recorded setpoints"
            )
    return 0


def _keygen(args: argparse.Namespace, config: MasterConfig) -> int:
    path: Path = args.path
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch(mode=0o600, exist_ok=False)
        path.write_text(secrets.token_hex(32) + "\n")
    except FileExistsError:
        raise UserError(f"{path} exists already; not overwriting a key") from None
    except OSError as exc:
        raise UserError(f"cannot write the key file {path}: {exc.strerror}") from None
    print(f"wrote a 32-byte signing key to {path} (mode 600)")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    return run_command("mav-master", lambda: args.run(args, load_master(args.params)))


if __name__ == "__main__":
    sys.exit(main())
