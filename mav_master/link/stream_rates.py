"""What the master asks each autopilot to send, and how often (SET_MESSAGE_INTERVAL, through
mav_common/stream_requests.py): ArduCopter sends nothing unasked but its heartbeat.

The own drone's autopilot is on a wire, and sends the estimator's inputs at its full rate.
Drone 2's comes up the radio, which carries 5.7 kB/s at 57600 baud, half-duplex on air: it
sends the same messages, the estimator's at ``radio_imu_rate_hz``, the rest no faster than the
master reads them. Signed, the whole uplink is about 2 kB/s at the defaults. Training asks the
same of the same autopilots (lab/sim_bus.py), so it sees what a flight sees.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_master.config import MasterConfig
from mav_master.estimation.estimator import FAST_STREAMS

GPS_INTERVAL_S = 0.2  # GPS_RAW_INT at the GPS's own 5 Hz: the estimator's corrections
STATUS_INTERVAL_S = 1.0  # SYS_STATUS and EKF_STATUS_REPORT: the readiness to arm
HOME_INTERVAL_S = 1.0  # HOME_POSITION: the estimator's origin, once the autopilot has one
# EXTENDED_SYS_STATE: its landed state tells a refused repeat of a take-off or a landing from
# a refusal (pair_link.py), and shows a drone climbing before its ACK is back.
LANDED_STATE_INTERVAL_S = {"wire": 0.1, "radio": 0.25}
# SERVO_OUTPUT_RAW: each drone's share of the object is estimated at each
# (estimation/load_estimator.py), and the pair failsafe finds a weak motor by it.
MOTOR_INTERVAL_S = 0.1
# GLOBAL_POSITION_INT: the autopilot's own height above home (its EKF's, barometer and all),
# which the take-off climbs by (mission/mission.py): the estimator's from GPS altitude is a
# metre noisy.
HEIGHT_INTERVAL_S = 0.2


def stream_intervals_s(imu_rate_hz: float, link: str) -> dict[int, float]:
    """The messages the master needs of one autopilot on a ``link`` ("wire" or "radio"),
    each with its interval (s)."""
    intervals = dict.fromkeys(FAST_STREAMS, 1.0 / imu_rate_hz)
    intervals.update(
        {
            mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: GPS_INTERVAL_S,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION: HOME_INTERVAL_S,
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: STATUS_INTERVAL_S,
            mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT: STATUS_INTERVAL_S,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: LANDED_STATE_INTERVAL_S[link],
            mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: MOTOR_INTERVAL_S,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: HEIGHT_INTERVAL_S,
        }
    )
    return intervals


def master_streams(config: MasterConfig) -> dict[int, dict[int, float]]:
    """By sysid: what the master asks of its own drone's autopilot and of drone 2's."""
    est = config.estimator
    return {
        config.link.sysid: stream_intervals_s(est.imu_rate_hz, "wire"),
        config.link.slave_sysid: stream_intervals_s(est.radio_imu_rate_hz, "radio"),
    }
