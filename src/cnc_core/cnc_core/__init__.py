"""Foundation of the emulator, imported by every other package and importing none of them (no rclpy).

:mod:`~cnc_core.config` (the one schema of the machine and of every node parameter, the YAML loader),
:mod:`~cnc_core.timebase` (tick <-> stamp), :mod:`~cnc_core.strategy` (Table 2's strategies), and the
physics the plant and the servo share: :mod:`~cnc_core.friction` (Eq. 32), :mod:`~cnc_core.dac` and
:mod:`~cnc_core.encoder`.
"""
