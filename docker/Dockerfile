# The emulator on the official ROS 2 Jazzy image, with the real ros2 CLI, launch and rosbag2.
# UNTESTED HERE: the development machines cannot run a Docker engine (see README).
FROM ros:jazzy-ros-base

# python-control, mcap and its ROS 2 support are not Debian packages on Noble; the rest is.
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      python3-pip python3-numpy python3-numba python3-scipy python3-yaml python3-matplotlib \
      ros-jazzy-rmw-fastrtps-cpp ros-jazzy-rosbag2-storage-mcap \
 && rm -rf /var/lib/apt/lists/* \
 && pip3 install --no-cache-dir --break-system-packages control==0.10.2 mcap==1.6.0 mcap-ros2-support==0.6.0

WORKDIR /ros_ws
COPY src/ src/
RUN . /opt/ros/jazzy/setup.sh && colcon build --event-handlers console_direct-

ENV RMW_IMPLEMENTATION=rmw_fastrtps_cpp
COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "launch", "cnc_bringup", "cnc.launch.py"]
