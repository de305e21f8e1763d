"""What the master estimates of the pair from both drones' messages: each drone's EKF state,
the pair's geometry over the two, and each drone's share of the object with what the shares
tell of it."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.cpu import CpuAccount, Uncounted
from mav_common.geo import GeoOrigin
from mav_master.config import MasterConfig
from mav_master.estimation.estimator import FAST_STREAMS, DroneEstimator
from mav_master.estimation.load_estimator import LoadEstimator, ObjectWatch
from mav_master.estimation.pair_geometry import PairGeometry


class PairState:
    """The estimates of drones ``sysids`` (master first). The loads are measured from the
    first message; the EKFs and the geometry run from ``start`` on, at the pair's origin."""

    def __init__(self, config: MasterConfig, sysids: tuple[int, int]) -> None:
        self.config = config
        self.sysids = sysids
        self.estimators: dict[int, DroneEstimator] = {}
        self.geometry: PairGeometry | None = None  # with the estimators
        self.loads = {sysid: LoadEstimator(config.load) for sysid in sysids}
        self.object = ObjectWatch(config.load, self.loads)
        self.origin: GeoOrigin | None = None

    def start(self, homes: dict[int, tuple[float, float, float]]) -> None:
        """Home is the midpoint of the two drones' homes; both estimators work from it, on the
        IMU stream the mission asked for."""
        self.origin = GeoOrigin.midpoint([homes[sysid] for sysid in self.sysids])
        imu = mavlink.mavlink_map[FAST_STREAMS[0]].msgname
        for sysid in self.sysids:
            self.estimators[sysid] = DroneEstimator(self.config.estimator, self.origin, imu)
        config = self.config
        self.geometry = PairGeometry(
            config.pair_geometry, self.estimators, config.actions.separation_m
        )

    def feed(
        self,
        sysid: int,
        msg: mavlink.MAVLink_message,
        time_s: float,
        cpu: CpuAccount | Uncounted,
    ) -> None:
        """One message of drone ``sysid``'s autopilot, heard at ``time_s`` (the master's
        clock); the EKFs' work is counted in ``cpu``."""
        load = self.loads.get(sysid)
        if load is not None:
            load.feed(msg)
        estimator = self.estimators.get(sysid)
        if estimator is not None:
            with cpu.part(f"ekf drone {sysid}"):
                estimator.feed(msg)
                if msg.get_type() == "GPS_RAW_INT":
                    self.geometry.after_fix(sysid, time_s)
