# C types for sensors.py, which Cython compiles unchanged into the kernel (see setup.py).
cimport cython


cdef class Gps:
    cdef public object config, origin, _noise

    @cython.locals(z=list, n=double, e=double, d=double, vn=double, ve=double, vd=double, s=double)
    cpdef sample(self, double time_s, object truth)


cdef class Imu:
    cdef public object config
    cdef public tuple accel_bias_mps2, gyro_bias_rps
    cdef public object _noise

    @cython.locals(z=list, f=tuple, w=tuple, ab=tuple, gb=tuple, an=double, gn=double)
    cpdef sample(self, double time_s, object truth)


cdef class Ahrs:
    cdef public object config, _noise

    @cython.locals(s=double, z=list)
    cpdef sample(self, double time_s, object truth)
