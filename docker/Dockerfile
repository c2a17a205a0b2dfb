# nonplanar-safety on a real ROS 2 Jazzy install (apt ROS, Ubuntu 24.04, Python 3.12).
#   docker build -f docker/Dockerfile -t nonplanar-safety .
#   docker run --rm nonplanar-safety ros2 run nonplanar_safety safety_node
#   docker run --rm nonplanar-safety ros2 launch nonplanar_bringup demo.launch.py
FROM ros:jazzy

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET

WORKDIR /opt/nonplanar_safety
COPY ros2_ws/src ros2_ws/src
# The packages' ROS and Python dependencies from their package.xml (rosdep: apt's numpy, scipy, yaml, matplotlib,
# the message packages, launch); pip (for the pip-only libraries below) and the MCAP storage plugin of `ros2 bag`
# are tools of the image, not dependencies of a package. rosdep update needs the network at build time.
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3-pip ros-jazzy-rosbag2-storage-mcap \
 && rosdep update --rosdistro jazzy \
 && rosdep install --from-paths ros2_ws/src --ignore-src -y --rosdistro jazzy \
 && rm -rf /var/lib/apt/lists/*

# The libraries without a rosdep key (tests/test_manifests.py PIP_ONLY), at the lock's pins.
COPY requirements/lock.txt requirements/lock.txt
COPY docker/requirements-image.txt docker/requirements-image.txt
RUN pip3 install --break-system-packages --no-cache-dir --no-deps -r docker/requirements-image.txt

RUN source /opt/ros/jazzy/setup.bash \
 && cd ros2_ws \
 && colcon build --event-handlers console_direct- \
 && rm -rf build log

COPY docker/entrypoint.sh /entrypoint.sh
RUN chmod +x /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
