#!/usr/bin/env bash
# Every check CI runs: formatting, lints, docs, the Rust tests and the Python wheel's tests.
# Needs only Rust and Python 3.11 with pip; everything else is installed by the steps below.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== cargo fmt --check"
cargo fmt --all -- --check

# The release wheel compiles in its own build directory beside everything below (on two cores
# the Rust checks leave one core idle much of the time); its tests run at the end.
wheel_pid=""
if [ -x scripts/test-python.sh ]; then
  mkdir -p target
  echo "== python wheel: building in the background (log: target/wheel-build.log)"
  TPGP_STAGE=build TPGP_WHEEL_TARGET="$PWD/target/wheel" setsid scripts/test-python.sh \
    > target/wheel-build.log 2>&1 &
  wheel_pid=$!
  # Its own process group, so that a failing check below stops the whole build with it.
  trap 'kill -- "-$wheel_pid" 2>/dev/null || true' EXIT
fi

echo "== cargo clippy (all targets, warnings are errors)"
cargo clippy --workspace --all-targets -- -D warnings

echo "== cargo doc (warnings are errors)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet

echo "== tools venv (independent MCAP readers and the ROS writers the input tests record with)"
tools="target/tools-venv"
[ -x "$tools/bin/python" ] || python3 -m venv "$tools"
"$tools/bin/python" -m pip install --quiet mcap mcap-ros2-support rosbags
export TPGP_PYTHON="$PWD/$tools/bin/python" TPGP_REQUIRE_PYTHON_MCAP=1

echo "== cargo test"
cargo test --workspace

if [ -n "$wheel_pid" ]; then
  echo "== python wheel tests"
  if ! wait "$wheel_pid"; then
    tail -n 60 target/wheel-build.log >&2
    echo "building the wheel failed; full log: target/wheel-build.log" >&2
    exit 1
  fi
  trap - EXIT
  cat target/wheel-build.log
  TPGP_STAGE=test scripts/test-python.sh
fi
