"""Feed-drive plant emulation: DAC, amplifier, motor, ball screw, Stribeck friction, encoder and tachometer.

Pure Python core (no rclpy): :mod:`~drive_plant_sim.drive` (the axes and the multi-axis plant, on the
shared physics of :mod:`cnc_core.dac`, :mod:`cnc_core.friction` and :mod:`cnc_core.encoder`),
:mod:`~drive_plant_sim.cutting` (the milling load of Section 5.2), :mod:`~drive_plant_sim.build` (the
plant from a machine configuration) and :mod:`~drive_plant_sim.ticking` (the plant node's tick
bookkeeping). The ROS 2 node is :mod:`~drive_plant_sim.plant_node`.
"""
