# A machine whose axes differ: use with `dualstage ... --config config/examples/resonant_stage.yaml`
# (merged over config/config.yaml; only the plant changes).
#
# Each axis has its own admissible set (`dualstage sets --axis x|y`; the workflow builds
# results/sets/nbar{n}_x.npz and _y.npz), and the controllers and the simulator use each axis's
# model. The x axis's inter-sample margins come from the admitted-states bound
# (dualstage.sets.admitted_margins): the local vertex bound leaves no room for its acceleration.
#
# x axis: the 4 Hz, zeta 0.8 closed-loop servo of the default configuration, in series with a
# lightly damped structural mode at 25 Hz, zeta 0.05 (the upper axis carrying the lower one):
#   G_x(s) = w1^2 w2^2 / ((s^2 + 2 zeta1 w1 s + w1^2) (s^2 + 2 zeta2 w2 s + w2^2)),
# fourth order, relative degree 4 (no acceleration feedthrough), DC gain 1.
# y axis: a lighter, faster second-order servo (6 Hz, zeta 0.7). Both are our choices, for
# illustration; see docs/your-machine.md for writing your own or fitting one to a measured response.

plant:
  slow:
    model: zeros_poles_gain
    zeros: []
    poles:                                          # [rad/s]; a pair [re, im] is re +- j im
      - [-20.106192982974676, 15.079644737231003]   # 4 Hz, zeta 0.8: -zeta w1 +- j w1 sqrt(1 - zeta^2)
      - [-7.853981633974484, 156.88316026653908]    # 25 Hz, zeta 0.05
    gain: 15585454.565440388                        # w1^2 w2^2 [rad^4/s^4]: DC gain 1
  slow_y:
    model: second_order
    natural_frequency_hz: 6.0
    damping: 0.7

controllers:  # the plain frequency split as set for this machine (docs/your-machine.md "Every controller on the example")
  freqsplit:
    rate: 12.0      # points/s: the pcb pattern completes (bisection: 12.4 at most); no rate completes paper_like
    derate: 0.75    # the saturation allows 75 % of v_max, a_max: at 100 % the servo's overshoot exceeds v_max
  freqsplit_fastest:
    derate: 0.75

select:       # the comparison on two patterns (the sets of a fourth-order axis take minutes; add more as you like)
  patterns: [paper_like, pcb]

study:        # the mismatch sweep, per mode (dualstage.plant.perturbed; docs/robustness.md)
  natural_frequency: [-0.1, -0.05, 0.0, 0.05, 0.1]
  # the robust set for +-5 % on every mode's frequency (an identified mode's frequency is known to about 1 %,
  # a payload shifts it by a few %) and +-20 % on its damping (known to 10-20 %); +-20 % on the 25 Hz mode's
  # frequency leaves no acceleration: its robust margin alone is 12 m/s^2 of the 10 m/s^2 limit
  robust_bound: {natural_frequency: 0.05, damping: 0.2, noise_position: 6.0e-5}
