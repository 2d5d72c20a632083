#!/usr/bin/env bash
# Writes docker/followers.yml: followers 5..N for docker-compose.yml, which
# holds followers 1-4. The launch file (CONVOY_CONFIG) must have N+1 robots.
#   docker/followers.sh 8 && docker-compose -f docker/docker-compose.yml -f docker/followers.yml up
# With --plant-per-robot each new container also runs its robot's plant (use
# it with docker/plant-per-robot.yml).
set -euo pipefail
n="${1:?usage: docker/followers.sh N [--plant-per-robot] (N ≥ 5)}"
[ "$n" -ge 5 ] && [ "$n" -le 100 ] || { echo "followers.sh: N = $n is out of range: allowed 5 to 100" >&2; exit 2; }
per_robot=false
case "${2:-}" in
  "") ;;
  --plant-per-robot) per_robot=true ;;
  *) echo "followers.sh: unknown option ${2}; allowed --plant-per-robot" >&2; exit 2 ;;
esac
out="$(dirname "$0")/followers.yml"
{
  echo 'version: "2.4"'
  echo 'services:'
  for i in $(seq 5 "$n"); do
    if $per_robot; then
      command="[\"launch\", \"/etc/convoy/launch_configs/\${CONVOY_CONFIG:-compose-circle.yaml}\", \"--plant-per-robot\", \"--nodes\", \"plant_$i,follower_$i\", \"--duration\", \"\${CONVOY_DURATION_SECS:-86400}\", \"--quiet\"]"
    else
      command="[\"follower\", \"--robot\", \"$i\", \"--config\", \"/etc/convoy/launch_configs/\${CONVOY_CONFIG:-compose-circle.yaml}\"]"
    fi
    cat <<YAML
  follower$i:
    extends: {file: docker-compose.yml, service: follower1}
    command: $command
    networks:
      convoy: {ipv4_address: "\${CONVOY_SUBNET_PREFIX:-172.28.5}.$((10 + i))"}
YAML
  done
} > "$out"
echo "wrote $out: followers 5 to $n"
