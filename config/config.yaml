# dualstage: the one configuration of the paper reproduction.
#
# Kalabic, Goldsmith & Di Cairano, "Extended Command Governors for Constraint
# Enforcement in Dual-Stage Processing Machines", ACC 2017 (the paper).
# SI units throughout (s, m, m/s, m/s^2). Validated against
# workflow/schemas/config.schema.yaml when the workflow is parsed and when the
# CLI loads it; the package turns it into frozen dataclasses (dualstage.config).
# Override a single value with `snakemake --config 'stroke={delta: 0.02}'` (Snakemake
# refuses dotted keys) or `dualstage ... --set stroke.delta=0.02` (the CLI takes dotted
# keys), or a whole file with `--configfile other.yaml` (keys you set are merged over these).

timing:
  Ts: 0.0356        # slow-stage controller sampling period T_s [s]; Sec. V
  M: 500            # time-scale separation M = T_s/T_f (fast stage, machining); Sec. IV-A.2, V
  N: 3              # prediction sub-steps per T_s, T_p = T_s/N; Sec. IV-A.1, V

limits:             # slow-stage constraints (10) on y, dy/dt, d2y/dt2 of each axis; Sec. V
  position: [0.0, 0.25]       # [p_min, p_max] [m]; eq. (10a)
  velocity: [-0.1, 0.1]       # [v_min, v_max] [m/s]; eq. (10b)
  acceleration: [-10.0, 10.0] # [a_min, a_max] [m/s^2]; eq. (10c)

stroke:
  delta: 0.025      # fast-stage stroke length delta [m], |y_f| <= delta; eq. (11), Sec. V
  eps: 0.0005       # reference tube tightening eps [m], |c_hat_j - c_j| <= delta - eps; eq. (20)
                    # (the paper gives no value; 2 % of delta, larger than stroke_box_margin)

plant:
  slow:             # closed-loop slow-stage servo per axis, eq. (8); the paper gives no matrices
    model: second_order         # or transfer_function (num, den), zeros_poles_gain (zeros, poles,
                                # gain) or state_space (A, B, C, D), command to position, stable,
                                # DC gain 1 (or normalize: true), relative degree >= 2; our
                                # generalisation, see docs/your-machine.md. A slow_y key (same
                                # form) gives the y axis its own model.
    natural_frequency_hz: 4.0   # omega_n / (2 pi) [Hz]; our choice, see docs/model.md "Plant model"
    damping: 0.8                # zeta [-]; our choice, see docs/model.md "Plant model"
  fast:             # fast stage per axis, eq. (9): overdamped, tracks r - y_s
    time_constant_s: 5.0e-6     # first-order time constant [s]; "much faster than T_s", Sec. III

governor:           # extended command governor, eqs. (13), (17)
  nbar: 40          # horizon: free register blocks nbar (one per T_s); Sec. V
  Q: 1.0            # Q-bar = Q * I_(nbar N), weight on x-bar - Delta r; eq. (17), Sec. V
  R: 0.01           # R-bar, weight on r(t_k+nbar) - rho; eq. (17), Sec. V

sets:               # constraint-admissible set P-tilde, eqs. (4), (5), (14)
  steady_state_margin: 0.001    # V' = {rho : p_min + m <= rho <= p_max - m} in int V [m]; eq. (5)
  intersample: hull             # 'hull': Y at intersample_points vertices per T_p interval (the instant and
                                # tangent intersections) of a polygon that contains each output's path, so
                                # the path stays in Y with no margin (2-state models; an axis of higher order
                                # uses 'tightened'), the position at the instants with a chord margin, and the
                                # stroke boxes at two points per T_p (exact); 'tightened': Y at
                                # intersample_points instants per T_p, shrunk by a model-derived bound on the
                                # excursion between them, and the boxes there, shrunk by a (T_p/q)^2/8;
                                # both: at the acceleration's left limit at block ends too (no excess on the
                                # T_f grid); 'paper': Y at the T_p instants only, as in Sec. IV-A.1, and the
                                # boxes at the T_s instants only (assumption 15). Our choice (hull): the
                                # paper's sampling overshoots v_max by 1.1 % between instants;
                                # docs/beyond-the-paper.md "Inter-sample constraints"
  intersample_points: 4         # constrained points per T_p interval (hull: >= 2); our choice: with 4 the
                                # ECG is within 0.6 % of the paper's sampling on every shipped pattern,
                                # docs/beyond-the-paper.md "Inter-sample constraints"
  max_steps: 2000               # give up the Gilbert-Tan recursion after this many T_p sub-steps

