# The paper's fixed-gain (linear) PI: its best linear model (section III.A, eq. 6),
#   y[k+1] = 0.9656 y[k] + 0.0284 u[k]   (a1 = -0.9656, b1 = 0.0284),
# with the same poles lambda1 = lambda2 = 0.8.  A single a1 coefficient means
# no sqrt(y) term: the gains are the same at every force.
#
# Units: the paper normalised its data before fitting (eqs. 1-2), so
#   y = (F - F_min) / (F_max - F_min),  F_min = 295 gf = 2.89296175 N (preload),
#                                       F_max = 1200 gf = 11.76798 N,
#   u = (I - I_min) / (I_max - I_min),  I_min = 0 A, I_max = 0.4 A,
# i.e. force_offset = F_min, force_scale = F_max - F_min = 8.87501825 N,
# current_offset = 0 A, current_scale = 0.4 A, input = current (u = I, not I^2).
# Model steady state: 0.4 A -> y = 0.826 -> 10.22 N.
# Gains (normalised units): kp = (0.9656 - 0.64) / 0.0284 = 11.46,
# kI = 0.04 / 0.0284 = 1.408, both > 0 over the whole 2.9-11.8 N range.
/**/controller:  # any namespace (-r __ns:=/left_wire); "controller:" matches only /controller
  ros__parameters:
    model:
      kind: tvp
      b1: 0.0284
      a1: [-0.9656]
      force_offset: 2.89296175
      force_scale: 8.87501825
      current_offset: 0.0
      current_scale: 0.4
      input: current
    poles: [0.8, 0.8]
    current_limits: [0.0, 0.4]
    reference_limits: [0.0, 12.0]
    force_timeout: 0.5
    error_deadband: 0.0
    feedforward: false
