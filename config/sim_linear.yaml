# Fixed-gain (linear) PI model of the SIMULATED rig (sim_plant, paper_rig).
# Fitted to the simulator's own data: paper_rig preset, PRS seed 1: 4047 samples at 20 Hz, 0-0.4
#   A, 2.885-11.803 N.
# Form: the paper's eq. (6), y[k+1] = -a1 y[k] + b1 u[k], data normalised as its
# eqs. (1)-(2): y = (F - F_min)/(F_max - F_min), u = (I - I_min)/(I_max - I_min),
# u = current (not squared), as the paper's linear model.
# Fit: least squares, refined on simulation error (output error).
# R_T^2 (simulation, eq. 4) = 0.790 on the fit data, 0.810 on a fresh PRS (seed 101);
#   with u = I^2 it would be 0.954.
# Gains at poles (0.8, 0.8): kp = 14.67, kI = 1.785 (normalised units), both > 0.
# Regenerate: python bench/fit_sim_models.py (this file), or record an `excite` bag on sim_plant
#   and run `identify`, which writes this format.
/**/controller:
  ros__parameters:
    model:
      b1: 0.0224036459
      a1: [-0.96855882]
      force_offset: 2.885013
      force_scale: 8.91840118
      current_offset: 0.0
      current_scale: 0.4
      input: current
    poles: [0.8, 0.8]
    current_limits: [0.0, 0.4]
