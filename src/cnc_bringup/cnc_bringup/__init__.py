"""Configuration, launch files, graph runner and the cnc command line of the CNC feed-drive emulator."""
