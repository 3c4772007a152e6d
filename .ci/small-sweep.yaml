# The small sweep .ci/run runs twice, through profiles/slurm and locally, and compares: 2 patterns x
# 2 controllers x 2 strokes = 8 runs, on short patterns of the paper's family (seconds a run). The
# stroke delta does not enter the admissible set (eqs. 4, 5, 14), and the two governors share one
# horizon, so the sweep needs one set (nbar 40). Our choice, to keep CI's SLURM step to a few minutes.
patterns:
  paper_like: {n_points: 200, path_length: 0.3}
  paper_like_b: {family: paper_like, seed: 1, n_points: 200, band: 0.05, path_length: 0.3, margin: 0.03}
sweeps:
  ci:
    patterns: [paper_like, paper_like_b]
    controllers: [ecg, ecg_track]
    grid:
      stroke.delta: [0.02, 0.025]   # [m]
