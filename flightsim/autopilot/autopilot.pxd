# C types for autopilot.py, which Cython compiles unchanged into the kernel (see setup.py).
cimport cython
from libc cimport math

from flightsim.autopilot.control cimport AttitudeController, Gains, PositionController, lean_angles
from flightsim.autopilot.land_detector cimport LandDetector


cdef class Autopilot:
    cdef public object params
    cdef public Gains gains
    cdef public PositionController pos_ctrl
    cdef public AttitudeController att_ctrl
    cdef public object mode, guided
    cdef public bint armed, landed, landing
    cdef public tuple pos_target_ned_m, vel_target_ned_mps
    cdef public object yaw_target_rad
    cdef public double yaw_rate_target_rps, last_velocity_target_s, throttle, time_s
    cdef public object landed_since_s
    cdef public LandDetector land_detector
    cdef public int gps_fix_type
    cdef public object arming
    cdef public object nav, speed_xy_mps, rtl, mission, battery
    cdef public list messages
    cdef public object failsafes, land_pause_until_s, ekf_gps

    @cython.locals(
        pn=double, pe=double, pd=double, vn=double, ve=double, vd=double, roll=double,
        pitch=double, yaw=double, roll_t=double, pitch_t=double, sr=double, cr=double,
        sp=double, cp=double, accel_d=double, f=tuple, vel_t=tuple,
    )
    cpdef update(
        self, double time_s, double dt_s, object nav, object attitude, int fix_type,
        object battery=*,
    )

    cdef _targets(self, double time_s, object nav)

    cdef void _use_speed(self, object speed_mps)

    cdef void _detect_landing(self, double time_s, object nav, double accel_d)
