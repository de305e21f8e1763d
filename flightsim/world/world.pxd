# C types for world.py, which Cython compiles unchanged into the kernel (see setup.py).
cimport cython
from libc cimport math

from flightsim.physics.airframe cimport Airframe
from flightsim.autopilot.autopilot cimport Autopilot
from flightsim.physics.payload cimport Payload
from flightsim.physics.contacts cimport TouchSensor
from flightsim.physics.sensors cimport Ahrs, Gps, Imu


cdef class Vehicle:
    cdef public int index
    cdef public tuple offset_ned_m
    cdef public object origin, params, battery, sim, _wind
    cdef public tuple wind_ne_mps
    cdef public double turbulence_w20_mps
    cdef public bint calm
    cdef public Airframe airframe
    cdef public Autopilot autopilot
    cdef public Gps gps
    cdef public Imu imu
    cdef public Ahrs ahrs
    cdef public object gps_sample, imu_sample, attitude

    cpdef tuple to_world(self, tuple local_ned_m)


cdef class World:
    cdef public object config, seed, _truth_log, turbulence
    cdef public TouchSensor touch
    cdef public double dt_s, _ap_dt_s, _battery_dt_s, heading_rad, time_s
    cdef public int _imu_every, _gps_every, _ap_every, _contact_every, _battery_every
    cdef public int _log_every, _gust_every
    cdef public long step_count, _logged_step
    cdef public tuple _due
    cdef public list vehicles, events, _runs, _tether_ends, _states
    cdef public Payload payload
    cdef public bint _calm, _states_fresh, _turbulent

    @cython.locals(v=Vehicle)
    cpdef tuple world_position_ned_m(self, int index)

    @cython.locals(
        payload=Payload, a1=Airframe, a2=Airframe, o1=tuple, o2=tuple, f1=tuple, f2=tuple,
        s1=object, s2=object,
    )
    cpdef step(self)

    @cython.locals(
        v=Vehicle, t=double, ap_dt_s=double, armed=bint, throttle=double, rates=tuple, reset=bint,
    )
    cpdef _sample(self, long k)
