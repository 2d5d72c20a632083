# A convoy across containers: the plant and the leader in `core`, each
# follower in its own container, all on one network, talking only over DDS.
#
#   docker-compose -f docker/docker-compose.yml up --build
#
# More followers: docker/followers.sh N writes an override file with followers
# 5..N (docker-compose -f docker/docker-compose.yml -f docker/followers.yml up).
# The launch file comes from launch_configs/ (mounted), chosen by CONVOY_CONFIG;
# it must describe at least as many robots as there are followers, plus R0.
#
# Variables: CONVOY_IMAGE (default convoy:latest), CONVOY_CONFIG (a file in
# launch_configs/), ROS_DOMAIN_ID, CONVOY_SUBNET (the network's /24),
# CONVOY_BRIDGE (the host's bridge name), CONVOY_OUT (where core writes
# trajectory.csv and metrics.json).
version: "2.4"

x-convoy: &convoy
  image: ${CONVOY_IMAGE:-convoy:latest}
  build:
    context: ..
    dockerfile: docker/Dockerfile
  environment:
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
    # DDS on the convoy network only, whatever else the container has.
    CONVOY_NETWORK_INTERFACE: eth0
    # How the nodes subscribe to odometry and commands (see docs/across-machines.md, QoS under loss).
    CONVOY_CONTROL_QOS: ${CONVOY_CONTROL_QOS:-best_effort:10}
  volumes:
    - ../launch_configs:/etc/convoy/launch_configs:ro
  init: true
  stop_signal: SIGINT
  stop_grace_period: 15s
  # NET_ADMIN lets the fault harness impose packet loss with nftables inside;
  # SYS_NICE lets the control nodes run above ordinary work (their --nice).
  cap_add: [NET_ADMIN, SYS_NICE]

services:
  core:
    <<: *convoy
    command: ["launch", "/etc/convoy/launch_configs/${CONVOY_CONFIG:-compose-circle.yaml}",
              "--nodes", "plant,leader", "--duration", "${CONVOY_DURATION_SECS:-86400}", "--out", "/out", "--quiet"]
    volumes:
      - ../launch_configs:/etc/convoy/launch_configs:ro
      - ${CONVOY_OUT:-./out}:/out
    networks:
      convoy: {ipv4_address: "${CONVOY_SUBNET_PREFIX:-172.28.5}.10"}
  follower1: &follower
    <<: *convoy
    command: ["follower", "--robot", "1", "--config", "/etc/convoy/launch_configs/${CONVOY_CONFIG:-compose-circle.yaml}"]
    networks:
      convoy: {ipv4_address: "${CONVOY_SUBNET_PREFIX:-172.28.5}.11"}
  follower2:
    <<: *follower
    command: ["follower", "--robot", "2", "--config", "/etc/convoy/launch_configs/${CONVOY_CONFIG:-compose-circle.yaml}"]
    networks:
      convoy: {ipv4_address: "${CONVOY_SUBNET_PREFIX:-172.28.5}.12"}
  follower3:
    <<: *follower
    command: ["follower", "--robot", "3", "--config", "/etc/convoy/launch_configs/${CONVOY_CONFIG:-compose-circle.yaml}"]
    networks:
      convoy: {ipv4_address: "${CONVOY_SUBNET_PREFIX:-172.28.5}.13"}
  follower4:
    <<: *follower
    command: ["follower", "--robot", "4", "--config", "/etc/convoy/launch_configs/${CONVOY_CONFIG:-compose-circle.yaml}"]
    networks:
      convoy: {ipv4_address: "${CONVOY_SUBNET_PREFIX:-172.28.5}.14"}

networks:
  convoy:
    # Not `internal: true`: Docker's isolation rules for internal networks drop
    # every packet whose destination is outside the subnet, multicast included,
    # and DDS discovery is multicast. The nodes use eth0 only (above) and send
    # only to the convoy's multicast group and its members.
    driver: bridge
    driver_opts:
      com.docker.network.bridge.name: ${CONVOY_BRIDGE:-convoy0}
    ipam:
      config:
        - subnet: "${CONVOY_SUBNET_PREFIX:-172.28.5}.0/24"
          ip_range: "${CONVOY_SUBNET_PREFIX:-172.28.5}.0/25"
