# Sourced by tests/run.sh and tests/soak.sh: clippy as the workspace's
# compiler wrapper, with its lints as errors. Each crate is compiled once,
# with clippy's lints, into the artefacts the tests run (dependencies by
# rustc alone, their lints capped, as `cargo clippy` does). Both scripts set
# the same variables, so that a soak reuses run.sh's build: cargo rebuilds
# whatever was compiled under another wrapper.
CLIPPY_DRIVER="$(rustc --print sysroot)/bin/clippy-driver"
[ -x "$CLIPPY_DRIVER" ] || { echo "$0: $CLIPPY_DRIVER is missing (rustup component add clippy)" >&2; exit 1; }
export RUSTC_WORKSPACE_WRAPPER="$CLIPPY_DRIVER"
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
