# C types for control.py, which Cython compiles unchanged into the kernel (see setup.py).
# libc's math stands in for Python's, bit for bit, except hypot, which control.py imports
# from Python by name.
cimport cython
from libc cimport math


cdef class Gains:
    cdef readonly double angle_max_rad, hover_throttle, throttle_min, throttle_max
    cdef readonly double pos_xy_p, vel_xy_p, vel_xy_i, vel_xy_d, vel_xy_imax_mps2
    cdef readonly double pos_z_p, vel_z_p, acc_z_p, acc_z_i, acc_z_imax
    cdef readonly tuple ang_p, rate_max_rps
    cdef readonly double speed_xy_mps, speed_up_mps, speed_dn_mps, accel_xy_mps2
    cdef readonly double lean_accel_max_mps2


cdef double _clip(double x, double lo, double hi)


cdef class PositionController:
    cdef public Gains gains
    cdef public list vel_cmd_ne, i_ne
    cdef public object prev_err_ne, follow_ne, follow_d
    cdef public double i_throttle, accel_d_filt

    @cython.locals(
        cmd_n=double, cmd_e=double, err_pn=double, err_pe=double, lag=double, vel_n=double,
        vel_e=double, vn_t=double, ve_t=double, speed=double, ff_n=double, ff_e=double,
        err_n=double, err_e=double, d_n=double, d_e=double, i_mag=double, an=double, ae=double,
        a_max=double, g=Gains,
    )
    cpdef (double, double) update_xy(
        self, double dt_s, tuple pos_ne_m, tuple vel_ne_mps, object pos_target_ne_m,
        double vel_target_n_mps, double vel_target_e_mps,
    )

    @cython.locals(dvn=double, dve=double, dv=double, step=double, cmd=list)
    cdef (double, double) _shape_xy(self, double vn_target_mps, double ve_target_mps, double dt_s)

    @cython.locals(
        vd_t=double, alpha=double, accel_up_target=double, err_up=double, throttle=double,
        g=Gains,
    )
    cpdef double update_z(
        self, double dt_s, double pos_d_m, double vel_d_mps, double accel_d_mps2,
        object pos_target_d_m, double vel_target_d_mps, double tilt_cos,
    )


@cython.locals(cy=double, sy=double, a_fwd=double, a_right=double, pitch=double, roll=double)
cpdef (double, double) lean_angles(tuple accel_ne_mps2, double yaw_rad, double angle_max_rad)


cdef class AttitudeController:
    cdef public Gains gains
    cdef public double yaw_target_rad

    @cython.locals(
        roll=double, pitch=double, yaw=double, yaw_err=double, roll_dot=double,
        pitch_dot=double, yaw_dot=double, sr=double, cr=double, sp=double, cp=double, p=double,
        q=double, r=double, m=tuple, g=Gains,
    )
    cpdef tuple update(
        self, double dt_s, tuple attitude_rad, double roll_target_rad, double pitch_target_rad,
        double yaw_rate_target_rps, object yaw_target_rad,
    )
