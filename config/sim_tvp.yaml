# Simulated rig (sim_plant preset paper_rig, seed 0, lockstep), excite default PRS of 4047 samples at 20 Hz; remake with tools/regenerate_sim_models.sh
# Controller parameters written by sma_control identify; load with
#   controller --ros-args --params-file <this file>
# bag: /tmp/tmp.8Fx6X0ZfIS/prs_bag (mcap)
# topics: /force (force), /current (current)
# samples: 4047, sampling time 0.05 s (20 Hz); the controller must run at this rate
# input: current_squared (auto choice)
# units: y = (F - force_offset)/force_scale [N], v = (I - current_offset)/current_scale [A], u = v^2
# model: TVP a1(chi) = -0.909832 + -0.148065*chi + 0.0833993*chi^2, chi = sqrt(y), R_T^2 = 0.9898 (simulation), 0.9999 (one step ahead)
#        linear {1,1,1} for comparison: R_T^2 = 0.9540 (simulation)
# other input current: TVP R_T^2 = 0.9467 (simulation)
/**:
  ros__parameters:
    model:
      kind: tvp
      b1: 0.023942356405559036
      a1: [-0.9098323900055788, -0.1480647309774752, 0.08339929422289116]
      force_offset: 2.8850130004882812
      force_scale: 8.667010009765626
      current_offset: 0.0
      current_scale: 0.4
      input: current_squared
    poles: [0.8, 0.8]
    feedforward: false
