#!/usr/bin/env bash
# Build a minimal local base image (Debian bookworm + Python 3.11) for machines with a
# Docker Engine but no container registry. Cached: does nothing if the image exists.
#   docker/build-base-image.sh [IMAGE]   (default islandgp-base:bookworm)
set -euo pipefail
IMAGE=${1:-islandgp-base:bookworm}
if docker image inspect "$IMAGE" >/dev/null 2>&1; then
  echo "base image $IMAGE is cached"; exit 0
fi
if ! command -v mmdebstrap >/dev/null; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mmdebstrap >/dev/null
fi
start=$(date +%s)
mmdebstrap --variant=minbase --quiet \
  --include=python3,python3-venv,python3-pip,ca-certificates,libgomp1 \
  --aptopt='APT::Install-Recommends "false"' \
  --customize-hook='rm -rf "$1"/var/cache/apt/archives/*.deb "$1"/var/lib/apt/lists/*' \
  bookworm - | docker import --change 'CMD ["/bin/bash"]' - "$IMAGE" >/dev/null
echo "built base image $IMAGE in $(( $(date +%s) - start )) s"
