# The small workflow .ci/run runs twice, through profiles/slurm and locally, and compares: 2 patterns
# x 4 controllers = 8 runs, on short patterns of the paper's family (seconds a run; the pcb family's
# few hundred holes take a minute with the MPC), and four governors that share one admissible set
# (nbar 40; the MPC would need a second). Our choice, to keep CI's SLURM step to a few minutes.
patterns:
  paper_like: {n_points: 200, path_length: 0.3}
  paper_like_b: {family: paper_like, seed: 1, n_points: 200, band: 0.05, path_length: 0.3, margin: 0.03}
select:
  patterns: [paper_like, paper_like_b]
  controllers: [ecg, ecg_eq21_interval_end, ecg_track, ecg_track_eq21_machined_by]
