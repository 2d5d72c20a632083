#!/usr/bin/env bash
# Installs the real ROS 2 peers the interoperability tests talk to: rclpy for
# Kilted and for Jazzy (LTS), each with Fast DDS, in its own Python 3.11 venv,
# from the pinned requirement files beside this script. Idempotent: a venv whose
# requirements have not changed is kept.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
python="${CONVOY_PYTHON:-}"
if [ -z "$python" ]; then
  for p in python3.11 python3; do
    if command -v "$p" >/dev/null && "$p" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
      python="$p"; break
    fi
  done
fi
[ -n "$python" ] || { echo "setup.sh: the ROS 2 wheels need Python 3.11; set CONVOY_PYTHON" >&2; exit 1; }

# The Kilted venv also holds the independent bag readers (rosbags, mcap with
# mcap-ros2-support), pinned in requirements-bags.txt.
for distro in kilted jazzy; do
  venv="$root/.venv-$distro"
  reqs=("$here/requirements-$distro.txt")
  [ "$distro" = kilted ] && reqs+=("$here/requirements-bags.txt")
  stamp="$venv/.requirements.sha256"
  want="$(cat "${reqs[@]}" | sha256sum | cut -d' ' -f1)"
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    echo "venv $distro: up to date"
    continue
  fi
  echo "venv $distro: installing $(cat "${reqs[@]}" | grep -c .) pinned packages"
  rm -rf "$venv"
  "$python" -m venv "$venv"
  args=()
  for r in "${reqs[@]}"; do args+=(-r "$r"); done
  "$venv/bin/pip" install --quiet --disable-pip-version-check --no-input "${args[@]}"
  echo "$want" > "$stamp"
done
