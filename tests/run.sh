#!/usr/bin/env bash
# Runs every check and every test of convoy, from a fresh machine.
# It installs what the tests need, then: cargo fmt --check, clippy with
# -D warnings, every test (unit, per-crate, process-level, interoperability),
# the benchmarks once in test mode, and cargo doc with -D warnings.
# .ci/run calls exactly this script.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }

step "toolchain components"
if command -v rustup >/dev/null; then
  rustup component list --installed 2>/dev/null | grep -q '^rustfmt' || rustup component add rustfmt
  rustup component list --installed 2>/dev/null | grep -q '^clippy' || rustup component add clippy
fi

if [ -x tests/interop/setup.sh ]; then
  step "interoperability peers (pinned rclpy venvs)"
  tests/interop/setup.sh
fi

# Pinned to the bookworm build the report test was written against; if the
# mirror has moved on (a security update), the current build is taken instead.
CHROMIUM_VERSION="156.0.8078.149-1~deb12u1"
if ! command -v chromium >/dev/null; then
  step "headless Chromium for the report page test (Debian's chromium $CHROMIUM_VERSION)"
  sudo=""; [ "$(id -u)" = 0 ] || sudo="sudo"
  apt_install() { $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "$@" >/dev/null; }
  apt_install "chromium=$CHROMIUM_VERSION" || { $sudo apt-get update >/dev/null; apt_install "chromium=$CHROMIUM_VERSION" || apt_install chromium; }
fi

if ! command -v debootstrap >/dev/null; then
  step "debootstrap, for the container tests' local base image (docker/base-image.sh)"
  sudo=""; [ "$(id -u)" = 0 ] || sudo="sudo"
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends debootstrap >/dev/null \
    || { $sudo apt-get update >/dev/null; $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends debootstrap >/dev/null; }
fi

if ! pkg-config --exists openssl 2>/dev/null; then
  step "OpenSSL headers and pkg-config, for DDS Security (RustDDS) and convoy keystore"
  sudo=""; [ "$(id -u)" = 0 ] || sudo="sudo"
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends libssl-dev pkg-config >/dev/null \
    || { $sudo apt-get update >/dev/null; $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends libssl-dev pkg-config >/dev/null; }
fi

if [ ! -e /usr/lib/x86_64-linux-gnu/faketime/libfaketimeMT.so.1 ]; then
  step "libfaketime, for the tests of clocks that disagree (tests/clocks.rs)"
  sudo=""; [ "$(id -u)" = 0 ] || sudo="sudo"
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends faketime >/dev/null \
    || { $sudo apt-get update >/dev/null; $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends faketime >/dev/null; }
fi

step "cargo fmt --check"
cargo fmt --all --check

step "cargo clippy -D warnings"
cargo clippy --workspace --all-targets --locked -- -D warnings

# In the test profile: the benchmarks' code runs once, without building the
# whole workspace again with the release profile's fat LTO (minutes, for a smoke run).
step "benchmarks, once each in test mode (a smoke run, not a measurement)"
cargo test --workspace --benches --locked

step "cargo doc -D warnings"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked

step "cargo test"
cargo test --workspace --locked
