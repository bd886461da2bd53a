"""Feed-drive plant emulation: DAC, amplifier, motor, ball screw, Stribeck friction, encoder and
tachometer.
"""
