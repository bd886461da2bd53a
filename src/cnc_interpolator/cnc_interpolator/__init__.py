"""Jerk-limited toolpath interpolation (lines, arcs, G-code) for the CNC feed-drive emulator."""
