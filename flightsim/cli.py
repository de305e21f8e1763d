"""The ``flightsim`` command: ``demo`` (a short flight of the pair), ``sitl``, ``radio``,
``bench`` and ``scenarios`` (the world's physical properties, checked)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from flightsim import kernel
from flightsim.config.copter_params import DEFAULT_PARM, load_parm
from flightsim.config.sim_params import add_sitl_faults
from flightsim.config.world_config import (
    DEFAULT_WORLD,
    HomeConfig,
    WorldConfig,
    load_world,
    with_overrides,
)
from flightsim.physics.contacts import Event
from flightsim.radio_channel import Faults, Outage, RadioChannel
from flightsim.sitl.ardupilot_json import JSON_PORT, JsonPhysics
from flightsim.sitl.link import tcp_port, udp_port
from flightsim.sitl.sitl import Sitl
from flightsim.world import scenarios, scripted_flights
from flightsim.world.world import BrokenStateError, World
from mav_common.cli import (
    OBJECT_HELP,
    WIND_HELP,
    ArgumentParser,
    add_instance,
    add_radio_faults,
    number,
    run_command,
    whole,
    wind_ne,
)
from mav_common.errors import UserError
from mav_common.firmware import DEFAULT_FIRMWARE, Firmware

DEMO_ALT_M = 5.0


def _world_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--params", type=Path, default=DEFAULT_PARM, help="autopilot parameter file (NAME VALUE)"
    )
    parser.add_argument("--world", type=Path, default=DEFAULT_WORLD, help="world TOML file")
    parser.add_argument(
        "--seed", type=whole(0, 2**31 - 1), default=None, help="noise seed (default: world.toml)"
    )
    parser.add_argument("--wind", type=wind_ne, default=None, metavar="N,E", help=WIND_HELP)
    parser.add_argument(
        "--object-kg", type=number(0.0, 5.0, low_open=True), default=None, help=OBJECT_HELP
    )


def _parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="flightsim",
        description="Two JSBSim F450s carrying one object, each behind its own ArduCopter-like "
        "autopilot.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    demo = sub.add_parser("demo", help="take off with the object, fly a box, land; plot it")
    _world_args(demo)
    demo.add_argument("--out", type=Path, default=Path("runs/demo"), help="output folder")
    sitl = sub.add_parser(
        "sitl", help="serve every vehicle over MAVLink, as ArduPilot SITL (Ctrl-C stops)"
    )
    _world_args(sitl)
    sitl.add_argument("--vehicles", type=int, default=2, choices=(1, 2), help="default 2")
    sitl.add_argument(
        "--speedup",
        type=number(0.0, 1000.0, low_open=True),
        default=1.0,
        help="simulated seconds per wall second (default 1)",
    )
    sitl.add_argument(
        "--home",
        type=_home,
        default=None,
        metavar="LAT,LON,ALT,HDG",
        help="home (deg, deg, m AMSL) and the pair's heading (deg); default: world.toml",
    )
    add_instance(sitl, "as ArduPilot SITL's -I (vehicle i: TCP 5760+10(N+i), UDP 14550+10(N+i))")
    sitl.add_argument(
        "--no-client-pacing",
        action="store_true",
        help="never wait for the clients that answer TIMESYNC (by default the world runs at "
        "most 0.3 s of simulated time ahead of them)",
    )
    sitl.add_argument(
        "--wait",
        action="store_true",
        help="hold simulated time at 0 until every vehicle has a TCP client, as ArduPilot SITL "
        "waits on SERIAL0 (at most 10 min)",
    )
    sitl.add_argument(
        "--physics",
        choices=("flightsim", "ardupilot-json"),
        default="flightsim",
        help="flightsim: each vehicle behind flightsim's own autopilot (default); "
        "ardupilot-json: the world as the physics of real ArduCopter SITLs, one per vehicle "
        "(arducopter --model JSON:127.0.0.1 -I N, on UDP 9002+10N), in lockstep",
    )
    sitl.add_argument(
        "--firmware",
        type=_firmware,
        default=DEFAULT_FIRMWARE,
        metavar="MAJOR.MINOR",
        help=f"the ArduCopter release to answer as: its AUTOPILOT_VERSION and parameter names "
        f"(4.7 has MAV_GCS_SYSID, 4.6 and 4.5 SYSID_MYGCS; default {DEFAULT_FIRMWARE})",
    )
    add_sitl_faults(sitl)
    sitl.add_argument("--tlog", type=Path, default=None, metavar="DIR", help="write tlogs here")
    sitl.add_argument("--truth-log", type=Path, default=None, metavar="FILE", help="truth CSV")
    radio = sub.add_parser(
        "radio",
        help="the radio channel between the companions, with seeded loss, latency, outages, "
        "on the drones' clock (their telemetry's time_boot_ms)",
    )
    radio.add_argument("--listen", type=whole(1, 65535), default=14701, help="the master's side")
    radio.add_argument(
        "--to", type=whole(1, 65535), default=14700, help="the slave's UDP port on 127.0.0.1"
    )
    add_radio_faults(radio)
    radio.add_argument("--stats", type=Path, default=None, metavar="FILE", help="JSON summary")
    bench = sub.add_parser("bench", help="measure the lockstep real-time factor")
    _world_args(bench)
    bench.add_argument(
        "--sim-seconds",
        type=number(0.0, 86_400.0, low_open=True),
        default=120.0,
        help="simulated seconds to fly (default 120)",
    )
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    check = sub.add_parser(
        "scenarios",
        help="fly seeded short scenarios of faults (releases, drops, lone landings, drags, "
        "touch-downs) and check every step: finite, no energy from nowhere",
    )
    check.add_argument(
        "--params", type=Path, default=DEFAULT_PARM, help="autopilot parameter file (NAME VALUE)"
    )
    check.add_argument("--world", type=Path, default=DEFAULT_WORLD, help="world TOML file")
    check.add_argument("--count", type=whole(1, 10**6), default=500, help="default 500")
    check.add_argument(
        "--seed", type=whole(0, 2**31 - 1), default=0, help="draws the scenarios (default 0)"
    )
    check.add_argument("--first", type=whole(0, 10**9), default=0, help="first index (default 0)")
    check.add_argument("--json", action="store_true", help="print the findings as one JSON object")
    return parser


def _home(text: str) -> tuple[float, float, float, float]:
    try:
        lat, lon, alt, hdg = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT,HDG, got {text!r}") from None
    if not (-89.0 <= lat <= 89.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt + hdg)):
        raise argparse.ArgumentTypeError(f"home {text!r} is out of range")
    return lat, lon, alt, hdg


def _world_config(args: argparse.Namespace) -> WorldConfig:
    return with_overrides(load_world(args.world), args.wind, args.object_kg)


def _radio(args: argparse.Namespace) -> int:
    try:
        outages = tuple(Outage(*o) for o in args.outage)
        faults = Faults(
            args.loss, args.latency_ms, args.jitter_ms, outages, args.baud, args.air_kbps
        )
    except ValueError as exc:
        raise UserError(f"radio: {exc}") from None
    try:
        channel = RadioChannel(args.listen, ("127.0.0.1", args.to), faults, args.seed)
    except OSError as exc:
        raise UserError(f"radio: cannot listen on UDP {args.listen} ({exc.strerror})") from None
    signal.signal(signal.SIGINT, lambda *_: channel.stop())
    signal.signal(signal.SIGTERM, lambda *_: channel.stop())
    link = f", as SiK radios on {args.baud} baud UARTs, {args.air_kbps:g} kbit/s on air"
    print(f"radio: relaying UDP {args.listen} <-> {args.to}{link if args.baud else ''}", flush=True)
    try:
        channel.run()
    finally:
        channel.close()
    stats = channel.stats.as_dict()
    print(f"radio: {json.dumps(stats)}", flush=True)
    if args.stats is not None:
        args.stats.write_text(json.dumps(stats, indent=2))
    return 0


def _firmware(text: str) -> Firmware:
    try:
        return Firmware.parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _build_world(args: argparse.Namespace, truth_log: Path | None = None) -> World:
    return World(_world_config(args), load_parm(args.params), args.seed, truth_log=truth_log)


def _sitl(args: argparse.Namespace) -> int:
    beyond = [str(f) for f in args.fault if f.drone > args.vehicles]
    if beyond:
        raise UserError(f"--fault {', '.join(beyond)}: there is no such vehicle with --vehicles 1")
    config = _world_config(args)
    heading = None
    if args.home is not None:
        lat, lon, alt, heading = args.home
        config = dataclasses.replace(config, home=HomeConfig(lat, lon, alt))
    world = World(
        config,
        load_parm(args.params),
        args.seed,
        vehicles=args.vehicles,
        heading_deg=heading,
        truth_log=args.truth_log,
    )
    if args.physics == "ardupilot-json":
        return _json_physics(args, world, heading)
    sim = Sitl(
        world,
        args.speedup,
        args.tlog,
        on_event=lambda e: print(_describe(e), flush=True),
        instance=args.instance,
        pace=not args.no_client_pacing,
        report=lambda line: print(line, flush=True),
        faults=args.fault,
        firmware=args.firmware,
    )
    stop = lambda *_: sim.stop()  # noqa: E731
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    try:
        for i, face in enumerate(sim.faces):
            print(
                f"vehicle {face.sysid}: connect to tcp:127.0.0.1:{tcp_port(i, args.instance)} "
                f"(also sending to udp:127.0.0.1:{udp_port(i, args.instance)})",
                flush=True,
            )
        print(_world_line(config), flush=True)
        when = " once every vehicle has a TCP client" if args.wait else ""
        print(f"answering as ArduCopter {args.firmware}", flush=True)
        print(f"running at {args.speedup:g}x real time{when}; Ctrl-C stops", flush=True)
        if args.wait:
            sim.wait_for_clients()
        sim.run()
    except BrokenStateError as exc:  # said once ``finally`` has flushed the logs
        raise BrokenStateError(f"{exc}; stopped, the truth log and the tlogs flushed") from None
    finally:
        sim.close()
    for line in sim.summary():
        print(line)
    print(f"flightsim sitl: stopped at t = {world.time_s:.1f} s (sim), logs flushed", flush=True)
    return 0


def _json_physics(args: argparse.Namespace, world: World, heading_deg: float | None) -> int:
    """The world as ArduCopter SITLs' physics until Ctrl-C or SIGTERM; the truth log flushed."""
    try:
        bridge = JsonPhysics(world, args.instance, say=lambda line: print(line, flush=True))
    except BaseException:
        world.close()
        raise
    stop = lambda *_: bridge.stop()  # noqa: E731
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    heading = world.config.formation.start_heading_deg if heading_deg is None else heading_deg
    try:
        for i, v in enumerate(world.vehicles):
            o = v.origin
            print(
                f"vehicle {i + 1}: arducopter --model JSON:127.0.0.1 -I {args.instance + i} "
                f"--home {o.lat_deg:.7f},{o.lon_deg:.7f},{o.alt_m:.2f},{heading:g} "
                f"(UDP {JSON_PORT + 10 * (args.instance + i)})",
                flush=True,
            )
        print(_world_line(world.config), flush=True)
        print("running in lockstep with the firmware; Ctrl-C stops", flush=True)
        bridge.run()
    except BrokenStateError as exc:
        raise BrokenStateError(f"{exc}; stopped, the truth log flushed") from None
    finally:
        bridge.close()
        world.close()
    dropped = ", ".join(f"{k}: {n}" for k, n in bridge.dropped.items()) or "none"
    print(f"flightsim sitl: {bridge.frames} frames; dropped: {dropped}", flush=True)
    print(f"flightsim sitl: stopped at t = {world.time_s:.1f} s (sim), logs flushed", flush=True)
    return 0


