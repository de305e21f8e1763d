"""The MAVLink parameter protocol of one vehicle, as ArduPilot serves it.

PARAM_REQUEST_LIST is answered with every parameter, PARAM_REQUEST_READ (by index, or by
name when the index is -1) with one, each a PARAM_VALUE carrying its index and the count.
PARAM_SET sets a known parameter to a finite value that it accepts and answers with the
PARAM_VALUE that now holds; a value the parameter refuses is answered with a STATUSTEXT that
says why and the value unchanged. A request for an unknown name, or a NaN, is counted in
``dropped`` and changes nothing. Names are the firmware release's (mav_common/firmware.py): a 4.6
autopilot knows ``SYSID_MYGCS`` and not ``MAV_GCS_SYSID``, a 4.7 one the reverse.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.config import copter_params, sim_params
from flightsim.world.world import World
from mav_common.firmware import Firmware

Replies = list[mavlink.MAVLink_message]


class ParamProtocol:
    """Vehicle ``index`` of ``world``'s parameters, spoken with ``mav``'s ids; ``statustext``
    builds the text of a refusal. What it ignores and refuses is counted in its vehicle's
    ``dropped`` and ``refused``."""

    def __init__(
        self,
        world: World,
        index: int,
        mav: mavlink.MAVLink,
        statustext: Callable[[int, str], mavlink.MAVLink_message],
        dropped: Counter[str],
        refused: Counter[str],
        firmware: Firmware,
    ) -> None:
        self.world = world
        self.vehicle = world.vehicles[index]
        self.mav = mav
        self.statustext = statustext
        self.names = self.vehicle.param_names()  # the autopilot's own (4.7) names
        self.shown = [firmware.param_name(name) for name in self.names]  # the release's
        self.dropped = dropped
        self.refused = refused

    def handle(self, msg: mavlink.MAVLink_message) -> Replies:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            return [self.value(i) for i in range(len(self.names))]
        if kind == "PARAM_REQUEST_READ":
            return self._read(msg)
        return self._set(msg)

    def value(self, index: int) -> mavlink.MAVLink_message:
        """PARAM_VALUE of parameter ``index``."""
        return self.mav.param_value_encode(
            self.shown[index].encode(),
            self.vehicle.get_param(self.names[index]),
            mavlink.MAV_PARAM_TYPE_REAL32,
            len(self.names),
            index,
        )

    def _index(self, param_id: str | bytes) -> int | None:
        name = param_id.decode(errors="replace") if isinstance(param_id, bytes) else param_id
        name = name.rstrip("\x00")
        return self.shown.index(name) if name in self.shown else None

    def _read(self, msg: mavlink.MAVLink_message) -> Replies:
        index = msg.param_index if msg.param_index >= 0 else self._index(msg.param_id)
        if index is None or index >= len(self.names):
            self.dropped["unknown parameter"] += 1
            return []
        return [self.value(index)]

    def _set(self, msg: mavlink.MAVLink_message) -> Replies:
        index = self._index(msg.param_id)
        if index is None:
            self.dropped["unknown parameter"] += 1
            return []
        if not math.isfinite(msg.param_value):
            self.dropped["non-finite parameter"] += 1
            return [self.value(index)]
        name = self.names[index]
        checks = sim_params if name in sim_params.NAMES else copter_params
        refusal = checks.value_refusal(name, msg.param_value)
        if refusal is not None:
            self.refused[refusal] += 1
            return [self.statustext(mavlink.MAV_SEVERITY_WARNING, refusal), self.value(index)]
        self.world.set_param(self.vehicle.index, name, msg.param_value)
        return [self.value(index)]
