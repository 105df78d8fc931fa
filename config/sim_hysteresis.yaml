# Simulated wire (sim_plant preset paper_rig, lockstep), excite design auto (seed 0; validated on seed 1); remake with tools/regenerate_sim_models.sh
# Controller parameters written by sma_control identify; load with
#   controller --ros-args --params-file <this file>
# bag: /tmp/tmp.ExkDlj9t5E/paper_rig_auto_0 (mcap)
# topics: /force (force), /current (current)
# samples: 14247, sampling time 0.05 s (20 Hz); the controller must run at this rate
# model: hysteresis, Preisach on 8 intervals of theta in [0, 1] (15 of 36 relay cells weighted), tau = 2.084 s, w0 = 2.869 N, p = (I / 0.4 A)^2, R_T^2 = 0.9999 (simulation from rest)
# validation: R_T^2 = 0.9999 on /tmp/tmp.ExkDlj9t5E/paper_rig_auto_1 (14247 samples)
# note: validation bag: 1 sample intervals had no new current message (previous value held)
/**:
  ros__parameters:
    model:
      kind: hysteresis
      sample_time: 0.05
      tau: 2.0840216947343637
      thresholds: [0.0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 1.0]
      weights: [0.0, 0.05438869187842043, 0.24395163331707054, 0.022336983762578397, 0.04085331170608502, 0.027896855456730634, 0.042333946166434024, 0.0, 0.0, 0.0, 0.1027873960676498, 0.036215418269808446, 0.027774840978398618, 0.005969055272851427, 0.05891821273330156, 0.0, 0.0, 0.0, 0.0, 0.0, 0.025974422649339756, 0.0, 0.13787333537348095, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.00947872992770212, 0.05298163648816715, 0.0]
      reversible_weights: [0.06636448737460064, 0.5174931944328299, 1.0105876213237461, 1.1751493839119893, 1.205283360076584, 1.3085417460933813, 1.3704867025025989, 1.4088143534450606]
      force_offset: 2.868763663806029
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
