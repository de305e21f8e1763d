"""Each drone's position and velocity from its own telemetry, with filterpy's EKF.

The IMU's specific force, rotated into NED by the autopilot's attitude, drives the prediction;
GPS position and velocity correct it, unless the Mahalanobis gate rejects them; a rejected
fix's velocity, where it fits alone, still does (a glitch moves a fix, not its velocity). The
receiver's noise is measured from the accepted fixes, and the gate widens with it. During a
GPS dropout the filter coasts on the IMU. The input is pymavlink messages, the same objects from a
live link as from a tlog.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import ExtendedKalmanFilter
from filterpy.stats import mahalanobis
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.dialects.v20.ardupilotmega import MAVLink_message

from mav_common.geo import GeoOrigin, wrap_pi
from mav_common.protocol import GPS_FIX_3D
from mav_master.config import FRAMES, EstimatorConfig

G_MPS2 = 9.80665
MAX_IMU_GAP_S = 0.5  # a longer gap between IMU samples: the estimate is lost, restart from GPS
# The estimate is given up for GPS only when the gate has accepted no fix for this long on the
# drone's own IMU clock, and rejected at least REJECTIONS_BEFORE_RESET in that time: then the
# estimate, not the GPS, is wrong. Counting time rather than messages means that a flood of
# forged fixes between real ones cannot force a restart: each real fix that agrees with the
# IMU-predicted motion resets the clock.
RESTART_AFTER_S = 2.0
REJECTIONS_BEFORE_RESET = 5
GLITCH_MEASURED_S = 5.0  # a GPS glitch found, it is measured against the IMU this long
GLITCH_AXIS_SIGMA = 3.0
IMU_TYPES = ("SCALED_IMU", "RAW_IMU", "SCALED_IMU2")
# What a master asks each autopilot to send at ``imu_rate_hz`` (SET_MESSAGE_INTERVAL).
FAST_STREAMS = (mavlink.MAVLINK_MSG_ID_SCALED_IMU, mavlink.MAVLINK_MSG_ID_ATTITUDE)
# GPS_RAW_INT measures position and horizontal velocity (it carries no vertical speed).
_H = np.hstack([np.eye(5), np.zeros((5, 1))])
_H_VEL = _H[3:]  # its horizontal velocity alone


def _h_jacobian(x: np.ndarray) -> np.ndarray:
    return _H


def _hx(x: np.ndarray) -> np.ndarray:
    return _H @ x


class DroneEstimator:
    """Position and velocity (NED from ``origin``) of one drone.

    ``imu_type`` names the IMU message that drives the prediction (one of IMU_TYPES); by
    default the first one that arrives.
    """

    def __init__(
        self, config: EstimatorConfig, origin: GeoOrigin, imu_type: str | None = None
    ) -> None:
        self.config = config
        self.origin = origin
        self.ekf = ExtendedKalmanFilter(dim_x=6, dim_z=5)
        self.ekf.P = np.diag([100.0] * 3 + [25.0] * 3)
        self._base_r = np.diag(
            [config.gps_pos_noise_m**2] * 2
            + [config.gps_alt_noise_m**2]
            + [config.gps_vel_noise_mps**2] * 2
        )
        self.ekf.R = self._base_r.copy()
        # The accepted fixes' horizontal innovation, per axis, squared: its running mean.
        self._innovation_m2 = config.gps_pos_noise_m**2
        self.initialised = False
        self.imu_type = imu_type
        self.last_imu_s: float | None = None
        self.attitude_rad: tuple[float, float, float] | None = None
        self.time_s = 0.0
        self.gps_accepted = 0
        self.gps_rejected = 0
        self.resets = 0
        self.rejections_in_row = 0  # fixes the gate has rejected since it last accepted one
        self.fix_off_m = 0.0  # the last fix's horizontal distance from the estimate
        self._fix = np.zeros(5)  # the last fix (position NED, velocity NE), as it came
        self.fix_time_us = 0  # its GPS time
        # A glitch of the GPS held (NED, m; pair_geometry.py), or None.
        self.glitch_ned_m: np.ndarray | None = None
        # Each fix's position less the estimate's: those rejected since the last that fitted,
        # and those that measured the held glitch.
        self._rejected_offs: list[np.ndarray] = []
        self._glitch_offs: list[np.ndarray] = []
        self._glitch_since_s = 0.0
        self._accepted_s = 0.0  # IMU time of the last accepted fix (or of the start)
        self._fused_us = 0  # the GPS time of the last fix fused, whole or its velocity

    # --- inputs -----------------------------------------------------------------------------

    def feed(self, msg: MAVLink_message) -> None:
        kind = msg.get_type()
        if kind == "ATTITUDE":
            self.attitude_rad = (msg.roll, msg.pitch, msg.yaw)
        elif kind == "GPS_RAW_INT":
            self._gps(msg)
        elif kind in IMU_TYPES and kind == (self.imu_type or kind):
            self.imu_type = kind
            self._imu(msg)

    def _imu(self, msg: MAVLink_message) -> None:
        t = msg.time_boot_ms / 1e3 if hasattr(msg, "time_boot_ms") else msg.time_usec / 1e6
        self.time_s = t
        if self.attitude_rad is None or not self.initialised:
            self.last_imu_s = t
            return
        dt = t - self.last_imu_s if self.last_imu_s is not None else 0.0
        self.last_imu_s = t
        if dt > MAX_IMU_GAP_S:
            self.initialised = False  # coasting this long is guessing: wait for the next fix
            return
        if dt <= 0.0:
            return
        f_body = np.array([msg.xacc, msg.yacc, msg.zacc]) * (G_MPS2 / 1000.0)  # mG -> m/s/s
        accel_ned = _body_to_ned(*self.attitude_rad) @ f_body + np.array([0.0, 0.0, G_MPS2])
        ekf = self.ekf
        ekf.F, ekf.B, ekf.Q = self._transition(round(dt, 4))
        ekf.predict(u=accel_ned)

    @functools.lru_cache(maxsize=64)  # noqa: B019 (one estimator per drone, few distinct steps)
    def _transition(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """F, B and Q of a constant-acceleration step of ``dt`` (IMU samples come evenly).

        The acceleration error is continuous white noise, so the uncertainty a second of
        prediction adds is the same at any IMU rate.
        """
        f = np.block([[np.eye(3), dt * np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])
        b = np.vstack([0.5 * dt * dt * np.eye(3), dt * np.eye(3)])
        q = Q_continuous_white_noise(
            dim=2,
            dt=dt,
            spectral_density=self.config.accel_noise_psd_m2ps3,
            block_size=3,
            order_by_dim=False,
        )
        return f, b, q

    def _gps(self, msg: MAVLink_message) -> None:
        if msg.fix_type < GPS_FIX_3D:
            return
        n, e, d = self.origin.to_ned(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1e3)
        speed = msg.vel / 100.0 if msg.vel != 65535 else 0.0
        course = math.radians(msg.cog / 100.0) if msg.cog != 65535 else 0.0
        z = np.array([n, e, d, speed * math.cos(course), speed * math.sin(course)])
        if not self.initialised:
            self._start_from(z)
            return
        self._fix, self.fix_time_us = z, msg.time_usec
        self.fix_off_m = math.hypot(z[0] - self.ekf.x[0], z[1] - self.ekf.x[1])
        if self.glitch_ned_m is not None:
            if self.time_s - self._glitch_since_s < GLITCH_MEASURED_S:
                self._glitch_offs.append(z[:3] - self.ekf.x[:3])
                self.glitch_ned_m = self._measured_glitch()
                self._fuse_velocity(z[3:])
                return
            else:
                z = np.concatenate([z[:3] - self.glitch_ned_m, z[3:]])
        if not self._passes(z, _H, self.ekf.R):
            self.gps_rejected += 1
            self.rejections_in_row += 1
            earlier = self._rejected_offs if self.rejections_in_row > 1 else []
            self._rejected_offs = [*earlier, z[:3] - self.ekf.x[:3]]
            if self.glitch_ned_m is None and (
                self.rejections_in_row >= REJECTIONS_BEFORE_RESET
                and self.time_s - self._accepted_s >= RESTART_AFTER_S
            ):
                self.resets += 1
                self._start_from(z)  # not an outlier any more: the estimate was wrong
            elif msg.time_usec > self._fused_us:  # one fix a GPS epoch, never a copy's
                self._fused_us = msg.time_usec
                self._fuse_velocity(z[3:])  # a glitch moves the fix, not its velocity
            return
        if self.glitch_ned_m is None:
            self._measure_noise(z)
        self.ekf.update(z, _h_jacobian, _hx)
        self._fused_us = msg.time_usec
        self.gps_accepted += 1
        self.rejections_in_row = 0
        self._accepted_s = self.time_s

    def _measure_noise(self, z: np.ndarray) -> None:
        """The receiver's noise, from the accepted fixes' innovations: their mean square, less
        what the estimate's own uncertainty puts in them, over the noise assumed is the
        factor (never below 1) its whole R is scaled by. Turbulence, which the IMU's
        prediction misses, widens the gate in the same way."""
        ekf, memory = self.ekf, self.config.noise_memory_fixes
        innovation = z[:2] - ekf.x[:2]
        self._innovation_m2 += (float(innovation @ innovation) / 2.0 - self._innovation_m2) / memory
        own_m2 = (ekf.P[0, 0] + ekf.P[1, 1]) / 2.0
        scale = max(1.0, (self._innovation_m2 - own_m2) / self._base_r[0, 0])
        ekf.R = self._base_r * scale

    @property
    def noise_measured(self) -> bool:
        """Enough fixes accepted for ``noise_scale`` to be the receiver's."""
        return self.gps_accepted >= self.config.noise_memory_fixes

    @property
    def noise_scale(self) -> float:
        """The receiver's noise over the noise assumed (1 or more), as measured."""
        return math.sqrt(self.ekf.R[0, 0] / self._base_r[0, 0])

    @property
    def rejected_off_m(self) -> float:
        """How far, horizontally, the fixes rejected since one last fitted lie from the
        estimate, on average."""
        if not self.rejections_in_row or not self._rejected_offs:
            return 0.0
        mean = np.mean(self._rejected_offs, axis=0)
        return math.hypot(mean[0], mean[1])

    def hold_glitch(self) -> None:
        """Take the fixes rejected since one last fitted as a glitch of the GPS, held from now
        on until ``release_glitch``, and none resetting the estimate (the IMU and the other
        drone's fixes say the estimate is right). For GLITCH_MEASURED_S the estimate
        coasts on the IMU and the fixes' velocity, and the glitch is their mean distance from
        it; then each fix less the glitch is fused."""
        held = np.zeros(3) if self.glitch_ned_m is None else self.glitch_ned_m  # grown: anew
        self._glitch_offs = [off + held for off in self._rejected_offs]
        self.glitch_ned_m = self._measured_glitch()
        self._glitch_since_s = self.time_s
        self.rejections_in_row = 0

    def release_glitch(self) -> None:
        """No glitch after all, or no more (the other drone says, pair_geometry.py): the
        estimate, made of the fixes less it, starts again from the last fix."""
        self.glitch_ned_m = None
        self.resets += 1
        self._start_from(self._fix)

    def measure_glitch(self, glitch_ne_m: np.ndarray) -> None:
        """The held glitch is ``glitch_ne_m`` across (as the other drone measures it): the
        estimate starts again from the last fix less it."""
        held = self.glitch_ned_m
        self.glitch_ned_m = np.array([*glitch_ne_m, 0.0 if held is None else held[2]])
        self._glitch_since_s = -math.inf  # measured: each fix less it is fused from now on
        self.resets += 1
        self._start_from(np.concatenate([self._fix[:3] - self.glitch_ned_m, self._fix[3:]]))

    @property
    def fix_ned_m(self) -> np.ndarray:
        """The last fix's position, as it came."""
        return self._fix[:3].copy()

    @property
    def fix_vel_ne_mps(self) -> np.ndarray:
        """The last fix's horizontal velocity."""
        return self._fix[3:].copy()

    @property
    def fix_sigma_m(self) -> float:
        """The receiver's noise on a fix, an axis horizontally, as measured."""
        return self.config.gps_pos_noise_m * self.noise_scale

    def _measured_glitch(self) -> np.ndarray:
        """The fixes' mean distance from the estimate, on each axis where it is beyond
        GLITCH_AXIS_SIGMA of the noise assumed of a fix (elsewhere 0: the estimate's own
        drift, on the IMU, would pass for a glitch; a noisier receiver's is no larger)."""
        mean = np.mean(self._glitch_offs, axis=0)
        noise = np.sqrt(np.diag(self._base_r)[:3])
        return np.where(np.abs(mean) > GLITCH_AXIS_SIGMA * noise, mean, 0.0)

    def _passes(self, z: np.ndarray, h: np.ndarray, r: np.ndarray) -> bool:
        """The Mahalanobis gate: ``z``, measured by ``h`` with noise ``r``, fits the estimate."""
        s = h @ self.ekf.P @ h.T + r
        return mahalanobis(z, h @ self.ekf.x, s) <= self.config.gate_sigma

    def _fuse_velocity(self, vel_ne_mps: np.ndarray) -> None:
        """A rejected fix's horizontal velocity, where it fits on its own."""
        r = self.ekf.R[3:, 3:]
        if self._passes(vel_ne_mps, _H_VEL, r):
            self.ekf.update(vel_ne_mps, lambda x: _H_VEL, lambda x: _H_VEL @ x, R=r)

    def _start_from(self, z: np.ndarray) -> None:
        self.ekf.x = np.append(z, 0.0)
        self.ekf.P = np.diag([*np.diag(self.ekf.R), 1.0])
        self.initialised = True
        self.rejections_in_row = 0
        self._accepted_s = self.time_s

    # --- outputs ----------------------------------------------------------------------------

    @property
    def pos_ned_m(self) -> np.ndarray:
        return self.ekf.x[:3].copy()

    @property
    def vel_ned_mps(self) -> np.ndarray:
        return self.ekf.x[3:].copy()

    @property
    def pos_sigma_m(self) -> float:
        """1-sigma horizontal position uncertainty."""
        return math.sqrt(max(self.ekf.P[0, 0], self.ekf.P[1, 1]))


