# The node graph as separate containers on one ROS domain (DDS discovery on the compose network).
#   docker compose -f docker/compose.yaml up --build
x-node: &node
  image: nonplanar-safety
  build:
    context: ..
    dockerfile: docker/Dockerfile
  environment:
    ROS_DOMAIN_ID: "42"
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
    FASTRTPS_DEFAULT_PROFILES_FILE: /opt/nonplanar_safety/ros2_ws/install/nonplanar_msgs_py/share/nonplanar_msgs_py/config/fastdds_network.xml
  networks: [ros]

services:
  road_map:
    <<: *node
    command: >-
      ros2 run nonplanar_safety road_map_node --ros-args -r __ns:=/ego -p use_sim_time:=true
      --params-file /opt/nonplanar_safety/ros2_ws/install/nonplanar_safety/share/nonplanar_safety/config/road_map_node.yaml
  safety:
    <<: *node
    command: >-
      ros2 run nonplanar_safety safety_node --ros-args -r __ns:=/ego -p use_sim_time:=true
      --params-file /opt/nonplanar_safety/ros2_ws/install/nonplanar_safety/share/nonplanar_safety/config/safety_node.yaml
  ebd:
    <<: *node
    command: >-
      ros2 run nonplanar_safety ebd_node --ros-args -r __ns:=/ego -p use_sim_time:=true
      --params-file /opt/nonplanar_safety/ros2_ws/install/nonplanar_safety/share/nonplanar_safety/config/ebd.yaml
  sim:
    <<: *node
    command: >-
      ros2 run nonplanar_sim_bridge sim_node --ros-args -r __ns:=/ego
      --params-file /opt/nonplanar_safety/ros2_ws/install/nonplanar_sim_bridge/share/nonplanar_sim_bridge/config/sim_node.yaml
  driver:
    <<: *node
    command: >-
      ros2 run nonplanar_sim_bridge driver_node --ros-args -r __ns:=/ego -p use_sim_time:=true
      --params-file /opt/nonplanar_safety/ros2_ws/install/nonplanar_sim_bridge/share/nonplanar_sim_bridge/config/driver_node.yaml

networks:
  ros: {}
