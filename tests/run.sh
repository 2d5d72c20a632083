#!/usr/bin/env bash
# Runs every check and every test of convoy, from a fresh machine, and says
# how long each phase took. .ci/run calls exactly this script.
#
#   1. the build's own prerequisites (rustfmt, clippy, OpenSSL's headers,
#      cargo-nextest);
#   2. cargo fmt --check;
#   3. at once, on the two cores:
#      - ONE build of every target (lib, bins, tests, benches) in the test
#        profile, with clippy as the compiler's wrapper so that its lints
#        (-D warnings) run on every target as it compiles: the build that
#        the lints, the benchmarks' smoke run and the tests share;
#      - the installs the tests need, pinned: the Kilted and Jazzy rclpy venvs
#        and the bag readers, Debian's chromium, debootstrap and faketime,
#        and the container tests' local base image;
#   4. every test (cargo-nextest: unit, per-crate, process-level,
#      interoperability, containers, the benchmarks once in test mode; see
#      .config/nextest.toml for what runs beside what), with cargo doc
#      -D warnings beside them at nice 19; then the doc tests.
# A failing test does not stop the phases after it; the exit code says whether all passed.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }
sudo=""; [ "$(id -u)" = 0 ] || sudo="sudo"
# Debian packages, installed if missing; the index is refreshed only if the
# first attempt fails (a fresh image's index can be stale).
apt_install() {
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "$@" >/dev/null \
    || { $sudo apt-get update >/dev/null; $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "$@" >/dev/null; }
}

# Each phase's wall time, printed at the end, whatever the outcome.
phases=()
suite_start=$(date +%s)
phase_start=$suite_start
phase_done() {
  local now; now=$(date +%s)
  phases+=("$(printf '%-58s %5d s' "$1" $((now - phase_start)))")
  phase_start=$now
}
report() {
  local rc=$?
  printf '\n==> phase times\n'
  for p in "${phases[@]}"; do printf '    %s\n' "$p"; done
  printf '    %-58s %5d s (%s)\n' "total" $(($(date +%s) - suite_start)) "$([ "$rc" = 0 ] && echo passed || echo "FAILED, exit $rc")"
}
trap report EXIT

step "toolchain components and the build's prerequisites"
if command -v rustup >/dev/null; then
  rustup component list --installed 2>/dev/null | grep -q '^rustfmt' || rustup component add rustfmt
  rustup component list --installed 2>/dev/null | grep -q '^clippy' || rustup component add clippy
fi
# OpenSSL headers and pkg-config, for DDS Security (RustDDS) and convoy keystore.
pkg-config --exists openssl 2>/dev/null || apt_install libssl-dev pkg-config
# cargo-nextest runs the tests; the machines of this project carry it, and
# it is built, pinned, where one does not.
NEXTEST_VERSION="0.9.143"
cargo nextest --version >/dev/null 2>&1 || cargo install --locked cargo-nextest --version "$NEXTEST_VERSION"
phase_done "toolchain components, OpenSSL headers, cargo-nextest"

step "cargo fmt --check"
cargo fmt --all --check
phase_done "cargo fmt --check"

# Clippy as the workspace's compiler wrapper (-D warnings): one build for
# the lints, the benchmarks' smoke run and the tests.
. tests/clippy-env.sh

logs="target/run-logs"
mkdir -p "$logs"
step "at once: the build (clippy -D warnings, every target) and the installs (logs in $logs)"
build() {
  local t0; t0=$(date +%s)
  cargo test --workspace --all-targets --locked --no-run
  echo "build and clippy: $(( $(date +%s) - t0 )) s"
}
installs() {
  local t0; t0=$(date +%s)
  # The rclpy venvs (pip) beside Debian's packages (apt): neither waits for the other.
  tests/interop/setup.sh &
  local venvs=$!
  # Pinned to the bookworm build the report test was written against; if the
  # mirror has moved on (a security update), the current build is taken instead.
  local chromium="chromium=156.0.8078.149-1~deb12u1"
  local want=()
  command -v chromium >/dev/null || want+=("$chromium")
  command -v debootstrap >/dev/null || want+=(debootstrap)
  [ -e /usr/lib/x86_64-linux-gnu/faketime/libfaketimeMT.so.1 ] || want+=(faketime)
  if [ "${#want[@]}" -gt 0 ]; then
    apt_install "${want[@]}" || { want=("${want[@]/$chromium/chromium}"); apt_install "${want[@]}"; }
  fi
  echo "Debian packages: $(( $(date +%s) - t0 )) s"
  # The container tests' base image (docker/base-image.sh keeps it cached by tag).
  docker/base-image.sh
  echo "container base image: $(( $(date +%s) - t0 )) s"
  wait "$venvs"
  echo "rclpy venvs: $(( $(date +%s) - t0 )) s"
}
build >"$logs/build.log" 2>&1 &
build_pid=$!
installs >"$logs/installs.log" 2>&1 &
installs_pid=$!
build_rc=0; wait "$build_pid" || build_rc=$?
installs_rc=0; wait "$installs_pid" || installs_rc=$?
grep -E '^build and clippy: ' "$logs/build.log" || true
grep -E '^(Debian packages|container base image|rclpy venvs): ' "$logs/installs.log" || true
if [ "$build_rc" != 0 ]; then
  tail -n 80 "$logs/build.log"
  echo "run.sh: the build or clippy failed (all of it in $logs/build.log)" >&2
  exit "$build_rc"
fi
if [ "$installs_rc" != 0 ]; then
  tail -n 40 "$logs/installs.log"
  echo "run.sh: an install failed (all of it in $logs/installs.log)" >&2
  exit "$installs_rc"
fi
phase_done "build + clippy, beside the installs"

# cargo doc runs beside the tests, at nice 19: the tests leave most of a
# core idle (the convoys run one at a time, at nice -10), and the kernel gives
# the documentation only what they leave. It starts once nextest has built
# and listed the tests, so that it never holds cargo's lock while nextest
# wants it.
step "every test (cargo nextest; .config/nextest.toml), and beside them cargo doc -D warnings (log in $logs/doc.log)"
rm -f "$logs/nextest.out" "$logs/nextest.done"
docs() {
  until grep -q 'Starting' "$logs/nextest.out" 2>/dev/null || [ -e "$logs/nextest.done" ]; do sleep 1; done
  local t0; t0=$(date +%s)
  RUSTDOCFLAGS="-D warnings" nice -n 19 cargo doc --workspace --no-deps --locked
  echo "cargo doc: $(( $(date +%s) - t0 )) s"
}
docs >"$logs/doc.log" 2>&1 &
docs_pid=$!
tests_rc=0
cargo nextest run --workspace --all-targets --locked --no-fail-fast 2>&1 | tee "$logs/nextest.out" || tests_rc=$?
touch "$logs/nextest.done"
phase_done "tests"
docs_rc=0; wait "$docs_pid" || docs_rc=$?
grep -E '^cargo doc: ' "$logs/doc.log" || true
if [ "$docs_rc" != 0 ]; then tail -n 40 "$logs/doc.log"; echo "run.sh: cargo doc failed (all of it in $logs/doc.log)" >&2; fi
phase_done "cargo doc (what was left of it after the tests)"

step "doc tests"
doctests_rc=0
cargo test --workspace --doc --locked || doctests_rc=$?
phase_done "doc tests"
[ "$tests_rc" = 0 ] && [ "$docs_rc" = 0 ] && [ "$doctests_rc" = 0 ] || exit 1
