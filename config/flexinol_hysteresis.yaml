# Simulated wire (sim_plant preset flexinol_ht, lockstep), excite design auto (seed 0; validated on seed 1); remake with tools/regenerate_sim_models.sh
# Controller parameters written by sma_control identify; load with
#   controller --ros-args --params-file <this file>
# bag: /tmp/tmp.ExkDlj9t5E/flexinol_ht_auto_0 (mcap)
# topics: /force (force), /current (current)
# samples: 14247, sampling time 0.05 s (20 Hz); the controller must run at this rate
# model: hysteresis, Preisach on 8 intervals of theta in [0, 1] (10 of 36 relay cells weighted), tau = 4.574 s, w0 = 2.886 N, p = (I / 0.4 A)^2, R_T^2 = 0.9987 (simulation from rest)
# validation: R_T^2 = 0.9984 on /tmp/tmp.ExkDlj9t5E/flexinol_ht_auto_1 (14247 samples)
/**:
  ros__parameters:
    model:
      kind: hysteresis
      sample_time: 0.05
      tau: 4.573951490044119
      thresholds: [0.0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 1.0]
      weights: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.07700477709091184, 0.0999727009117364, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0170619956273295, 0.3704451129457114, 0.020662968272765574, 0.0007158825514172571, 0.0, 0.0, 0.07235884437240889, 0.5252733140882762, 3.4004449837109596, 0.8167766700030633, 0.0]
      reversible_weights: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      force_offset: 2.885831129021374
      current_offset: 0.0
      current_scale: 0.4
    poles: [0.7, 0.8]
    feedforward: true
    feedforward_pole: 0.95
    reference_lead: 1.0
    lead_step: 0.1
    slope_floor: 10.0
    tracking_poles: [0.2, 0.3]
    tracking_rate: 0.02
