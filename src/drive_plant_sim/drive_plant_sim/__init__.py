"""Feed-drive plant emulation: DAC, amplifier, motor, ball screw, Stribeck friction, encoder and tachometer.

Pure Python + numpy core (no rclpy): :mod:`~drive_plant_sim.dac`, :mod:`~drive_plant_sim.friction`,
:mod:`~drive_plant_sim.encoder`, :mod:`~drive_plant_sim.cutting`, :mod:`~drive_plant_sim.drive`.
"""

from drive_plant_sim.cutting import CuttingForceModel, CuttingParameters
from drive_plant_sim.dac import quantise_dac
from drive_plant_sim.drive import AxisDrive, DriveParameters, DrivePlant
from drive_plant_sim.friction import FrictionParameters, friction_torque_nm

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