def _world_line(config: WorldConfig) -> str:
    """What the world flies that a user may have changed: the object and the air."""
    p, w = config.payload, config.wind
    turbulence = (
        f"turbulence W20 {w.turbulence_w20_mps:g} m/s" if w.turbulence_w20_mps else "no turbulence"
    )
    north, east = w.velocity_ne_mps
    return (
        f"world: object {p.mass_kg:g} kg on {p.tether_length_m:g} m tethers; air moving "
        f"{north:g} N, {east:g} E m/s; {turbulence}"
    )


def _describe(event: Event) -> str:
    who = "" if event.vehicle is None else f" vehicle {event.vehicle + 1}"
    return f"t = {event.time_s:6.2f} s  {event.kind}{who} {event.detail}".rstrip()


def _demo(args: argparse.Namespace) -> int:
    truth = args.out / "truth.csv"
    world = _build_world(args, truth)
    try:
        print(f"taking off to {DEMO_ALT_M:g} m with the object ...")
        scripted_flights.take_off(world, DEMO_ALT_M)
        print("flying a 12 m box at 2 m/s ...")
        scripted_flights.fly_legs(world, scripted_flights.BOX)
        hover_throttle = [round(v.autopilot.throttle, 3) for v in world.vehicles]
        attached = world.payload is not None and world.payload.attached
        print("landing ...")
        scripted_flights.land(world)
    finally:
        world.close()
    from flightsim.world.truth_log import truth_tracks
    from mav_common.plot import plot_tracks

    png = args.out / "track.png"
    plot_tracks(truth_tracks(truth), png)
    print(f"flight over at t = {world.time_s:.1f} s (sim)")
    print(f"hover throttle at the end of the box: {hover_throttle}")
    print(f"object carried through the box: {'yes' if attached else 'NO'}")
    for event in world.events:
        print(f"  {_describe(event)}")
    print(f"truth log: {truth}\npicture:   {png}")
    return 0 if attached else 1


