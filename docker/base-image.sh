#!/usr/bin/env bash
# Builds the local base image the tests build convoy's images on, on machines
# that cannot pull from a registry: a Debian bookworm root file system made by
# debootstrap (minbase, plus the fault-injection tools nftables and iproute2,
# and libssl3, which convoy links for DDS Security and its keystores),
# imported as the image convoy-base:bookworm. Built once and cached by tag.
#
#   docker/base-image.sh [TAG]            # default convoy-base:bookworm
#   CONVOY_DEBIAN_MIRROR=http://... docker/base-image.sh
#
# Users on ordinary machines do not need it: docker/Dockerfile defaults to the
# public images rust:1.95-slim-bookworm and debian:bookworm-slim.
set -euo pipefail
tag="${1:-convoy-base:bookworm}"
if docker image inspect "$tag" >/dev/null 2>&1; then
  echo "base image $tag: cached"
  exit 0
fi
mirror="${CONVOY_DEBIAN_MIRROR:-}"
if [ -z "$mirror" ]; then
  # The mirror this host's apt uses, so that the image needs no other network.
  mirror="$(grep -hoE '^(URIs:|deb) +https?://[^ ]+' /etc/apt/sources.list /etc/apt/sources.list.d/*.sources 2>/dev/null \
    | grep -v security | head -1 | awk '{print $2}' || true)"
  mirror="${mirror:-http://deb.debian.org/debian}"
fi
command -v debootstrap >/dev/null || { echo "base-image.sh: debootstrap is missing (apt-get install debootstrap)" >&2; exit 1; }
root="$(mktemp -d /tmp/convoy-rootfs.XXXXXX)"
trap 'rm -rf "$root"' EXIT
echo "base image $tag: debootstrap bookworm from $mirror"
debootstrap --variant=minbase --include=nftables,iproute2,procps,libssl3 bookworm "$root" "$mirror" >/dev/null
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
tar -C "$root" -c . | docker import --change 'CMD ["/bin/bash"]' - "$tag" >/dev/null
echo "base image $tag: built ($(docker image inspect "$tag" --format '{{.Size}}') bytes)"
