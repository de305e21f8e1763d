"""The ArduCopter-style cascade above the rate loop: position -> velocity -> acceleration ->
lean angles and throttle -> body-rate targets.

Gains and limits are read from CopterParams in ArduPilot's units (cm, cm/s, centidegrees) and
converted to SI once, in ``Gains``. All state is plain floats; nothing here touches JSBSim.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from math import hypot  # Python's, also when compiled (control.pxd)

from flightsim.config.copter_params import CopterParams
from mav_common.geo import wrap_pi

G_MPS2 = 9.80665
ACCEL_FILTER_HZ = 20.0  # low-pass on the measured vertical acceleration (ArduCopter's ACCZ filter)
LEASH_M = 1.0  # how far a followed (velocity-integrated) position may lead the vehicle
YAW_LEAD_LIMIT_RAD = math.radians(30.0)  # how far the yaw target may run ahead of the yaw


@dataclass(frozen=True)
class Gains:
    """CopterParams in SI units."""

    angle_max_rad: float
    hover_throttle: float
    throttle_min: float
    throttle_max: float
    pos_xy_p: float
    vel_xy_p: float
    vel_xy_i: float
    vel_xy_d: float
    vel_xy_imax_mps2: float
    pos_z_p: float
    vel_z_p: float
    acc_z_p: float  # throttle per m/s/s
    acc_z_i: float
    acc_z_imax: float  # throttle
    ang_p: tuple[float, float, float]
    rate_max_rps: tuple[float, float, float]  # inf where the parameter is 0
    speed_xy_mps: float
    speed_up_mps: float
    speed_dn_mps: float
    accel_xy_mps2: float
    lean_accel_max_mps2: float  # the horizontal acceleration ANGLE_MAX gives

    @classmethod
    def from_params(cls, p: CopterParams) -> Gains:
        def rate_max(deg_s: float) -> float:
            return math.radians(deg_s) if deg_s > 0 else math.inf

        return cls(
            angle_max_rad=math.radians(p.ANGLE_MAX / 100.0),
            hover_throttle=p.MOT_THST_HOVER,
            throttle_min=p.MOT_SPIN_MIN,
            throttle_max=p.MOT_SPIN_MAX,
            pos_xy_p=p.PSC_POSXY_P,
            vel_xy_p=p.PSC_VELXY_P,
            vel_xy_i=p.PSC_VELXY_I,
            vel_xy_d=p.PSC_VELXY_D,
            vel_xy_imax_mps2=p.PSC_VELXY_IMAX / 100.0,
            pos_z_p=p.PSC_POSZ_P,
            vel_z_p=p.PSC_VELZ_P,
            # ArduCopter scales the acceleration PID's output (in cm/s/s) by 0.001 to throttle.
            acc_z_p=p.PSC_ACCZ_P * 0.1,
            acc_z_i=p.PSC_ACCZ_I * 0.1,
            acc_z_imax=p.PSC_ACCZ_IMAX * 0.001,
            ang_p=(p.ATC_ANG_RLL_P, p.ATC_ANG_PIT_P, p.ATC_ANG_YAW_P),
            rate_max_rps=(
                rate_max(p.ATC_RATE_R_MAX),
                rate_max(p.ATC_RATE_P_MAX),
                rate_max(p.ATC_RATE_Y_MAX),
            ),
            speed_xy_mps=p.WPNAV_SPEED / 100.0,
            speed_up_mps=p.WPNAV_SPEED_UP / 100.0,
            speed_dn_mps=p.WPNAV_SPEED_DN / 100.0,
            accel_xy_mps2=p.WPNAV_ACCEL / 100.0,
            lean_accel_max_mps2=G_MPS2 * math.tan(math.radians(p.ANGLE_MAX / 100.0)),
        )


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class PositionController:
    """Horizontal and vertical position/velocity control (ArduCopter's AC_PosControl)."""

    def __init__(self, gains: Gains) -> None:
        self.gains = gains
        self.reset((0.0, 0.0, 0.0))

    def reset(self, vel_ned_mps: tuple[float, float, float]) -> None:
        """Start from the current velocity with empty integrators."""
        self.vel_cmd_ne = [vel_ned_mps[0], vel_ned_mps[1]]
        self.i_ne = [0.0, 0.0]
        self.prev_err_ne: tuple[float, float] | None = None
        self.follow_ne: list[float] | None = None
        self.follow_d: float | None = None
        self.i_throttle = 0.0
        self.accel_d_filt = 0.0

    def update_xy(
        self,
        dt_s: float,
        pos_ne_m: tuple[float, float],
        vel_ne_mps: tuple[float, float],
        pos_target_ne_m: tuple[float, float] | None,
        vel_target_n_mps: float,
        vel_target_e_mps: float,
    ) -> tuple[float, float]:
        """Acceleration target (m/s/s, north and east).

        With a position target, its error sets the velocity (up to WPNAV_SPEED). Without one,
        the shaped velocity target is integrated into a moving position that the vehicle
        follows, so that a velocity command neither drifts nor loses distance.
        """
        g = self.gains
        if pos_target_ne_m is None:
            ff_n, ff_e = self._shape_xy(vel_target_n_mps, vel_target_e_mps, dt_s)
            cmd_n, cmd_e = self.vel_cmd_ne
            if self.follow_ne is None:
                self.follow_ne = [pos_ne_m[0], pos_ne_m[1]]
            self.follow_ne[0] += cmd_n * dt_s
            self.follow_ne[1] += cmd_e * dt_s
            err_pn = self.follow_ne[0] - pos_ne_m[0]
            err_pe = self.follow_ne[1] - pos_ne_m[1]
            lag = hypot(err_pn, err_pe)
            if lag > LEASH_M:
                err_pn *= LEASH_M / lag
                err_pe *= LEASH_M / lag
                self.follow_ne = [pos_ne_m[0] + err_pn, pos_ne_m[1] + err_pe]
            vel_n = cmd_n + g.pos_xy_p * err_pn
            vel_e = cmd_e + g.pos_xy_p * err_pe
        else:
            self.follow_ne = None
            vn_t, ve_t = vel_target_n_mps, vel_target_e_mps
            vn_t += g.pos_xy_p * (pos_target_ne_m[0] - pos_ne_m[0])
            ve_t += g.pos_xy_p * (pos_target_ne_m[1] - pos_ne_m[1])
            speed = hypot(vn_t, ve_t)
            if speed > g.speed_xy_mps:
                vn_t *= g.speed_xy_mps / speed
                ve_t *= g.speed_xy_mps / speed
            ff_n, ff_e = self._shape_xy(vn_t, ve_t, dt_s)
            vel_n, vel_e = self.vel_cmd_ne
        err_n = vel_n - vel_ne_mps[0]
        err_e = vel_e - vel_ne_mps[1]
        d_n = d_e = 0.0
        if self.prev_err_ne is not None:
            d_n = (err_n - self.prev_err_ne[0]) / dt_s
            d_e = (err_e - self.prev_err_ne[1]) / dt_s
        self.prev_err_ne = (err_n, err_e)
        self.i_ne[0] += g.vel_xy_i * err_n * dt_s
        self.i_ne[1] += g.vel_xy_i * err_e * dt_s
        i_mag = hypot(*self.i_ne)
        if i_mag > g.vel_xy_imax_mps2:
            self.i_ne[0] *= g.vel_xy_imax_mps2 / i_mag
            self.i_ne[1] *= g.vel_xy_imax_mps2 / i_mag
        an = ff_n + g.vel_xy_p * err_n + self.i_ne[0] + g.vel_xy_d * d_n
        ae = ff_e + g.vel_xy_p * err_e + self.i_ne[1] + g.vel_xy_d * d_e
        a_max = g.lean_accel_max_mps2
        a_mag = hypot(an, ae)
        if a_mag > a_max:
            an *= a_max / a_mag
            ae *= a_max / a_mag
        return an, ae

    def _shape_xy(
        self, vn_target_mps: float, ve_target_mps: float, dt_s: float
    ) -> tuple[float, float]:
        """Move the velocity command toward the target at WPNAV_ACCEL at most; returns the
        command's acceleration (the feed-forward)."""
        cmd = self.vel_cmd_ne
        dvn = vn_target_mps - cmd[0]
        dve = ve_target_mps - cmd[1]
        dv = hypot(dvn, dve)
        step = self.gains.accel_xy_mps2 * dt_s
        if dv > step:
            dvn *= step / dv
            dve *= step / dv
        cmd[0] += dvn
        cmd[1] += dve
        return dvn / dt_s, dve / dt_s

    def update_z(
        self,
        dt_s: float,
        pos_d_m: float,
        vel_d_mps: float,
        accel_d_mps2: float,
        pos_target_d_m: float | None,
        vel_target_d_mps: float,
        tilt_cos: float,
    ) -> float:
        """Collective throttle (0..1)."""
        g = self.gains
        vd_t = vel_target_d_mps
        if pos_target_d_m is None:
            # Follow the integrated velocity target, as horizontally.
            if self.follow_d is None:
                self.follow_d = pos_d_m
            self.follow_d = _clip(
                self.follow_d + vel_target_d_mps * dt_s, pos_d_m - LEASH_M, pos_d_m + LEASH_M
            )
            vd_t += g.pos_z_p * (self.follow_d - pos_d_m)
        else:
            self.follow_d = None
            vd_t += g.pos_z_p * (pos_target_d_m - pos_d_m)
        vd_t = _clip(vd_t, -g.speed_up_mps, g.speed_dn_mps)
        alpha = dt_s / (dt_s + 1.0 / (2.0 * math.pi * ACCEL_FILTER_HZ))
        self.accel_d_filt += alpha * (accel_d_mps2 - self.accel_d_filt)
        accel_up_target = -g.vel_z_p * (vd_t - vel_d_mps)
        err_up = accel_up_target - (-self.accel_d_filt)
        self.i_throttle = _clip(
            self.i_throttle + g.acc_z_i * err_up * dt_s, -g.acc_z_imax, g.acc_z_imax
        )
        throttle = g.hover_throttle + g.acc_z_p * err_up + self.i_throttle
        throttle /= max(tilt_cos, 0.5)
        return _clip(throttle, g.throttle_min, g.throttle_max)


def lean_angles(
    accel_ne_mps2: tuple[float, float], yaw_rad: float, angle_max_rad: float
) -> tuple[float, float]:
    """Roll and pitch (rad) that tilt the thrust to give the horizontal acceleration."""
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    a_fwd = accel_ne_mps2[0] * cy + accel_ne_mps2[1] * sy
    a_right = -accel_ne_mps2[0] * sy + accel_ne_mps2[1] * cy
    pitch = _clip(math.atan(-a_fwd / G_MPS2), -angle_max_rad, angle_max_rad)
    roll = _clip(math.atan(a_right * math.cos(pitch) / G_MPS2), -angle_max_rad, angle_max_rad)
    return roll, pitch


class AttitudeController:
    """Angle errors -> body-rate targets (ArduCopter's AC_AttitudeControl, Euler form)."""

    def __init__(self, gains: Gains) -> None:
        self.gains = gains
        self.yaw_target_rad = 0.0

    def reset(self, yaw_rad: float) -> None:
        self.yaw_target_rad = yaw_rad

    def update(
        self,
        dt_s: float,
        attitude_rad: tuple[float, float, float],
        roll_target_rad: float,
        pitch_target_rad: float,
        yaw_rate_target_rps: float,
        yaw_target_rad: float | None,
    ) -> tuple[float, float, float]:
        """Body rates (p, q, r) in rad/s."""
        g = self.gains
        roll, pitch, yaw = attitude_rad
        if yaw_target_rad is not None:
            self.yaw_target_rad = yaw_target_rad
        else:
            self.yaw_target_rad = wrap_pi(self.yaw_target_rad + yaw_rate_target_rps * dt_s)
        yaw_err = _clip(wrap_pi(self.yaw_target_rad - yaw), -YAW_LEAD_LIMIT_RAD, YAW_LEAD_LIMIT_RAD)
        self.yaw_target_rad = wrap_pi(yaw + yaw_err)
        roll_dot = g.ang_p[0] * (roll_target_rad - roll)
        pitch_dot = g.ang_p[1] * (pitch_target_rad - pitch)
        yaw_dot = yaw_rate_target_rps + g.ang_p[2] * yaw_err
        # Euler-angle rates to body rates.
        sr, cr = math.sin(roll), math.cos(roll)
        sp, cp = math.sin(pitch), math.cos(pitch)
        p = roll_dot - sp * yaw_dot
        q = cr * pitch_dot + sr * cp * yaw_dot
        r = -sr * pitch_dot + cr * cp * yaw_dot
        m = g.rate_max_rps
        return _clip(p, -m[0], m[0]), _clip(q, -m[1], m[1]), _clip(r, -m[2], m[2])
