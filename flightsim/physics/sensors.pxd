# C types for sensors.py, which Cython compiles unchanged into the kernel (see setup.py).
cimport cython


cdef class GaussianBlocks:
    cdef object _rng
    cdef int _width, _block_rows, _next
    cdef list _block

    cpdef list row(self)


cdef class Gps:
    cdef public object config, origin
    cdef public GaussianBlocks _noise
    cdef public bint enabled
    cdef public tuple glitch

    @cython.locals(
        z=list, n=double, e=double, d=double, vn=double, ve=double, vd=double, s=double, g=tuple,
    )
    cpdef sample(self, double time_s, object truth)


cdef class Imu:
    cdef public object config
    cdef public tuple accel_bias_mps2, gyro_bias_rps
    cdef public GaussianBlocks _noise

    @cython.locals(
        z=list, f=tuple, w=tuple, ab=tuple, gb=tuple, an=double, gn=double, accel=tuple,
        gyro=tuple,
    )
    cpdef sample(self, double time_s, object truth)


cdef class Ahrs:
    cdef public object config
    cdef public GaussianBlocks _noise

    @cython.locals(s=double, z=list, roll=double, pitch=double, yaw=double)
    cpdef sample(self, double time_s, object truth)
