"""Every port of a session, and how the real firmware is started on them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from flightsim.sitl.link import tcp_port, udp_port
from mav_common.config import PARAMS_DIR

RADIO_PORT = 14700  # the slave listens for the master here (mav-slave --listen)
CHANNEL_PORT = 14701  # the faulty radio channel's master side, when there is one


@dataclass(frozen=True)
class Ports:
    """Every port of a session, moved by 10 N in instance N, as the SITL's ``--instance``
    moves its own: sessions side by side do not meet."""

    instance: int = 0

    def autopilot(self, index: int) -> str:
        """Drone ``index``'s (from 0) autopilot, as a companion connects to it."""
        return f"tcp:127.0.0.1:{tcp_port(index, self.instance)}"

    def gcs_udp(self, index: int) -> int:
        return udp_port(index, self.instance)

    @property
    def radio(self) -> int:
        return RADIO_PORT + 10 * self.instance

    @property
    def channel(self) -> int:
        return CHANNEL_PORT + 10 * self.instance


# What the real firmware flies the world with (params/): a calibrated SITL quad, as the F450.
FIRMWARE_DEFAULTS = ("arducopter-sitl.parm", "f450-arducopter.parm")


def json_homes(banner: str) -> list[str]:
    """Each vehicle's ``--home`` from ``flightsim sitl --physics ardupilot-json``'s banner."""
    return [
        line.split("--home ", 1)[1].split()[0]
        for line in banner.splitlines()
        if line.startswith("vehicle ") and "--home " in line
    ]


def firmware_argv(binary: Path, ports: Ports, index: int, home: str, speedup: float) -> list[str]:
    """Drone ``index``'s (from 0) ArduCopter SITL on the world's JSON physics, from a wiped
    EEPROM: SERIAL0 its companion's port, SERIAL1 to the session's UDP port as flightsim's
    telemetry goes, SERIAL2 (TCP 5763 + 10 N) for a ground station."""
    defaults = ",".join(str(PARAMS_DIR / name) for name in FIRMWARE_DEFAULTS)
    return [
        str(binary.resolve()), "--model", "JSON:127.0.0.1", "-I", str(ports.instance + index),
        "--sysid", str(index + 1), "--defaults", defaults, "--home", home,
        "--speedup", f"{speedup:g}", "--wipe",
        "--serial1", f"udpclient:127.0.0.1:{ports.gcs_udp(index)}",
    ]  # fmt: skip


def firmware_gcs_url(ports: Ports, index: int) -> str:
    """Drone ``index``'s ArduCopter SITL's SERIAL2, where a ground station connects."""
    return f"tcp:127.0.0.1:{5763 + 10 * (ports.instance + index)}"
