# Sweep (a): the fast stage's stroke delta from 10 to 40 mm, ECG against MPC, on the paper-like
# pattern and a real board (HackRF One's drill file). delta does not enter the admissible set
# (eqs. 4, 5, 14): the sweep builds one set per controller horizon (2 sets) for its 28 runs.
#
#   snakemake -j2 results/sweeps/delta/table.csv --configfile config/sweeps/delta.yaml
sweeps:
  delta:
    patterns: [paper_like, hackrf]
    controllers: [ecg, mpc]
    grid:
      stroke.delta: [0.010, 0.015, 0.020, 0.025, 0.030, 0.035, 0.040]   # [m]; eps stays 0.5 mm (eq. 20)
