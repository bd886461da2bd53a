"""Feed-drive plant emulation: DAC, amplifier, motor, ball screw, Stribeck friction, encoder and tachometer.

Pure Python + numpy core (no rclpy): :mod:`~cnc_core.dac`, :mod:`~cnc_core.friction`,
:mod:`~cnc_core.encoder`, :mod:`~drive_plant_sim.cutting`, :mod:`~drive_plant_sim.drive`.
"""

from cnc_core.dac import quantise_dac
from cnc_core.friction import FrictionParameters, friction_torque_nm
from drive_plant_sim.cutting import CuttingForceModel, CuttingParameters
from drive_plant_sim.drive import AxisDrive, DriveParameters, DrivePlant

__all__ = [
    "AxisDrive",
    "CuttingForceModel",
    "CuttingParameters",
    "DriveParameters",
    "DrivePlant",
    "FrictionParameters",
    "friction_torque_nm",
    "quantise_dac",
]
