"""``mav-master``: the companion computer on drone 1, which decides for the pair.

Each subcommand imports what it needs when it runs: ``fly``, ``replay``, ``map`` and ``keygen``
load no torch, no simulator and no gymnasium; ``train``, ``eval``, ``compare`` and ``export``
are the lab's.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import secrets
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from mav_common.cli import (
    SITL_FAULT_DEFAULTS,
    ArgumentParser,
    add_instance,
    add_radio_faults,
    fault_spec,
    number,
    radio_fault_argv,
    run_command,
    whole,
    wind_ne,
)
from mav_common.errors import UserError
from mav_master.actions import Action
from mav_master.compare import VARIANTS, compare
from mav_master.config import DEFAULT_MASTER, MasterConfig, load_master
from mav_master.learner_config import DEFAULT_LEARNER, LEARNER_NAMES, SCENARIO_NAMES
from mav_master.policies import DEFAULT, load_policy
from mav_master.session_faults import KINDS as SESSION_FAULTS

WIND_HELP = "steady wind, the air's velocity north and east in m/s (default: world.toml)"


def _goal(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N,E[,ALT] in metres, got {text!r}") from None
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected N,E[,ALT] in metres, got {text!r}")
    return values


def _variants(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown or not names or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(
            f"expected distinct names from {', '.join(VARIANTS)}, got {text!r}"
        )
    return names


def _scenario_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario",
        choices=SCENARIO_NAMES,
        default="wide",
        help="wide: goals 5-35 m at any bearing (default); paper: §III's one goal 30 m ahead, "
        "the state from home",
    )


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

    fly = sub.add_parser("fly", help="fly the mission: take off, carry the object, land")
    fly.add_argument(
        "--policy",
        default=DEFAULT,
        help="'default' (the shipped policy), 'scripted' (the geometric oracle) or a file",
    )
    fly.add_argument("--autopilot", default="tcp:127.0.0.1:5760", help="own autopilot URL")
    fly.add_argument("--slave", default="udpout:127.0.0.1:14700", help="radio link to the slave")
    fly.add_argument(
        "--goal", type=_goal, default=None, help="N,E[,ALT] metres from home (default: params)"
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

    tr = sub.add_parser("train", help="learn the master's policy with Double DQN")
    tr.add_argument("--config", type=Path, default=DEFAULT_LEARNER, help="learner TOML file")
    tr.add_argument("--episodes", type=whole(1), default=None, help="default: the config's")
    tr.add_argument("--seed", type=whole(0, 2**31 - 1), default=0)
    tr.add_argument("--out", type=Path, default=Path("runs/train"), help="output folder")
    tr.add_argument("--resume", action="store_true", help="continue from --out's checkpoint")
    tr.add_argument(
        "--learner",
        choices=LEARNER_NAMES,
        default="master",
        help="master (the paper's), or two separate agents seeing their own 7-D state "
        "(independent) or the whole 14-D state (independent-shared)",
    )
    tr.add_argument(
        "--workers",
        type=whole(1, 64),
        default=1,
        help="env processes flying each round's episodes at once (up to ddqn.round_episodes "
        "of them); the run is the same on any number",
    )
    _scenario_argument(tr)

    ev = sub.add_parser("eval", help="a policy over seeded episodes of the scenario")
    ev.add_argument("--policy", default=DEFAULT, help="'scripted' or a policy file")
    ev.add_argument("--episodes", type=whole(1), default=50)
    ev.add_argument("--seed", type=whole(0, 2**31 - 1), default=0)
    ev.add_argument(
        "--goal", type=_goal, default=None, help="N,E[,ALT]: one goal (default: the scenario's)"
    )
    ev.add_argument("--config", type=Path, default=DEFAULT_LEARNER, help="learner TOML file")
    ev.add_argument(
        "--world", type=Path, default=None, help="world TOML file (default: the bundled one)"
    )
    ev.add_argument("--wind", type=wind_ne, default=None, metavar="N,E", help=WIND_HELP)
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    ev.add_argument(
        "--plot", type=Path, default=None, metavar="FILE", help="draw a polar success map (PNG)"
    )
    _scenario_argument(ev)

    ses = sub.add_parser("session", help="the whole mission: SITL, slave and master, one command")
    ses.add_argument(
        "--speedup",
        type=number(0.0, 1000.0, low_open=True),
        default=10.0,
        help="simulation speed (default 10)",
    )
    ses.add_argument("--goal", type=_goal, default=None, help="N,E metres from home")
    ses.add_argument("--policy", default=DEFAULT, help="'default', 'scripted' or a file")
    ses.add_argument("--wind", type=wind_ne, default=None, metavar="N,E", help=WIND_HELP)
    add_instance(ses, "the SITL's and the radio link's (14700): sessions side by side")
    radio = ses.add_argument_group("the radio link between the companions, made faulty (seeded)")
    add_radio_faults(radio, "radio-")
    ses.add_argument(
        "--fault",
        type=fault_spec((*SITL_FAULT_DEFAULTS, *SESSION_FAULTS)),
        action="append",
        default=[],
        metavar="T:KIND[=VALUE]:DRONE",
        help="make a fault at T s (simulated) on drone 1 or 2: the SITL's (gps-off, "
        "gps-glitch[=M], motor[=MUL], battery[=V]: flightsim sitl --help), or master-dies, "
        "slave-dies (the companion killed), gcs-rtl (a ground station sets RTL), low-battery "
        "(a ground station raises BATT_LOW_VOLT, with BATT_FS_LOW_ACT RTL). Repeatable; the "
        "exit code is then 3",
    )
    ses.add_argument("--out", type=Path, default=None, help="run folder (default runs/session-*)")

    cmp_ = sub.add_parser(
        "compare",
        help="train named learners and ablations on several seeds; compare them",
        description="Train each variant on the same scenario, budget and seeds, evaluate each "
        "run greedily on held-out seeds, and summarise with 95 % confidence intervals. "
        "Re-run with the same --work folder to read finished runs back (evaluated again if "
        "--eval-episodes changed) and resume the others. "
        "Variants: " + "; ".join(f"{v.name}: {v.what}" for v in VARIANTS.values()) + ".",
    )
    cmp_.add_argument(
        "--variants",
        type=_variants,
        default=list(VARIANTS),
        metavar="A,B,...",
        help="default: all of them",
    )
    cmp_.add_argument("--seeds", type=whole(1, 1000), default=5, help="training seeds per variant")
    cmp_.add_argument("--first-seed", type=whole(0, 10**6), default=0, help="seeds from this one")
    cmp_.add_argument(
        "--eval-episodes", type=whole(1), default=100, help="greedy episodes per run (held out)"
    )
    cmp_.add_argument("--out", type=Path, default=Path("docs/results"), help="figures and summary")
    cmp_.add_argument("--work", type=Path, default=Path("runs/compare"), help="training runs")
    cmp_.add_argument("--config", type=Path, default=DEFAULT_LEARNER, help="learner TOML file")
    cmp_.add_argument("--workers", type=whole(1, 64), default=2, help="runs at once (local)")
    cmp_.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="run each training as a Ray task of one CPU: 'local' starts Ray on this machine, "
        "an address (host:port) joins a cluster started with 'ray start --head'",
    )
    cmp_.add_argument(
        "--episodes", type=whole(1), default=None, help="per run (default: the config's)"
    )

    rep = sub.add_parser("replay", help="run the estimator over tlogs: 7-D states and a plot")
    rep.add_argument("logs", nargs="+", type=Path, metavar="LOG.tlog", help="one or more tlogs")
    rep.add_argument("--policy", default=None, help="compare its actions with the recorded ones")
    rep.add_argument("--out", type=Path, default=Path("runs/replay"), help="output folder")
    rep.add_argument(
        "--goal", type=_goal, default=None, help="N,E[,ALT] metres from home (default: home)"
    )

    keygen = sub.add_parser("keygen", help="write a fresh 32-byte signing key (owner-only file)")
    keygen.add_argument("path", type=Path)

    exp = sub.add_parser(
        "export", help="write a trained policy's flight form (.npz, no torch) from its .pt"
    )
    exp.add_argument("policy", type=Path, metavar="POLICY.pt")
    exp.add_argument("--out", type=Path, default=None, help="the .npz (default: beside it)")
    return parser


def _map(args: argparse.Namespace, config: MasterConfig) -> int:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from mav_common.protocol import pack_frame
    from mav_master.actions import setpoints, wheel_speeds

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


def _train(args: argparse.Namespace, config: MasterConfig) -> int:
    from mav_master.learner_config import load_learner
    from mav_master.train import train

    learner_config = load_learner(args.config).with_scenario(args.scenario)
    episodes = args.episodes if args.episodes is not None else learner_config.train.episodes
    result = train(
        learner_config,
        args.out,
        episodes,
        args.seed,
        args.learner,
        args.resume,
        workers=args.workers,
    )
    last = result.history[-1] if result.history else {}
    print(
        f"trained {result.episodes} episodes; moving success {last.get('moving_success', 0):.0%}"
        f"; policy {args.out / 'policy.pt'}, log {args.out / 'log.csv'}, "
        f"curve {args.out / 'rewards.png'}"
    )
    return 0


def _eval(args: argparse.Namespace, config: MasterConfig) -> int:
    from mav_master.evaluate import band_edges_m, evaluate
    from mav_master.learner_config import load_learner

    learner_config = load_learner(args.config).with_scenario(args.scenario)
    goal = config.mission.goal_ned_m(args.goal) if args.goal is not None else None
    policy = load_policy(args.policy, learner_config.scenario.frame)
    if args.plot is not None:
        try:  # before the episodes are flown: a plot that cannot be written stops nothing late
            args.plot.touch()
        except OSError as exc:
            raise UserError(f"cannot write the plot {args.plot}: {exc.strerror}") from None
    from flightsim.world_config import load_world, with_wind

    world = with_wind(load_world(*([args.world] if args.world else [])), args.wind)
    report = evaluate(
        policy, args.episodes, args.seed, learner_config, not args.json, goal, world=world
    )
    if args.plot is not None:
        from mav_master.eval_plot import plot_success_map

        plot_success_map(report, band_edges_m(learner_config), args.plot)
    if args.json:
        print(json.dumps(report))
        return 0
    print(
        f"policy {report['policy']} over {args.episodes} episodes of the {args.scenario} "
        f"scenario (seed {args.seed}):"
    )
    for key in (
        "success_rate",
        "mean_time_to_goal_s",
        "path_efficiency",
        "mean_truth_miss_m",
        "peak_swing_m",
        "drops",
        "collisions",
        "outcomes",
        "oracle_success_rate",
        "oracle_mean_time_to_goal_s",
        "time_vs_oracle",
    ):
        if key in report:
            value = report[key]
            print(
                f"  {key:27s} {value:.3f}" if isinstance(value, float) else f"  {key:27s} {value}"
            )
    for title, rows, name in (
        ("by Table I distance band", report["by_band"], "band"),
        (
            "by bearing from the start heading (45° sectors, + right)",
            report["by_sector"],
            "sector_deg",
        ),
    ):
        print(f"{title}:")
        print(f"  {'':10s} {'episodes':>8s} {'success':>8s} {'time s':>7s} {'path eff':>8s}")
        for row in rows:
            label = f"{row[name]:+.0f} deg" if name == "sector_deg" else row[name]
            print(
                f"  {label:10s} {row['episodes']:8d} {row['success_rate']:8.0%} "
                f"{row['mean_time_to_goal_s']:7.1f} {row['path_efficiency']:8.3f}"
            )
    if args.plot is not None:
        print(f"success map: {args.plot}")
    return 0


def _fly(args: argparse.Namespace, config: MasterConfig) -> int:
    import numpy as np

    from mav_common.cpu import CpuAccount
    from mav_common.radio import load_key, open_link
    from mav_common.tlog import companion_tlogs
    from mav_master.fly import Mission, Progress
    from mav_master.pair_link import PairLink
    from mav_master.socket_transport import SocketTransport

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
    return 0 if log.delivered else 3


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
    print(f"wrote {result.rows} states to {args.out / 'states.csv'}")
    print(f"and the tracks to {args.out / 'trajectory.png'}")
    if policy is not None:
        if result.agreement is None:
            print("no recorded setpoints of a pair to compare the policy with")
        else:
            print(
                f"policy {policy.name} agrees with {result.agreement:.1%} of "
                f"{result.compared} recorded setpoints"
            )
    return 0


def _compare(args: argparse.Namespace, config: MasterConfig) -> int:
    from mav_master.learner_config import load_learner

    learner_config = load_learner(args.config)
    if args.episodes is not None:
        learner_config = dataclasses.replace(
            learner_config, train=dataclasses.replace(learner_config.train, episodes=args.episodes)
        )
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    where = f"Ray ({args.ray})" if args.ray else f"{args.workers} local workers"
    print(
        f"training {len(seeds)} seeds x {len(args.variants)} variants x "
        f"{learner_config.train.episodes} episodes on {where}; runs in {args.work}",
        flush=True,
    )
    summary = compare(
        learner_config,
        args.variants,
        seeds,
        args.out,
        args.work,
        args.eval_episodes,
        args.workers,
        args.ray,
    )
    for name, s in summary["variants"].items():
        mean, half = s["eval_success_mean_ci95"]
        print(
            f"  {name:18s} reached 80 % in {s['reached']}/{len(seeds)} seeds "
            f"(episodes {s['episodes_to_80']}); held-out success {mean:.0%} +- {half:.0%}"
        )
    print(f"  wall time {summary['wall_s'] / 60:.1f} min")
    print(f"wrote {args.out / 'summary.json'} and {args.out / 'learning_curves.png'}")
    return 0


def _cpu_line(account: dict[str, object]) -> str:
    """A companion's CPU account in one line: per cent of a core per second, by part."""
    parts = account.get("parts_core_percent") or {}
    by_part = ", ".join(f"{k} {v:.2f}" for k, v in sorted(parts.items(), key=lambda kv: -kv[1]))
    total = account.get("core_percent")
    return (
        f"{total:.2f} % of a core per simulated second ({by_part})"
        if total is not None
        else "not measured"
    )


