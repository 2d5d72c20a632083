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

if ! command -v chromium >/dev/null; then
  step "headless Chromium for the report page test (Debian's chromium)"
  if [ "$(id -u)" = 0 ]; then
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends chromium >/dev/null \
      || { apt-get update >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends chromium >/dev/null; }
  else
    sudo DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends chromium >/dev/null
  fi
fi

step "cargo fmt --check"
cargo fmt --all --check

step "cargo clippy -D warnings"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "benchmarks, once each in test mode (a smoke run, not a measurement)"
cargo bench --workspace --benches --locked -- --test

step "cargo doc -D warnings"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked

step "cargo test"
cargo test --workspace --locked
