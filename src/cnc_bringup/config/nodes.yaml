# ROS 2 parameters of the node graph, generated from machine.yaml by `cnc params`
# (cnc_bringup/node_parameters.py). Do not edit: edit machine.yaml and regenerate.
# The run: circle, zpetc+ppc+dc+ffric, seed 0, lockstep, 3200 ticks (the plant stops after them),
# ZPETC delay 2 ticks; the recorder writes circle.mcap (relative to the recorder's working directory).
"/**":
  "ros__parameters":
    "axis_names":
    - "x"
    - "y"
    "sample_period_s": 0.001
    "axes.x.amplifier_gain_a_per_v": 6.4898
    "axes.x.torque_constant_nm_per_a": 0.4769
    "axes.x.inertia_kg_m2": 0.00765
    "axes.x.viscous_friction_nm_s_per_rad": 0.0321
    "axes.x.screw_pitch_mm": 10.0
    "axes.x.encoder_counts_per_rev": 4096
    "axes.x.dac_bits": 16
    "axes.x.dac_range_v": 10.0
    "axes.x.current_limit_a": 50.0
    "axes.x.tachometer_noise_variance_rad2_s2": 0.05
    "axes.x.friction.static_positive_nm": 3.647
    "axes.x.friction.static_negative_nm": -2.702
    "axes.x.friction.stribeck_velocity_positive_rad_s": 2.0
    "axes.x.friction.stribeck_velocity_negative_rad_s": -2.0
    "axes.x.friction.coulomb_positive_nm": 2.205
    "axes.x.friction.coulomb_negative_nm": -1.656
    "axes.x.friction.coulomb_velocity_positive_rad_s": 2.0
    "axes.x.friction.coulomb_velocity_negative_rad_s": -2.0
    "axes.x.friction_compensation_alpha": 0.6
    "axes.x.following_error_limit_mm": 1.0
    "axes.x.following_error_limit_at_rest_mm": 0.25
    "axes.y.amplifier_gain_a_per_v": 7.5768
    "axes.y.torque_constant_nm_per_a": 0.4769
    "axes.y.inertia_kg_m2": 0.00979005
    "axes.y.viscous_friction_nm_s_per_rad": 0.0287
    "axes.y.screw_pitch_mm": 10.0
    "axes.y.encoder_counts_per_rev": 4096
    "axes.y.dac_bits": 16
    "axes.y.dac_range_v": 10.0
    "axes.y.current_limit_a": 50.0
    "axes.y.tachometer_noise_variance_rad2_s2": 0.05
    "axes.y.friction.static_positive_nm": 3.652
    "axes.y.friction.static_negative_nm": -3.218
    "axes.y.friction.stribeck_velocity_positive_rad_s": 4.1
    "axes.y.friction.stribeck_velocity_negative_rad_s": -3.6
    "axes.y.friction.coulomb_positive_nm": 3.058
    "axes.y.friction.coulomb_negative_nm": -2.739
    "axes.y.friction.coulomb_velocity_positive_rad_s": 5.4
    "axes.y.friction.coulomb_velocity_negative_rad_s": -4.2
    "axes.y.friction_compensation_alpha": 0.7
    "axes.y.following_error_limit_mm": 1.0
    "axes.y.following_error_limit_at_rest_mm": 0.25
    "controller.bandwidth_hz": 30.0
    "controller.damping_ratio": 0.7
    "controller.kalman.dac_noise_variance_v2": 7.761e-09
    "controller.kalman.disturbance_variance_v2": 0.01
    "controller.kalman.encoder_noise_variance_mm2": 4.9671e-07
    "controller.kalman.tachometer_noise_variance_rad2_s2": 0.05
    "controller.disturbance_cancellation": true
    "controller.zpetc": true
    "controller.friction_feedforward": true
    "controller.friction_deadband_rad_s": 0.001
    "controller.zpetc_zero_damping_threshold": 0.5
    "trajectory.feed_mm_s": 170.0
    "trajectory.acceleration_mm_s2": 2000.0
    "trajectory.jerk_mm_s3": 50000.0
    "trajectory.corner_stop_angle_deg": 5.0
    "cutting.material": "Al 7075"
    "cutting.tangential_cutting_coefficient_n_mm2": 796.0
    "cutting.radial_cutting_coefficient_n_mm2": 168.0
    "cutting.tangential_edge_coefficient_n_mm": 27.7
    "cutting.radial_edge_coefficient_n_mm": 30.8
    "cutting.axial_depth_mm": 2.0
    "cutting.cutter_diameter_mm": 25.4
    "cutting.flutes": 2
    "cutting.spindle_speed_rpm": 14000.0
    "cutting.spindle_clockwise": true
    "cutting.radial_immersion": 1.0
    "simulation.dwell_before_s": 0.88
    "simulation.record_before_s": 0.38
    "simulation.dwell_after_s": 0.9
    "simulation.initial_offset_mm": 0.012
    "simulation.plant_substeps": 10
    "program.travel_min_mm":
    - -250.0
    - -250.0
    "program.travel_max_mm":
    - 250.0
    - 250.0
    "program.max_duration_s": 3600.0
    "program.work_offsets_mm.g54":
    - 0.0
    - 0.0
    "program.work_offsets_mm.g55":
    - 0.0
    - 0.0
    "program.work_offsets_mm.g56":
    - 0.0
    - 0.0
    "program.work_offsets_mm.g57":
    - 0.0
    - 0.0
    "program.work_offsets_mm.g58":
    - 0.0
    - 0.0
    "program.work_offsets_mm.g59":
    - 0.0
    - 0.0
"plant":
  "ros__parameters":
    "seed": 0
    "ticks": 3200
    "clock_mode": "lockstep"
    "cutting": false
    "autostart": true
    "wait_for_subscribers": 4
    "peer_timeout_s": 10.0
    "command_watchdog_ms": 100.0
    "recorder_max_lag_ticks": 5000
    "startup_timeout_s": 0.0
    "initial_positions_m":
    - -1.2e-05
    - -0.035012
    "feedback_frozen_from_tick": 0
"/axis_x/servo":
  "ros__parameters":
    "axis": "x"
    "peer_timeout_s": 10.0
"/axis_y/servo":
  "ros__parameters":
    "axis": "y"
    "peer_timeout_s": 10.0
"interpolator":
  "ros__parameters":
    "path": "circle"
    "lookahead_ticks": 10000
    "hold_lookahead_ticks": 500
    "autostart": true
"monitor":
  "ros__parameters":
    "path": "circle"
    "delay_steps": 2
    "statistics_period_ticks": 100
    "rest_window_ticks": 50
"recorder":
  "ros__parameters":
    "output": "circle.mcap"
    "path": "circle"
    "seed": 0
    "cutting": false
    "format": "file"
    "discover": true
    "discovery_period_s": 0.5
    "queue_depth": 30000
    "reorder_window_ticks": 20
    "compression": "zstd"
