# C types for land_detector.py, which Cython compiles unchanged into the kernel (see setup.py).
cimport cython


cdef class LandDetector:
    cdef public object quiet_since_s

    cpdef void reset(self)

    cpdef bint landed(
        self, double time_s, double throttle, double throttle_floor, double climb_mps,
        double accel_d_mps2,
    )
