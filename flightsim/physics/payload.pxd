# C types for payload.py, which Cython compiles unchanged into the kernel (see setup.py).
# libc's math stands in for Python's, bit for bit, except hypot, which payload.py imports
# from Python by name.
cimport cython
from libc cimport math


cdef class Payload:
    cdef public object config
    cdef public list pos_ned_m, vel_ned_mps
    cdef public bint attached, lifted, set_down, cut1, cut2
    cdef public tuple tension_n, force_on_drone_ned_n

    @cython.locals(
        substeps=int, h=double, mass=double, drag=double, weight_n=double, limit_n=double,
        length_m=double, stiffness=double, damping=double, sum_t1=double, sum_t2=double,
        t1=double, t2=double, un1=double, ue1=double, ud1=double, un2=double, ue2=double,
        ud2=double, impact_mps=double, air_n=double, air_e=double, air_d=double, vn=double,
        ve=double, vd=double, p=list, v=list,
    )
    cpdef step(self, double dt_s, tuple ends, tuple air_ned_mps)

    cpdef object cut(self, int tether)

    @cython.locals(speed=double, slow=double, p=list, v=list)
    cdef void _ground_contact(self, double h)


@cython.locals(
    en=double, ee=double, ed=double, evn=double, eve=double, evd=double, rn=double, re=double,
    rd=double, length=double, stretch=double, un=double, ue=double, ud=double, rate=double,
    tension=double,
)
cdef (double, double, double, double) _tether(
    list p, list v, tuple end, double length_m, double stiffness_n_per_m,
    double damping_n_s_per_m,
)
