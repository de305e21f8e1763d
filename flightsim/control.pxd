# C types for control.py, which Cython compiles unchanged into the kernel (see setup.py).
# libc's math stands in for Python's, bit for bit, except hypot, which control.py imports
# from Python by name.
cimport cython
from libc cimport math


cdef double _clip(double x, double lo, double hi)


cdef class PositionController:
    cdef public object gains
    cdef public list vel_cmd_ne, i_ne
    cdef public object prev_err_ne, follow_ne, follow_d
    cdef public double i_throttle, accel_d_filt

    @cython.locals(
        cmd_n=double, cmd_e=double, err_pn=double, err_pe=double, lag=double, vel_n=double,
        vel_e=double, vn_t=double, ve_t=double, speed=double, ff_n=double, ff_e=double,
        err_n=double, err_e=double, d_n=double, d_e=double, i_mag=double, an=double, ae=double,
        a_max=double,
    )
    cpdef tuple update_xy(
        self, double dt_s, tuple pos_ne_m, tuple vel_ne_mps, object pos_target_ne_m,
        double vel_target_n_mps, double vel_target_e_mps,
    )

    @cython.locals(dvn=double, dve=double, dv=double, step=double, cmd=list)
    cdef tuple _shape_xy(self, double vn_target_mps, double ve_target_mps, double dt_s)

    @cython.locals(
        vd_t=double, alpha=double, accel_up_target=double, err_up=double, throttle=double,
    )
    cpdef double update_z(
        self, double dt_s, double pos_d_m, double vel_d_mps, double accel_d_mps2,
        object pos_target_d_m, double vel_target_d_mps, double tilt_cos,
    )


@cython.locals(cy=double, sy=double, a_fwd=double, a_right=double, pitch=double, roll=double)
cpdef tuple lean_angles(tuple accel_ne_mps2, double yaw_rad, double angle_max_rad)


cdef class AttitudeController:
    cdef public object gains
    cdef public double yaw_target_rad

    @cython.locals(
        roll=double, pitch=double, yaw=double, yaw_err=double, roll_dot=double,
        pitch_dot=double, yaw_dot=double, sr=double, cr=double, sp=double, cp=double, p=double,
        q=double, r=double, m=tuple,
    )
    cpdef tuple update(
        self, double dt_s, tuple attitude_rad, double roll_target_rad, double pitch_target_rad,
        double yaw_rate_target_rps, object yaw_target_rad,
    )
