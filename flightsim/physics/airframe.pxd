# C types for airframe.py, which Cython compiles unchanged into the kernel (see setup.py).
cimport cython
from libc cimport math


cdef class Airframe:
    cdef public object fdm
    cdef public bint driven
    cdef double _lat0_rad, _lon0_rad, _east_m_per_rad, _alt0_m, _attach_z_m
    # JSBSim's bound property accessors
    cdef object _lat, _lon, _alt, _vn, _ve, _vd, _phi, _theta, _psi, _p, _q, _r
    cdef object _nx, _ny, _nz, _wn, _we, _wd
    cdef object _set_armed, _set_throttle, _set_reset
    cdef tuple _set_rates, _set_force, _set_gust

    cpdef command(
        self, bint armed, double throttle, tuple rate_targets_frd_rps, bint reset_integrators,
    )

    @cython.locals(mag=double)
    cpdef apply_force_ned(self, double fn, double fe, double fd)

    cpdef set_gust(self, double gn_mps, double ge_mps, double gd_mps)

    cpdef tuple position_ned_m(self)

    @cython.locals(
        pn=double, pe=double, pd=double, phi=double, theta=double, psi=double, z=double,
        cphi=double, sphi=double, cth=double, sth=double, cpsi=double, spsi=double,
        vn=double, ve=double, vd=double,
    )
    cpdef tuple attach_point(self, tuple offset_ned_m, object state=*)

    @cython.locals(g=double)
    cpdef state(self)
