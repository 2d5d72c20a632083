# One plant per robot: each robot's container runs its own robot's plant
# beside its follower, standing in for that robot's base driver, stamping
# its odometry on its own clock. core keeps the leader, robot 0's plant and
# the launcher's monitor (trajectory.csv and metrics.json in CONVOY_OUT).
#
#   docker-compose -f docker/docker-compose.yml -f docker/plant-per-robot.yml up
#
# More robots: docker/followers.sh N --plant-per-robot, then add
# -f docker/followers.yml after this file.
version: "2.4"

services:
  core:
    command: ["launch", "/etc/convoy/launch_configs/${CONVOY_CONFIG:-compose-circle.yaml}", "--plant-per-robot",
              "--nodes", "plant_0,leader", "--duration", "${CONVOY_DURATION_SECS:-86400}", "--out", "/out", "--quiet"]
  follower1:
    command: ["launch", "/etc/convoy/launch_configs/${CONVOY_CONFIG:-compose-circle.yaml}", "--plant-per-robot",
              "--nodes", "plant_1,follower_1", "--duration", "${CONVOY_DURATION_SECS:-86400}", "--quiet"]
  follower2:
    command: ["launch", "/etc/convoy/launch_configs/${CONVOY_CONFIG:-compose-circle.yaml}", "--plant-per-robot",
              "--nodes", "plant_2,follower_2", "--duration", "${CONVOY_DURATION_SECS:-86400}", "--quiet"]
  follower3:
    command: ["launch", "/etc/convoy/launch_configs/${CONVOY_CONFIG:-compose-circle.yaml}", "--plant-per-robot",
              "--nodes", "plant_3,follower_3", "--duration", "${CONVOY_DURATION_SECS:-86400}", "--quiet"]
  follower4:
    command: ["launch", "/etc/convoy/launch_configs/${CONVOY_CONFIG:-compose-circle.yaml}", "--plant-per-robot",
              "--nodes", "plant_4,follower_4", "--duration", "${CONVOY_DURATION_SECS:-86400}", "--quiet"]
