"""dualstage: constraint-enforcing motion splitting for dual-stage machines.

A reproduction of Kalabic, Goldsmith & Di Cairano, "Extended Command Governors
for Constraint Enforcement in Dual-Stage Processing Machines" (ACC 2017), as a
reusable package: patterns, the minimal-motion slow-stage reference, the
constraint-admissible set, the extended command governor and baselines.
"""

import os

# The dense problems here are small (sets of ~1000 rows, QPs of ~40 variables, fits of a few
# states): several BLAS threads make them slower, by 2x and more on a busy 2-core machine, and
# workflow jobs already run side by side. One thread, unless the caller chose otherwise; this
# acts only when dualstage is imported before numpy (the CLI, the workflow, the tests).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

__version__ = "0.1.0"
