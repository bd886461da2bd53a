"""Names that vulture (the dead-code check of test_architecture.py) cannot see used.

Each is read by code outside the scanned files; the comment says by what. Anything else vulture
reports is dead and goes, rather than coming here.
"""
# ruff: noqa: B018 - each line is an attribute access whose only job is to mark the name as used

from vulture.whitelist_utils import Whitelist

_ = Whitelist()

# Read by pytest: a module's marks.
_.pytestmark

# Called by `ros2 launch` in a launch file.
_.generate_launch_description

# Fields of ROS messages (rcl_interfaces ParameterDescriptor, ParameterValue): set by us, read by
# rclpy's serializer.
_.floating_point_range
_.integer_range
_.dynamic_typing
_.string_value

# Fields of ruckig.InputParameter (the independent reference of the feed-profile tests): set by us,
# read by the C++ library.
_.current_position
_.current_velocity
_.current_acceleration
_.target_position
_.target_velocity
_.target_acceleration
_.max_velocity
_.max_acceleration
_.max_jerk

# rclpy.lifecycle.LifecycleNode's transition callbacks: called by rclpy's state machine.
_.on_configure
_.on_activate
_.on_deactivate
_.on_error
_.on_cleanup
_.on_shutdown

# mcap's Writer's list of chunk indexes (name-mangled), replaced by contour_monitor.mcap_writer's packed
# one: read by mcap's Writer.finish.
_._Writer__chunk_indices
