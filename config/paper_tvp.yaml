# The paper's gain-scheduled controller: its TVP model (section III.B, eq. 9),
#   y[k+1] = -a1(chi) y[k] + b1 u[k],  a1(chi) = -0.9665 - 3e-4 chi,  chi = sqrt(y),
#   b1 = 1.64e-4,  poles lambda1 = lambda2 = 0.8 (section IV).
#
# Units: the paper does not state them.  Its TVP numbers are not normalised:
# they fit y in grams-force and u = I^2 with I in mA (the model's steady
# state at 400 mA is then about 1118 gf; with u = I it would be about 2 gf).
# This file removes the 295 gf preload first, as the paper's eq. (1) does
# for its data, so that the model at 0 A sits at the preload:
#   y = (F - 2.89296175 N) / 9.80665e-3 N/gf        (gf above the preload)
#   u = (I / 1e-3 A/mA)^2                           (mA^2)
# Model steady states: 100 mA -> 3.41 N, 200 mA -> 5.11 N, 300 mA -> 8.37 N,
# 350 mA -> 10.78 N; 11.8 N needs about 370 mA.  The other reading (y = the
# whole tension in gf, force_offset: 0.0) puts 0 A at 0 N instead of the
# preload and 400 mA at 10.97 N.
# Gains over 2.9-11.8 N (y = 0-905 gf): kp = 1992-2046 (mA^2 per gf),
# kI = 243.9, both > 0.
/**/controller:  # any namespace (-r __ns:=/left_wire); "controller:" matches only /controller
  ros__parameters:
    model:
      kind: tvp
      b1: 1.64e-4
      a1: [-0.9665, -3.0e-4]
      force_offset: 2.89296175
      force_scale: 9.80665e-3
      current_offset: 0.0
      current_scale: 1.0e-3
      input: current_squared
    poles: [0.8, 0.8]
    current_limits: [0.0, 0.4]
    reference_limits: [0.0, 12.0]
    force_timeout: 0.5
    error_deadband: 0.0
    feedforward: false