def _body_to_ned(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
            [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
            [-sp, sr * cp, cr * cp],
        ]
    )


def formation_heading(estimators: list[DroneEstimator]) -> float:
    """The pair's heading: the circular mean of the drones' yaw (each yaws with the pair)."""
    yaws = [e.attitude_rad[2] for e in estimators]
    return math.atan2(sum(math.sin(y) for y in yaws), sum(math.cos(y) for y in yaws))


def frame_position(
    pos_ned_m: np.ndarray, goal_ned_m: np.ndarray, frame: str, heading_rad: float
) -> tuple[float, float, float]:
    """``pos_ned_m`` as the state's x, y, z in ``frame`` (one of FRAMES), z up:

    - ``goal-heading``: from the goal, x along the pair's heading, y to its right;
    - ``goal``: from the goal, x north, y east;
    - ``home``: from home, x north, y east (the paper-literal reading).
    """
    if frame == "home":
        return float(pos_ned_m[0]), float(pos_ned_m[1]), float(-pos_ned_m[2])
    dn, de, dd = (float(v) for v in pos_ned_m - goal_ned_m)
    if frame == "goal":
        return dn, de, -dd
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return c * dn + s * de, -s * dn + c * de, -dd


class PaperState:
    """The paper's 7-D state of one drone (§II.B.2): [d, x, y, z, dRoll, dPitch, dYaw].

    d is the distance to the goal (m); x, y, z the position (m) in ``frame`` (see
    ``frame_position``); the angle changes (rad) are since the previous decision.
    """

    def __init__(self, frame: str) -> None:
        if frame not in FRAMES:
            raise ValueError(f"frame is one of {', '.join(FRAMES)}, not {frame!r}")
        self.frame = frame
        self._previous: tuple[float, float, float] | None = None

    def sample(
        self, estimator: DroneEstimator, goal_ned_m: np.ndarray, heading_rad: float
    ) -> np.ndarray:
        pos = estimator.pos_ned_m
        attitude = estimator.attitude_rad or (0.0, 0.0, 0.0)
        previous = self._previous or attitude
        self._previous = attitude
        d = float(np.linalg.norm(pos - goal_ned_m))
        return np.array(
            [
                d,
                *frame_position(pos, goal_ned_m, self.frame, heading_rad),
                wrap_pi(attitude[0] - previous[0]),
                wrap_pi(attitude[1] - previous[1]),
                wrap_pi(attitude[2] - previous[2]),
            ],
            dtype=np.float32,
        )