def _bench(args: argparse.Namespace) -> int:
    world = _build_world(args)
    start_wall = time.perf_counter()
    start_cpu = time.process_time()
    scripted_flights.take_off(world, DEMO_ALT_M)
    while world.time_s < args.sim_seconds:
        scripted_flights.fly_legs(world, scripted_flights.BOX)
    wall_s = time.perf_counter() - start_wall
    cpu_s = time.process_time() - start_cpu
    result = {
        "real_time_factor": world.time_s / wall_s,
        "sim_seconds": world.time_s,
        "wall_seconds": wall_s,
        "cpu_seconds": cpu_s,
        "physics_hz": world.config.physics.rate_hz,
        "vehicles": len(world.vehicles),
        "payload_attached": bool(world.payload and world.payload.attached),
        "kernel": kernel.name(),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"simulated {world.time_s:.1f} s in {wall_s:.2f} s wall: real-time factor "
            f"{result['real_time_factor']:.0f}x ({result['vehicles']} vehicles, object "
            f"{'attached' if result['payload_attached'] else 'dropped'}, physics "
            f"{result['physics_hz']} Hz, {result['kernel']} kernel)"
        )
    return 0


def _scenarios(args: argparse.Namespace) -> int:
    base, params = load_world(args.world), load_parm(args.params)
    every = max(args.count // 20, 1)

    def progress(so_far: scenarios.Findings) -> None:
        if so_far.scenarios % every == 0 and not args.json:
            print(f"{so_far.scenarios}/{args.count} scenarios, {so_far.steps} steps", flush=True)

    findings = scenarios.run(args.count, args.seed, base, params, args.first, progress)
    if args.json:
        print(json.dumps(findings.as_dict()))
    else:
        for problem in findings.non_finite + findings.energy_gains + findings.too_fast:
            print(f"  {problem}")
        print(
            f"{findings.scenarios} scenarios (seed {args.seed}), {findings.steps} steps: "
            f"{len(findings.non_finite)} non-finite, {len(findings.energy_gains)} energy gains, "
            f"{len(findings.too_fast)} too fast; the fastest disarmed drone "
            f"{findings.max_disarmed_speed_mps:.2f} m/s ({findings.max_disarmed_speed_at}); "
            f"the largest gain {findings.max_energy_gain_j:.3f} J"
        )
    return 0 if findings.ok else 1


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    command = {
        "demo": _demo,
        "bench": _bench,
        "sitl": _sitl,
        "radio": _radio,
        "scenarios": _scenarios,
    }[args.command]
    return run_command("flightsim", lambda: command(args))


if __name__ == "__main__":
    sys.exit(main())
