# C types for contacts.py, which Cython compiles unchanged into the kernel (see setup.py).
cimport cython


cdef class TouchSensor:
    cdef public object config
    cdef public double gear_height_m
    cdef public list airborne
    cdef public frozenset active

    @cython.locals(now=dict, i=int, j=int, d=double, height=double)
    cpdef list check(self, double time_s, list drones_ned_m, tuple payload_ned_m)
