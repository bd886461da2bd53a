# One service per node on one DDS domain: the graph across containers (or hosts, with network_mode
# changed and ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET). UNTESTED HERE: no Docker engine on these machines.
# Build once: docker compose -f docker/compose.yaml build
x-node: &node
  image: cnc-feed-drive-emulator:jazzy
  network_mode: host
  ipc: host
  environment:
    ROS_DOMAIN_ID: "42"
    ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
    RMW_IMPLEMENTATION: rmw_fastrtps_cpp

services:
  plant:
    <<: *node
    build: {context: .., dockerfile: docker/Dockerfile}
    command: ros2 run drive_plant_sim plant --ros-args --params-file /ros_ws/install/cnc_bringup/share/cnc_bringup/config/nodes.yaml
  servo_x:
    <<: *node
    command: ros2 run axis_servo servo --ros-args -r __ns:=/axis_x -p axis:=x --params-file /ros_ws/install/cnc_bringup/share/cnc_bringup/config/nodes.yaml
  servo_y:
    <<: *node
    command: ros2 run axis_servo servo --ros-args -r __ns:=/axis_y -p axis:=y --params-file /ros_ws/install/cnc_bringup/share/cnc_bringup/config/nodes.yaml
  interpolator:
    <<: *node
    command: ros2 run cnc_interpolator interpolator --ros-args --params-file /ros_ws/install/cnc_bringup/share/cnc_bringup/config/nodes.yaml
  monitor:
    <<: *node
    command: ros2 run contour_monitor monitor --ros-args --params-file /ros_ws/install/cnc_bringup/share/cnc_bringup/config/nodes.yaml
  recorder:
    <<: *node
    volumes: ["./recordings:/recordings"]
    command: ros2 run contour_monitor recorder --ros-args -p output:=/recordings/circle.mcap
