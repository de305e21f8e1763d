"""ArduCopter releases, by what tells them apart on MAVLink: the version AUTOPILOT_VERSION
packs, and the parameter names of each release.

ArduCopter 4.7 moved the GCS parameters into the MAV_ namespace (``SYSID_MYGCS`` became
``MAV_GCS_SYSID``, ``SYSID_THISMAV`` became ``MAV_SYSID``; its Parameters.cpp converts the
old ones); 4.6 and earlier know only the old names. A companion names every parameter by its
4.7 name and asks for the name of the release it talks to; flightsim's autopilot keeps the
4.7 names inside and speaks the release it imitates.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

# 4.7 name -> the name in 4.6 and earlier.
RENAMED_IN_4_7 = {"MAV_GCS_SYSID": "SYSID_MYGCS", "MAV_SYSID": "SYSID_THISMAV"}
SUPPORTED = ((4, 5), (4, 6), (4, 7))  # the releases flightsim imitates


@dataclass(frozen=True, order=True)
class Firmware:
    major: int
    minor: int
    patch: int

    @classmethod
    def parse(cls, text: str) -> Firmware:
        """``4.7`` or ``4.6.3``, a release flightsim imitates; ValueError in a sentence."""
        parts = text.split(".")
        if not 2 <= len(parts) <= 3 or not all(p.isdigit() for p in parts):
            raise ValueError(f"a firmware version is MAJOR.MINOR[.PATCH], not {text!r}")
        major, minor, patch = (int(p) for p in [*parts, "0"][:3])
        if (major, minor) not in SUPPORTED:
            known = ", ".join(f"{a}.{b}" for a, b in SUPPORTED)
            raise ValueError(f"ArduCopter {major}.{minor} is not imitated here (only {known})")
        return cls(major, minor, patch)

    @classmethod
    def of(cls, msg: mavlink.MAVLink_message) -> Firmware:
        """The release an AUTOPILOT_VERSION reports (flight_sw_version: major, minor, patch,
        then the release type, a byte each)."""
        v = msg.flight_sw_version
        return cls(v >> 24 & 0xFF, v >> 16 & 0xFF, v >> 8 & 0xFF)

    def packed(self) -> int:
        """flight_sw_version, as an official release."""
        return (
            self.major << 24
            | self.minor << 16
            | self.patch << 8
            | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
        )

    def param_name(self, name: str) -> str:
        """The name this release gives the parameter called ``name`` in 4.7."""
        if (self.major, self.minor) >= (4, 7):
            return name
        return RENAMED_IN_4_7.get(name, name)

    def param_names(self, params: dict[str, float]) -> dict[str, float]:
        """``params`` (by 4.7 names) under this release's names."""
        return {self.param_name(name): value for name, value in params.items()}

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}.{self.patch}"


DEFAULT_FIRMWARE = Firmware(4, 7, 0)
