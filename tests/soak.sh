#!/usr/bin/env bash
# Runs one process-level test binary N times and says how often it passed,
# and, for each run, the figure that came closest to its bound: the tests
# print what they measured against what they assert as `figure: NAME = VALUE
# (bound BOUND, P % of it)` (tests/common/mod.rs, `figure`).
#
#   tests/soak.sh [--load] TEST N [FILTER]
#
#   TEST    a file of tests/ without .rs: security, clocks, ros_nodes, docker, ...
#   N       how many runs
#   FILTER  only the tests whose names contain it (as `cargo test FILTER`)
#   --load  two busy loops, one per core, for the whole soak: a busy machine
#
# Each run keeps its directories (logs, bags, reports; CONVOY_TEST_KEEP) under
# target/soak/TEST-<time>/run-K, so a failure can be read afterwards. Exits 0
# only if every run passed. A flaky test is a defect: this finds it, it does
# not retry it.
set -euo pipefail
cd "$(dirname "$0")/.."

load=0
if [ "${1:-}" = "--load" ]; then load=1; shift; fi
test_name="${1:?usage: tests/soak.sh [--load] TEST N [FILTER]}"
runs="${2:?usage: tests/soak.sh [--load] TEST N [FILTER]}"
filter="${3:-}"
[ -f "tests/$test_name.rs" ] || { echo "soak.sh: no tests/$test_name.rs" >&2; exit 2; }
case "$runs" in ''|*[!0-9]*) echo "soak.sh: N = $runs: allowed a whole number of runs, 1 or more" >&2; exit 2 ;; esac
[ "$runs" -ge 1 ] || { echo "soak.sh: N = $runs: allowed 1 or more" >&2; exit 2; }

# The binary, built once (cargo prints its path), as tests/run.sh builds it.
. tests/clippy-env.sh
binary="$(cargo test --workspace --locked --test "$test_name" --no-run 2>&1 | sed -n 's/.*Executable .*(\(.*\))$/\1/p' | tail -1)"
[ -x "$binary" ] || { echo "soak.sh: could not build tests/$test_name.rs" >&2; exit 2; }

dir="target/soak/$test_name-$(date -u +%Y%m%dT%H%M%SZ)"
mkdir -p "$dir"
busy=()
cleanup() { for p in "${busy[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT
if [ "$load" = 1 ]; then
  for _ in $(seq "$(nproc)"); do (while :; do :; done) & busy+=($!); done
fi

passed=0
printf 'soak of tests/%s.rs%s, %d runs, load: %s; logs in %s\n' "$test_name" "${filter:+ ($filter)}" "$runs" \
  "$([ "$load" = 1 ] && echo "$(nproc) busy loops" || echo none)" "$dir"
for k in $(seq "$runs"); do
  run="$dir/run-$k"
  mkdir -p "$run"
  start=$(date +%s)
  set +e
  # shellcheck disable=SC2086
  CONVOY_TEST_KEEP=1 TMPDIR="$PWD/$run" "$binary" $filter --nocapture --test-threads=1 >"$run/output.log" 2>&1
  rc=$?
  set -e
  secs=$(( $(date +%s) - start ))
  worst="$({ grep -ho 'figure: .*' "$run/output.log" || true; } | awk '
    { if (match($0, /, [0-9.]+ % of it/)) { p = substr($0, RSTART + 2, RLENGTH - 2) + 0; if (p >= best) { best = p; line = $0 } } }
    END { if (line != "") print substr(line, 9); else print "(no figures)" }')"
  if [ "$rc" = 0 ]; then passed=$((passed + 1)); verdict=passed; else verdict="FAILED ($(grep -m1 -A1 'panicked at' "$run/output.log" | tail -1 | cut -c1-160))"; fi
  printf 'run %d: %s in %d s; worst figure: %s\n' "$k" "$verdict" "$secs" "$worst"
done
printf '%s: %d of %d passed (load: %s)\n' "$test_name" "$passed" "$runs" "$([ "$load" = 1 ] && echo "$(nproc) busy loops" || echo none)"
[ "$passed" = "$runs" ]
