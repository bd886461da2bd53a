"""ROS 2 plumbing shared by every node; no domain logic.

:mod:`~cnc_ros.wire` (serialized CDR of the per-tick messages), :mod:`~cnc_ros.lockstep` (the reused
wait set of the lockstep loop), :mod:`~cnc_ros.polled_spin` (the background nodes' loop) and the process
harness of the tests and the graph runner.
"""
