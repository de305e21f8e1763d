"""The session's own faults, made at their simulated times, and the watch after them."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from flightsim.config.sim_params import fault_settings
from mav_common.cli import SITL_FAULT_DEFAULTS, FaultSpec
from mav_master.stack import session_faults
from mav_master.stack.children import Child
from mav_master.stack.ports import Ports, firmware_gcs_url

# After a fault, simulated seconds the session waits at most for both drones disarmed once
# the master has exited (a drone whose companion died lands by its own failsafe).
AFTER_FAULT_S = 90.0


@dataclass
class FaultPlan:
    """The session's own faults, made at their simulated times (py), and what
    it watches afterwards: both drones' armed state, from their UDP telemetry."""

    faults: list[FaultSpec]
    ports: Ports
    firmware: bool = False  # the drones are real ArduCopter SITLs (session --ardupilot)
    children: dict[str, Child] = field(default_factory=dict)
    made: list[str] = field(default_factory=list)
    killed: set[str] = field(default_factory=set)

    def __post_init__(self) -> None:
        self.faults = sorted(self.faults, key=lambda f: f.at_s)
        # flightsim's world waits for a client that keeps pace; the firmware keeps its own.
        paced = [] if self.firmware else [self.ports.autopilot(i) for i in range(2)]
        self.clock = session_faults.Clock([self.ports.gcs_udp(i) for i in range(2)], paced)

    def _gcs_url(self, index: int) -> str:
        return firmware_gcs_url(self.ports, index) if self.firmware else self.ports.autopilot(index)

    def step(self, report: Callable[[str], None]) -> None:
        """Make the faults that are due. The world waits for the session while one is still
        to make, from the world's start (every drone has its companion by then) on."""
        clock = self.clock
        clock.poll()
        if self.faults and clock.time_s > 0.0:
            clock.keep_pace()
        while self.faults and clock.time_s >= self.faults[0].at_s:
            fault, at_s = self.faults.pop(0), clock.time_s
            if fault.kind in self.children:
                child = self.children[fault.kind]
                child.proc.kill()
                self.killed.add(child.name)
                what = f"{child.name} killed"
            elif fault.kind in SITL_FAULT_DEFAULTS:  # on the firmware: its SIM_ parameters
                settings = fault_settings(fault.kind, fault.value)
                url = self._gcs_url(fault.drone - 1)
                what = session_faults.set_params(url, fault.drone, settings, clock)
            else:
                url = self._gcs_url(fault.drone - 1)
                what = session_faults.ground_station(url, fault.drone, fault.kind, clock)
            line = f"t = {at_s:.1f} s: {fault.kind} on drone {fault.drone} ({what})"
            self.made.append(line)
            report(f"fault: {line}")
        if not self.faults:
            clock.stop_pacing()

    def both_disarmed(self) -> bool:
        return len(self.clock.armed) == 2 and not any(self.clock.armed.values())

    def settle(self, report: Callable[[str], None], sitl: Child) -> None:
        """Wait (AFTER_FAULT_S of simulated time at most, and while the SITL runs: its clock
        stops with it) until both drones are disarmed."""
        self.step(report)
        until_s = self.clock.time_s + AFTER_FAULT_S
        while not self.both_disarmed() and self.clock.time_s < until_s:
            if sitl.proc.poll() is not None:
                report(f"{sitl.name} exited ({sitl.proc.returncode}) before both drones disarmed")
                return
            time.sleep(0.05)
            self.step(report)
        if not self.both_disarmed():
            report(f"a drone is still armed {AFTER_FAULT_S:g} s (sim) after the master stopped")

    def close(self) -> None:
        self.clock.close()
