# convoy in containers: one image holds the `convoy` binary and the launch
# files; docker-compose.yml runs it as the plant and leader in one container
# and one container per follower.
#
# Users build it from the public images (the defaults):
#   docker build -f docker/Dockerfile -t convoy:latest .
# Machines without a registry (convoy's CI) build the same runtime on a locally
# made base, with a binary built on the host, by choosing the `prebuilt` stage:
#   docker/base-image.sh
#   docker build -f docker/Dockerfile --target prebuilt \
#     --build-arg RUNTIME_IMAGE=convoy-base:bookworm \
#     --build-arg PREBUILT=target/release/convoy -t convoy:latest .
# The stages are ordered so that the classic builder stops at `prebuilt`
# without touching the Rust image.

ARG RUST_IMAGE=rust:1.95-slim-bookworm
ARG RUNTIME_IMAGE=debian:bookworm-slim

# What every convoy image holds besides the binary.
FROM ${RUNTIME_IMAGE} AS base
COPY launch_configs /etc/convoy/launch_configs
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
WORKDIR /var/lib/convoy
ENTRYPOINT ["/usr/local/bin/convoy"]
CMD ["--help"]

# The runtime with a binary from the build context (built on a bookworm host).
FROM base AS prebuilt
ARG PREBUILT=target/release/convoy
COPY ${PREBUILT} /usr/local/bin/convoy

# Build the workspace.
FROM ${RUST_IMAGE} AS build
# OpenSSL, for DDS Security (RustDDS) and convoy keystore.
RUN apt-get update && apt-get install -y --no-install-recommends pkg-config libssl-dev \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin convoy

# The runtime users get by default: the slim image and the built binary.
FROM base AS runtime
RUN apt-get update && apt-get install -y --no-install-recommends libssl3 && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/convoy /usr/local/bin/convoy
