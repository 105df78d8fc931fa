# Gain-scheduled PI model (TVP) of the SIMULATED rig (sim_plant, paper_rig).
# Fitted to the simulator's own data: paper_rig preset, PRS seed 1: 4047 samples at 20 Hz, 0-0.4
#   A, 2.885-11.803 N.
# Form: the paper's eq. (8), y[k+1] = -a1(chi) y[k] + b1 u[k], a1 = c0 + c1 chi,
# chi = sqrt(y), y = (F - F_min) / 9.80665e-3 N (gf above the lowest force),
# u = (I / 1 mA)^2 [mA^2].
# Input current_squared chosen: it fits better (simulation R_T^2 0.987 against 0.929 with
#   current).
# Fit: least squares on the one-step regression, refined on simulation error.
# R_T^2 (simulation) = 0.987 on the fit data, 0.979 on a fresh PRS (seed 101); one-step-ahead
#   0.9999.
# Gains at poles (0.8, 0.8) over y = 0-909 gf: kp = 2243.2-2426.2, kI = 288.37, all > 0.
# Regenerate: python bench/fit_sim_models.py (this file), or record an `excite` bag on sim_plant
#   and run `identify`, which writes this format.
/**/controller:
  ros__parameters:
    model:
      b1: 0.000138709573
      a1: [-0.9511469, -0.000842160922]
      force_offset: 2.885013
      force_scale: 0.00980665
      current_offset: 0.0
      current_scale: 0.001
      input: current_squared
    poles: [0.8, 0.8]
    current_limits: [0.0, 0.4]