MIRROR_SIGNS = np.array([1, 1, -1, 1, -1, 1, -1], dtype=np.float32)  # [d, x, y, z, dR, dP, dY]


def mirror_state(state: np.ndarray) -> np.ndarray:
    """One drone's 7-D state as seen in the pair's mirror image across its x axis (the
    heading, or north): y, the roll change and the yaw change change sign."""
    return state * MIRROR_SIGNS


class PairObservation:
    """The paper's 14-D input: the master's 7-D state, then the slave's (§II.C.1), both in
    ``frame``, turned (for ``goal-heading``) to the pair's heading.

    Sample it once per decision: the attitude changes are since the previous sample.
    """

    def __init__(self, frame: str) -> None:
        self.frame = frame
        self._states = (PaperState(frame), PaperState(frame))

    def sample(self, estimators: list[DroneEstimator], goal_ned_m: np.ndarray) -> np.ndarray:
        heading = formation_heading(estimators)
        return np.concatenate(
            [
                s.sample(e, goal_ned_m, heading)
                for s, e in zip(self._states, estimators, strict=True)
            ]
        )

    @staticmethod
    def mirror(obs: np.ndarray) -> np.ndarray:
        """The 14-D state of the pair's mirror image: the drones swap sides, so the slave's
        mirrored state comes first."""
        return np.concatenate([mirror_state(obs[7:]), mirror_state(obs[:7])])
