"""What the simulator and both companions share: errors, config, tlogs, geodesy, MAVLink ids
and frames, the radio link's key and signing. It imports no simulator and no learning stack."""

import os

# The project's matrices are tiny (EKF 6x6, MLP 64 wide): BLAS and OpenMP thread pools cost
# more than they give, and beside torch's OpenMP runtime they can stall a 5x5 inverse for
# milliseconds. One thread each, unless the user says otherwise; this must run before numpy
# loads, so every package of the project imports this one first.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