tolerances:         # chosen together; see docs/model.md "Tolerances" (solver << accept << box margin < eps)
  solver: 1.0e-9              # QP primal feasibility tolerance (normalised rows)
  verify: 1.0e-7              # a QP answer is applied only if it meets P-tilde and S_k to this [m]
  accept: 1.0e-7              # index predictor: a point fits an interval if within delta - margin + accept [m]
  stroke_box_margin: 1.0e-4   # S_k boxes are |y_s - c_j| <= delta - margin [m]; assumption (15)

simulation:
  time_limit_s: 120.0         # stop and report incomplete after this simulated time [s]
  initial_state: rest_at_first_reference   # at rest at c_hat_1 = c_1; Sec. IV-B
  machining: greedy           # 'planned': each T_s interval machines exactly the points the controller
                              # planned for it (the paper's design, Sec. IV-A.2), a planned point out of
                              # reach counts as a stroke violation; 'greedy': the next point whenever it
                              # is within delta (a position-triggered fast stage); docs/yardstick.md
  mismatch:                   # the simulated plant against the prediction model (0: identical)
    natural_frequency: 0.0    # relative error of the true omega_n (0.1: 10 % higher)
    damping: 0.0              # relative error of the true zeta
  noise:                      # Gaussian noise on the state the controller measures (std)
    position: 0.0             # [m]
    velocity: 0.0             # [m/s]
    seed: 0

robust:             # make the set robust to these bounds (0: nominal set); docs/robustness.md "Model mismatch"
  natural_frequency: 0.0      # |relative error of omega_n| the tightening covers
  damping: 0.0                # |relative error of zeta|
  noise_position: 0.0         # bound on the position measurement error [m]
  noise_velocity: 0.0         # bound on the velocity measurement error [m/s]

study:              # the mismatch and noise sweep (rule `study`)
  pattern: pcb
  controller: ecg
  natural_frequency: [-0.2, -0.1, 0.0, 0.1, 0.2]
  damping: [-0.2, 0.0, 0.2]
  noise_position: [0.0, 2.0e-5]     # std [m]; velocity noise is position noise / T_p
  robust_bound: {natural_frequency: 0.2, damping: 0.2, noise_position: 6.0e-5}   # the robust option (3 sigma)

patterns:           # named patterns; each run is {pattern} x {controller}
  paper_like:       # default: rapid variation within a few delta along a path spanning the range
    family: paper_like
    seed: 2017
    n_points: 4000
    band: 0.05                # points scatter uniformly in a band this wide around the path [m]
    path_length: 1.6          # length of the smooth centre path [m]
    margin: 0.03              # distance kept from the stage's range [m]
  pcb:              # PCB-like: component footprints (pad rows) and scattered vias
    family: pcb
    seed: 7
    n_components: 60
    margin: 0.03
  spiral:           # Archimedean spiral of holes with jitter
    family: spiral
    seed: 3
    n_points: 3000
    turns: 6
    jitter: 0.004
    margin: 0.03
  raster:           # serpentine raster of a hole array
    family: raster
    seed: 11
    rows: 24
    columns: 120
    jitter: 0.0
    margin: 0.03

  limesdr:          # LimeSDR-USB 1v4 round holes, Altium, METRIC LZ 4:4 (CC-BY-3.0, Lime Microsystems / MyriadRF)
    family: excellon
    path: data/excellon/limesdr-usb-1v4-roundholes.drl   # provenance: data/excellon/SOURCES.md
    offset: centre  # centre the holes in the stage's range, or [x, y]: where the file origin goes [m]
    order: file     # the file's order, or 'nearest' (nearest neighbour within each tool)
  a64:              # Olimex A64-OLinuXino rev. G plated holes, KiCad 5, inch decimal, routed slots (CC-BY-SA-3.0-US)
    family: excellon
    path: data/excellon/a64-olinuxino-revG-pth.drl
    slots: drill    # routed slots drilled as overlapping hits, slot_pitch tool diameters apart; or 'skip'
    slot_pitch: 0.5
  hackrf:           # Great Scott Gadgets HackRF One, old KiCad, inch TZ, implied 2.4 format (GPL-2.0-or-later)
    family: excellon
    path: data/excellon/hackrf-one.drl

