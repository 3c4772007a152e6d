# Sweep (c): the slow stage's closed-loop natural frequency omega_n / 2 pi from 2 to 10 Hz (eq. 8;
# damping stays 0.8), ECG against MPC on the paper-like pattern. The servo enters the admissible
# set: one set per frequency and controller horizon (2 x 5 = 10 sets) for 10 runs.
#
#   snakemake -j2 results/sweeps/servo/table.csv --configfile config/sweeps/servo.yaml
sweeps:
  servo:
    patterns: [paper_like]
    controllers: [ecg, mpc]
    grid:
      plant.slow.natural_frequency_hz: [2.0, 4.0, 6.0, 8.0, 10.0]   # [Hz]