def _session(args: argparse.Namespace, config: MasterConfig) -> int:
    from flightsim.world_config import load_world, with_wind
    from mav_master.session import Ports, run_session

    # A bad goal, policy, radio fault or wind stops here, before any process starts.
    n, e, d = config.mission.goal_ned_m(args.goal)
    goal = (n, e, -d)
    load_policy(args.policy, config.state.frame)
    faults = radio_fault_argv(args, "radio-")
    with_wind(load_world(), args.wind)
    out = args.out or Path("runs") / time.strftime("session-%Y%m%d-%H%M%S")
    ports = Ports(args.instance)
    print(f"session in {out}: SITL at {args.speedup:g}x, goal {goal[0]:g} N, {goal[1]:g} E")
    print(
        f"watch live: mavproxy.py --master udpin:0.0.0.0:{ports.gcs_udp(0)} (drone 1), "
        f"{ports.gcs_udp(1)} (drone 2)"
    )
    signal.signal(signal.SIGTERM, _interrupt)  # stop the children as on Ctrl-C
    summary = run_session(
        out, args.speedup, goal, args.policy, lambda line: print(line, flush=True), args.wind,
        faults, ports, args.fault,
    )  # fmt: skip
    print("summary:")
    for key, value in summary.items():
        if key.startswith("cpu_") and isinstance(value, dict):
            value = _cpu_line(value)
        print(f"  {key:28s} {value:.3f}" if isinstance(value, float) else f"  {key:28s} {value}")
    print(f"run folder: {out} (summary.json, tracks.png, truth.csv, tlogs/)")
    if args.fault:
        return 3
    return 0 if summary["success"] else 1


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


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


def _export(args: argparse.Namespace, config: MasterConfig) -> int:
    from mav_master.export import export_policy

    out = export_policy(args.policy, args.out)
    print(f"wrote {out}: the flight form of {args.policy}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    command = {
        "map": _map,
        "fly": _fly,
        "train": _train,
        "eval": _eval,
        "replay": _replay,
        "compare": _compare,
        "session": _session,
        "keygen": _keygen,
        "export": _export,
    }[args.command]
    return run_command("mav-master", lambda: command(args, load_master(args.params)))


if __name__ == "__main__":
    sys.exit(main())
