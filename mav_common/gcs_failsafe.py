"""What a companion computer sets on its own drone's autopilot at start-up, so that the drone
lands by itself if the companion dies: ArduCopter's GCS failsafe, with the companion as the
GCS it watches (MAV_GCS_SYSID, SYSID_MYGCS before 4.7), and the PARAM_SET exchange that sets
it. It also sets the drone's RTL to one that the partner can follow down beside it
(CARRY_RTL): a ground station's RTL, or the battery failsafe's, then returns at the pair's
height and speed. The parameters are named as in 4.7; ``Firmware.param_names`` gives the
release's names.

The failsafe's LAND holds its height for FAILSAFE_LAND_PAUSE_S first, so FS_GCS_TIMEOUT is
that much shorter than the silence after which the companion wants its drone descending:
then a drone whose companion died comes down when its partner does (the partner's companion
lands it after the same silence).
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.firmware import Firmware
from mav_common.protocol import FAILSAFE_LAND_PAUSE_S

FS_GCS_LAND = 5  # FS_GCS_ENABLE's "Land"
RESEND_S = 1.0  # simulated time between PARAM_SETs of a parameter not yet confirmed
HEARTBEAT_S = 1.0  # a GCS's heartbeat interval
# RTL_ALT 0: return at the height flown (no climb to 15 m); RTL_SPEED in cm/s: the pair's
# forward speed (master.toml actions.forward_speed_mps), not WPNAV_SPEED's 5 m/s.
CARRY_RTL = {"RTL_ALT": 0.0, "RTL_SPEED": 100.0}


def gcs_failsafe_params(sysid: int, descend_after_s: float) -> dict[str, float]:
    """The parameters (4.7 names) that land a drone whose companion ``sysid`` has been
    silent for ``descend_after_s`` (the failsafe's pause included), and its carrying pair's
    RTL."""
    return {
        "MAV_GCS_SYSID": float(sysid),
        "FS_GCS_TIMEOUT": descend_after_s - FAILSAFE_LAND_PAUSE_S,
        "FS_GCS_ENABLE": float(FS_GCS_LAND),
        **CARRY_RTL,
    }


def describe(sysid: int, params: dict[str, float], firmware: Firmware) -> str:
    """``params`` (4.7 names) as set on ArduCopter ``firmware``."""
    timeout_s = params["FS_GCS_TIMEOUT"]
    return (
        f"drone {sysid}'s autopilot (ArduCopter {firmware}) set: FS_GCS_ENABLE 5 (LAND), "
        f"FS_GCS_TIMEOUT {timeout_s:g} s, {firmware.param_name('MAV_GCS_SYSID')} "
        f"{params['MAV_GCS_SYSID']:g}: it lands by itself "
        f"{timeout_s + FAILSAFE_LAND_PAUSE_S:g} s after this companion falls silent; "
        f"RTL_ALT {params['RTL_ALT']:g}, RTL_SPEED {params['RTL_SPEED']:g} cm/s: "
        "an RTL returns at the pair's height and speed"
    )


class ParamSetter:
    """Sets parameters on one autopilot with PARAM_SET, each sent again every RESEND_S of the
    autopilot's clock until a PARAM_VALUE shows its value (safe to repeat)."""

    def __init__(self, target_sysid: int, target_compid: int, want: dict[str, float]) -> None:
        self.target = (target_sysid, target_compid)
        self.want = dict(want)
        self.confirmed: set[str] = set()
        self._next_send_s = -math.inf

    @property
    def done(self) -> bool:
        return len(self.confirmed) == len(self.want)

    def due(self, time_s: float) -> list[mavlink.MAVLink_param_set_message]:
        """The PARAM_SETs to send at ``time_s``."""
        if self.done or time_s < self._next_send_s:
            return []
        self._next_send_s = time_s + RESEND_S
        return [
            mavlink.MAVLink_param_set_message(
                *self.target, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32
            )
            for name, value in self.want.items()
            if name not in self.confirmed
        ]

    def heard(self, msg: mavlink.MAVLink_message, sysid: int) -> None:
        """A PARAM_VALUE from drone ``sysid``: one of the target's parameters confirmed, if
        it holds the value."""
        if sysid != self.target[0]:
            return
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else ""
        want = self.want.get(name)
        if want is not None and math.isclose(msg.param_value, want, abs_tol=1e-4):
            self.confirmed.add(name)

    def missing(self) -> list[str]:
        return [name for name in self.want if name not in self.confirmed]


def gcs_heartbeat() -> mavlink.MAVLink_heartbeat_message:
    """A companion's HEARTBEAT, as a GCS's that the autopilot's GCS failsafe watches."""
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink.MAV_AUTOPILOT_INVALID,
        0,
        0,
        mavlink.MAV_STATE_ACTIVE,
        3,
    )
