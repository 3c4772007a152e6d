# Sweep (b): the ECG's horizon nbar (free register blocks, Sec. V) against the prediction sub-steps
# N = T_s / T_p (Sec. IV-A.1): machining time, controller step time and admissible-set time, i.e.
# how the cost grows with the horizon. Every (nbar, N) is its own set: 20 sets for 20 runs.
#
#   snakemake -j2 results/sweeps/horizon/table.csv --configfile config/sweeps/horizon.yaml
sweeps:
  horizon:
    patterns: [paper_like]
    controllers: [ecg]
    grid:
      governor.nbar: [5, 10, 20, 40, 80]
      timing.N: [1, 2, 3, 5]
      # one value, for this sweep's points only: at N = 1 (T_p = T_s) the hull imposes the position at the
      # T_p instants with the chord margin a_max T_p^2 / 8 = 1.58 mm, and V' (eq. 5) must lie inside it
      sets.steady_state_margin: [0.002]
