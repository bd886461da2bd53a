# ROS 2 parameters of the node graph, generated from machine.yaml by
# `cnc params` (cnc_bringup/node_parameters.py). Do not edit: edit machine.yaml and regenerate.
"plant":
  "ros__parameters":
    "axes":
    - "x"
    - "y"
    "sample_period_s": 0.001
    "seed": 0
    "ticks": 0
    "clock_mode": "lockstep"
    "cutting": false
    "plant_substeps": 10
    "peer_timeout_s": 10.0
    "x.amplifier_gain_a_per_v": 6.4898
    "x.torque_constant_nm_per_a": 0.4769
    "x.inertia_kg_m2": 0.00765
    "x.viscous_friction_nm_s_per_rad": 0.0321
    "x.screw_pitch_mm": 10.0
    "x.encoder_counts_per_rev": 4096
    "x.dac_bits": 16
    "x.dac_range_v": 10.0
    "x.current_limit_a": 50.0
    "x.tachometer_noise_variance_rad2_s2": 0.05
    "x.friction.static_positive_nm": 3.647
    "x.friction.static_negative_nm": -2.702
    "x.friction.stribeck_velocity_positive_rad_s": 2.0
    "x.friction.stribeck_velocity_negative_rad_s": -2.0
    "x.friction.coulomb_positive_nm": 2.205
    "x.friction.coulomb_negative_nm": -1.656
    "x.friction.coulomb_velocity_positive_rad_s": 2.0
    "x.friction.coulomb_velocity_negative_rad_s": -2.0
    "x.initial_position_m": -1.2e-05
    "y.amplifier_gain_a_per_v": 7.5768
    "y.torque_constant_nm_per_a": 0.4769
    "y.inertia_kg_m2": 0.00979005
    "y.viscous_friction_nm_s_per_rad": 0.0287
    "y.screw_pitch_mm": 10.0
    "y.encoder_counts_per_rev": 4096
    "y.dac_bits": 16
    "y.dac_range_v": 10.0
    "y.current_limit_a": 50.0
    "y.tachometer_noise_variance_rad2_s2": 0.05
    "y.friction.static_positive_nm": 3.652
    "y.friction.static_negative_nm": -3.218
    "y.friction.stribeck_velocity_positive_rad_s": 4.1
    "y.friction.stribeck_velocity_negative_rad_s": -3.6
    "y.friction.coulomb_positive_nm": 3.058
    "y.friction.coulomb_negative_nm": -2.739
    "y.friction.coulomb_velocity_positive_rad_s": 5.4
    "y.friction.coulomb_velocity_negative_rad_s": -4.2
    "y.initial_position_m": -0.035012
    "cutting.material": "Al 7075"
    "cutting.tangential_cutting_coefficient_n_mm2": 796.0
    "cutting.radial_cutting_coefficient_n_mm2": 168.0
    "cutting.tangential_edge_coefficient_n_mm": 27.7
    "cutting.radial_edge_coefficient_n_mm": 30.8
    "cutting.axial_depth_mm": 2.0
    "cutting.cutter_diameter_mm": 25.4
    "cutting.flutes": 2
    "cutting.spindle_speed_rpm": 14000.0
    "cutting.radial_immersion": 1.0
"/axis_x/servo":
  "ros__parameters":
    "axis": "x"
    "amplifier_gain_a_per_v": 6.4898
    "torque_constant_nm_per_a": 0.4769
    "inertia_kg_m2": 0.00765
    "viscous_friction_nm_s_per_rad": 0.0321
    "screw_pitch_mm": 10.0
    "dac_bits": 16
    "dac_range_v": 10.0
    "friction.static_positive_nm": 3.647
    "friction.static_negative_nm": -2.702
    "friction.stribeck_velocity_positive_rad_s": 2.0
    "friction.stribeck_velocity_negative_rad_s": -2.0
    "friction.coulomb_positive_nm": 2.205
    "friction.coulomb_negative_nm": -1.656
    "friction.coulomb_velocity_positive_rad_s": 2.0
    "friction.coulomb_velocity_negative_rad_s": -2.0
    "friction_compensation_alpha": 0.6
    "sample_period_s": 0.001
    "bandwidth_hz": 30.0
    "damping_ratio": 0.7
    "kalman.dac_noise_variance_v2": 7.761e-09
    "kalman.disturbance_variance_v2": 0.01
    "kalman.encoder_noise_variance_mm2": 4.9671e-07
    "kalman.tachometer_noise_variance_rad2_s2": 0.05
    "zpetc_zero_damping_threshold": 0.5
    "friction_deadband_rad_s": 0.001
    "disturbance_cancellation": true
    "zpetc": true
    "friction_feedforward": true
    "peer_timeout_s": 10.0
"/axis_y/servo":
  "ros__parameters":
    "axis": "y"
    "amplifier_gain_a_per_v": 7.5768
    "torque_constant_nm_per_a": 0.4769
    "inertia_kg_m2": 0.00979005
    "viscous_friction_nm_s_per_rad": 0.0287
    "screw_pitch_mm": 10.0
    "dac_bits": 16
    "dac_range_v": 10.0
    "friction.static_positive_nm": 3.652
    "friction.static_negative_nm": -3.218
    "friction.stribeck_velocity_positive_rad_s": 4.1
    "friction.stribeck_velocity_negative_rad_s": -3.6
    "friction.coulomb_positive_nm": 3.058
    "friction.coulomb_negative_nm": -2.739
    "friction.coulomb_velocity_positive_rad_s": 5.4
    "friction.coulomb_velocity_negative_rad_s": -4.2
    "friction_compensation_alpha": 0.7
    "sample_period_s": 0.001
    "bandwidth_hz": 30.0
    "damping_ratio": 0.7
    "kalman.dac_noise_variance_v2": 7.761e-09
    "kalman.disturbance_variance_v2": 0.01
    "kalman.encoder_noise_variance_mm2": 4.9671e-07
    "kalman.tachometer_noise_variance_rad2_s2": 0.05
    "zpetc_zero_damping_threshold": 0.5
    "friction_deadband_rad_s": 0.001
    "disturbance_cancellation": true
    "zpetc": true
    "friction_feedforward": true
    "peer_timeout_s": 10.0
"interpolator":
  "ros__parameters":
    "path": "circle"
    "sample_period_s": 0.001
    "feed_mm_s": 170.0
    "acceleration_mm_s2": 2000.0
    "jerk_mm_s3": 50000.0
    "corner_stop_angle_deg": 5.0
    "dwell_before_s": 0.88
    "dwell_after_s": 0.9
"monitor":
  "ros__parameters":
    "path": "circle"
    "sample_period_s": 0.001
    "delay_steps": 2
    "record_before_s": 0.38
