"""The node graph for a full ROS 2 install: `ros2 launch cnc_bringup cnc.launch.py [path:=diamond]`.

The same processes `cnc run` starts, with the shipped parameter file config/nodes.yaml (generated from
machine.yaml by `cnc params`). The plant runs until shut down (ticks 0) and the recorder writes
`output`. Not run on the development machines: PyPI has no `launch` package (see README).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    params = PathJoinSubstitution([FindPackageShare("cnc_bringup"), "config", "nodes.yaml"])
    path = LaunchConfiguration("path")
    output = LaunchConfiguration("output")
    overrides = {"path": path}
    servos = [
        Node(
            package="axis_servo",
            executable="servo",
            name="servo",
            namespace=f"axis_{axis}",
            parameters=[params, {"axis": axis}],
            output="screen",
        )
        for axis in ("x", "y")
    ]
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "path", default_value="circle", description="circle, diamond or a .ngc file"
            ),
            DeclareLaunchArgument(
                "output", default_value="cnc_run.mcap", description="MCAP recording to write"
            ),
            Node(
                package="contour_monitor",
                executable="recorder",
                name="recorder",
                parameters=[{"output": output}],
                output="screen",
            ),
            Node(
                package="contour_monitor",
                executable="monitor",
                name="monitor",
                parameters=[params, overrides],
                output="screen",
            ),
            Node(
                package="cnc_interpolator",
                executable="interpolator",
                name="interpolator",
                parameters=[params, overrides],
                output="screen",
            ),
            *servos,
            Node(
                package="drive_plant_sim",
                executable="plant",
                name="plant",
                parameters=[params],
                output="screen",
            ),
        ]
    )
