#!/usr/bin/env bash
# Build the tpgp wheel the way a user installs it (`pip install ./crates/tpgp-py`, maturin via
# the pyproject's build-system) into a FRESH virtual environment, then run the pytest suite in
# tests/python/. Needs Rust, Python >= 3.11 with pip, and PyPI.
#
# Environment:
#   PYTHON           interpreter for the venv (default: python3)
#   TPGP_VENV        where the venv goes (default: target/py-venv; removed first)
#   TPGP_BIN         the `tpgp` CLI to compare with (default: build target/debug/tpgp)
#   TPGP_SKIP_CLI=1  do not build the CLI (the CLI <-> Python parity tests then skip)
#   TPGP_WHEEL_PROFILE  cargo profile of the wheel (default: release, as a user builds it)
#   TPGP_WHEEL_TARGET   cargo build directory of the wheel (default: target)
#   TPGP_STAGE       build: only make the venv and install the wheel; test: only run the tests,
#                    in the venv a build stage made; unset: both.
#   extra arguments are passed to pytest (e.g. -k rollout -x)
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

python="${PYTHON:-python3}"
venv="${TPGP_VENV:-$root/target/py-venv}"
vpy="$venv/bin/python"
stage="${TPGP_STAGE:-all}"

build_wheel() {
    echo "== fresh venv at $venv"
    rm -rf "$venv"
    "$python" -m venv "$venv"
    "$vpy" -m pip install --quiet numpy pytest mypy

    # By default the wheel is built as a user's `pip install` builds it (release profile).
    # TPGP_WHEEL_PROFILE=dev with TPGP_WHEEL_TARGET=target reuses what `cargo test` compiled
    # (scripts/test.sh does that).
    local profile="${TPGP_WHEEL_PROFILE:-release}" target="${TPGP_WHEEL_TARGET:-$root/target}"
    echo "== pip install ./crates/tpgp-py (maturin, $profile profile, build directory $target)"
    mkdir -p "$target"
    local log="$target/pip-install-tpgp.log" pep517_args=""
    [[ "$profile" == release ]] || pep517_args="--profile $profile"
    if ! CARGO_TARGET_DIR="$target" MATURIN_PEP517_ARGS="$pep517_args" \
        "$vpy" -m pip install --verbose ./crates/tpgp-py > "$log" 2>&1; then
        tail -n 80 "$log" >&2
        echo "pip install ./crates/tpgp-py failed; full log: $log" >&2
        exit 1
    fi
    grep -E "Finished |Built wheel|Successfully installed" "$log" || true
    "$vpy" -c "import tpgp, sys; print('installed tpgp', tpgp.__version__, 'from', tpgp.__file__)" \
        || { echo "tpgp did not install" >&2; exit 1; }
}

run_tests() {
    [[ -x "$vpy" ]] || { echo "no venv at $venv: run the build stage first" >&2; exit 1; }
    if [[ "${TPGP_SKIP_CLI:-0}" != 1 && -z "${TPGP_BIN:-}" ]]; then
        # The binary `cargo test --workspace` builds (CARGO_BIN_EXE_tpgp): after the README's
        # test command this builds nothing. `cargo build -p tpgp-cli` would resolve features
        # differently and recompile the dependencies (about 11 minutes on 2 cores).
        echo "== cargo test --workspace --no-run (the CLI for the CLI <-> Python parity tests)"
        cargo test --workspace --no-run --quiet
        export TPGP_BIN="${CARGO_TARGET_DIR:-$root/target}/debug/tpgp"
    fi
    echo "== pytest tests/python"
    # Run from the repository root: no `tpgp` directory there shadows the installed package.
    exec "$vpy" -m pytest -p no:cacheprovider tests/python "$@"
}

case "$stage" in
    build) build_wheel ;;
    test) run_tests "$@" ;;
    all) build_wheel && run_tests "$@" ;;
    *) echo "TPGP_STAGE must be build, test or unset, not '$stage'" >&2; exit 2 ;;
esac
