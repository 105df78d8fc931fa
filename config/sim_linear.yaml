# Simulated rig (sim_plant preset paper_rig, seed 0, lockstep), excite default PRS of 4047 samples at 20 Hz; remake with tools/regenerate_sim_models.sh
# Controller parameters written by sma_control identify; load with
#   controller --ros-args --params-file <this file>
# bag: /tmp/tmp.8Fx6X0ZfIS/prs_bag (mcap)
# topics: /force (force), /current (current)
# samples: 4047, sampling time 0.05 s (20 Hz); the controller must run at this rate
# input: current
# units: y = (F - force_offset)/force_scale [N], v = (I - current_offset)/current_scale [A], u = v
# model: linear {1,1,1} SRIV, R_T^2 = 0.7996 (simulation), 0.9995 (one step ahead)
# other input current_squared: TVP R_T^2 = 0.9857 (simulation)
/**:
  ros__parameters:
    model:
      kind: tvp
      b1: 0.02558072408244322
      a1: [-0.962132713249135]
      force_offset: 2.8850130004882812
      force_scale: 8.667010009765626
      current_offset: 0.0
      current_scale: 0.4
      input: current
    poles: [0.8, 0.8]
    feedforward: false
