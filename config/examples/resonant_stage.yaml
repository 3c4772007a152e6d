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
