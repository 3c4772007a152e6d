"""dualstage: constraint-enforcing motion splitting for dual-stage machines.

A reproduction of Kalabic, Goldsmith & Di Cairano, "Extended Command Governors
for Constraint Enforcement in Dual-Stage Processing Machines" (ACC 2017), as a
reusable package: patterns, the minimal-motion slow-stage reference, the
constraint-admissible set, the extended command governor and baselines.
"""

__version__ = "0.1.0"
