#!/usr/bin/env bash
# Every check CI runs: formatting, lints, docs, the Rust tests and the Python wheel's tests.
# Needs only Rust and Python 3.11 with pip; everything else is installed by the steps below.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== cargo fmt --check"
cargo fmt --all -- --check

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

if [ -x scripts/test-python.sh ]; then
  # The wheel in the dev profile, in the build directory `cargo test` just filled: it reuses
  # the compiled dependencies instead of a release build with LTO beside everything above
  # (measured cold: 6.5 minutes of both cores on the 2-core machine). Same code; `pip install` builds a
  # user's in release.
  echo "== python wheel (dev profile) and its tests"
  TPGP_WHEEL_PROFILE=dev TPGP_WHEEL_TARGET="$PWD/target" scripts/test-python.sh
fi
