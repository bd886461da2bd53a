"""Contour and tracking error of a CNC feed-drive emulator, live and from recordings."""
