# nonplanar-safety on a real ROS 2 Jazzy install (apt ROS, Ubuntu 24.04, Python 3.12).
#   docker build -f docker/Dockerfile -t nonplanar-safety .
#   docker run --rm nonplanar-safety ros2 run nonplanar_safety safety_node
#   docker run --rm nonplanar-safety ros2 launch nonplanar_sim_bridge demo.launch.py
FROM ros:jazzy

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET

# numpy, scipy, yaml and the MCAP storage plugin for `ros2 bag` from apt.
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      python3-pip python3-numpy python3-scipy python3-yaml python3-matplotlib \
      ros-jazzy-rosbag2-storage-mcap ros-jazzy-diagnostic-msgs \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/nonplanar_safety
COPY requirements/lock.txt requirements/lock.txt
COPY docker/requirements-image.txt docker/requirements-image.txt
RUN pip3 install --break-system-packages --no-cache-dir --no-deps -r docker/requirements-image.txt

COPY ros2_ws/src ros2_ws/src
RUN source /opt/ros/jazzy/setup.bash \
 && cd ros2_ws \
 && colcon build --event-handlers console_direct- \
 && rm -rf build log

COPY docker/entrypoint.sh /entrypoint.sh
RUN chmod +x /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
