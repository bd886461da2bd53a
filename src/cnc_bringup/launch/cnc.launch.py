"""The node graph for a full ROS 2 install: `ros2 launch cnc_bringup cnc.launch.py [params_file:=FILE]`.

The same processes `cnc run` starts, each with one parameter file: by default the shipped
config/nodes.yaml, the circle with machine.yaml's strategy (the plant stops after the circle's ticks and
the recorder writes circle.mcap in the working directory). For another program, strategy or seed, write
a file with `cnc params --path diamond --strategy ppc --output diamond.yaml` and pass it as
``params_file``: the plant's ticks and start point and the monitor's delay come from the program's plan,
so a file is made for one program. ``compose:=true`` starts every node in one process instead
(`ros2 run cnc_bringup composed_graph`, as `cnc run --compose`; lockstep only). Not run on the
development machines: PyPI has no `launch` package (see README).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    shipped = PathJoinSubstitution([FindPackageShare("cnc_bringup"), "config", "nodes.yaml"])
    params = LaunchConfiguration("params_file")
    compose = LaunchConfiguration("compose")

    def node(package: str, executable: str, namespace: str = "") -> Node:
        return Node(
            package=package,
            executable=executable,
            name=executable,
            namespace=namespace,
            parameters=[params],
            output="screen",
            condition=UnlessCondition(compose),
        )

    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "params_file", default_value=shipped, description="parameter file written by `cnc params`"
            ),
            DeclareLaunchArgument(
                "compose", default_value="false", description="every node in one process, on one thread"
            ),
            node("contour_monitor", "recorder"),
            node("contour_monitor", "monitor"),
            node("cnc_interpolator", "interpolator"),
            node("axis_servo", "servo", "axis_x"),
            node("axis_servo", "servo", "axis_y"),
            # The plant starts the ticks once its peers are there.
            node("drive_plant_sim", "plant"),
            # No name: a launch-given name would rename every node of the process.
            Node(
                package="cnc_bringup",
                executable="composed_graph",
                parameters=[params],
                output="screen",
                condition=IfCondition(compose),
            ),
        ]
    )