controllers:        # name -> kind (a registered controller) and its parameters; runs are {pattern} x {controller}
  ecg:
    kind: ecg       # extended command governor, eqs. (15)-(18), (21)
    qp: fast        # 'fast': DAQP, set up once, warm-started; 'reference': cvxpy + Clarabel (slow)
    eq21: machined_by     # eq. (21): r at the first point not yet machined by t_k+l (the formula; default)
    deadline_s: 0.0       # a solve slower than this is discarded as late, the shifted plan applied (0: none)
    fault_fraction: 0.0   # fault injection: this fraction of solves fails (docs/robustness.md "Faults")
    fault_kind: fail      # 'fail' (solver error) or 'timeout' (missed deadline)
  mpc:
    kind: mpc       # bounded tracking-error MPC, after the paper's ref. [12]; see docs/baselines.md
    horizon: 0      # T_s steps optimised; 0 = governor.nbar, the ECG's horizon
    tracking_weight: 1.0    # q on (y - r)^2 at the T_s instants [1/m^2]; our tuning
    rate_weight: 0.01       # q_du on (u_i - u_(i-1))^2 [1/m^2]; our tuning
  ecg_eq21_interval_end:
    kind: ecg       # the same ECG, eq. (21) read as the paper's sentence: r at the first point after
    eq21: interval_end    # those machined within [t_k+l, t_k+l+1); default 'machined_by' (docs/beyond-the-paper.md)
  ecg_track:
    kind: ecg_track # beyond the paper: the ECG's plan and P-tilde, cost on the predicted positions
    tracking_weight: 1.0  # q on (y(t_k+l) - r(t_k+l))^2 [1/m^2]; our tuning (as the MPC's)
    end_weight: 0.01      # R on (r(t_k+nbar) - rho)^2 [1/m^2]; the ECG's R, eq. (17)
    rate_weight: 0.001    # q_du on (v_i - v_(i-1))^2 [1/m^2]; our tuning: the largest of 0.01, 0.003, 0.001 at
                          # which it is at or below the MPC on every pattern (docs/beyond-the-paper.md)
    eq21: interval_end    # reading of eq. (21): the paper's sentence, faster on every pattern (docs/beyond-the-paper.md)
  ecg_track_eq21_machined_by:
    kind: ecg_track # the same, eq. (21) read as the formula (the paper ECG's default)
    eq21: machined_by
  offline:
    kind: offline   # the whole pattern known in advance: LPs per axis over windows of it, checked by exact re-simulation; docs/yardstick.md
    max_rounds: 5000  # give up growing (or compressing) the schedule after this many LP solves; our choice
    compress: true  # remove and merge intervals while the LP stays feasible
    warm_start: [ecg_track, mpc]  # start from these controllers' runs (the plan is the fastest compressed one):
                    # our choice, the fastest online controllers, so the plan is never slower than either
    starts: [planned, greedy]  # which of their runs: planned machining gives a schedule of T_s intervals (it meets
                    # the same boxes and Y, so growing seldom splits it), greedy one of ticks (docs/yardstick.md)
    window: 8       # a merge is tested on an LP over this many T_s either side (exact splice); our
                    # choice, about the servo's settling time (0.3 s at 4 Hz, zeta 0.8)
  freqsplit:
    kind: freqsplit # frequency separation, the paper's ref. [9]; see docs/baselines.md
    rate: 0         # point rate [points/s]; 0 = 1/T_f, the full machining rate
    cutoff_hz: 0.5  # Butterworth low-pass cut-off for the slow stage [Hz]; our tuning
    order: 2        # filter order
  freqsplit_fastest:
    kind: freqsplit # the same, at the fastest point rate at which it completes
    rate: 0         # upper end of the search [points/s]; 0 = 1/T_f
    cutoff_hz: 0.5
    order: 2
    bisect: true    # bisection between J / (0.9 time_limit_s) and `rate`
  freqsplit_tuned:
    kind: freqsplit_tuned   # our strengthening: the point clock pauses while the next point is out of stroke,
                            # and cut-off, order and rate are tuned per pattern by closed-loop runs
    cutoffs_hz: [0.5, 1.0, 2.0]   # low-pass cut-offs tried [Hz]
    orders: [2]                   # Butterworth orders tried
    rates: 4                      # point rates tried, log-spaced from J / (0.9 time_limit_s) to 1/T_f
    derates: [0.9, 0.75]          # fractions of v_max, a_max the saturation allows (the servo overshoots it)
    pause: true                   # the pausing variant (false: the plain split, tuned)

select:            # which configured patterns and controllers the workflow runs: all, or a list of names
  patterns: all
  controllers: all

extensions:         # your own baselines; see docs/add-a-baseline.md
  controller_modules: []    # Python files that define and register a controller (one file each)
  rules: []                 # extra Snakemake rule files (.smk) the Snakefile includes
  runs: []                  # names of runs those rules write as results/runs/{pattern}/{name}

default_pattern: paper_like   # the pattern the paper's figures are drawn for
default_controller: ecg       # and the controller

reference:
  methods: [taut, lp]         # minimal-motion reference (20): taut string (exact, O(N)) and LP

sweeps: {}          # named parameter sweeps; each gives patterns, controllers and a grid or samples of
                    # dotted keys; `snakemake -j2 results/sweeps/NAME/table.csv`. Our addition (not in the
                    # paper); shipped ones in config/sweeps/, see docs/sweeps.md
