#!/usr/bin/env bash
# The Python binding (python/): a venv cached under ~/.cache (created on a fresh machine), the
# extension built by maturin into it (release profile, the shared cargo target folder: on top of
# the workbench's own build only pyo3 and the binding compile), then its pytest suite, which
# also runs the built `workbench` binary to compare against.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/workbench-target}"
export CARGO_TERM_COLOR=never
venv="${WORKBENCH_PYTHON_VENV:-$HOME/.cache/workbench-python/venv}"

echo "== python venv ($venv)"
if [ ! -x "$venv/bin/python" ]; then
    mkdir -p "$(dirname "$venv")"
    "${PYTHON:-python3}" -m venv "$venv"
fi
# Versions the suite was written against (numpy-only loading: no torch).
"$venv/bin/python" -m pip install -q --disable-pip-version-check \
    "maturin==1.16.0" "gymnasium==1.4.0" "numpy==2.4.6" "pytest==9.2.0" "safetensors==0.8.0" \
    "pettingzoo==1.28.0"

echo "== cargo build --release (the binary the tests compare with)"
cargo build --release -q

echo "== cargo clippy -p uas_workbench (the binding's crate; the root's are linted by .ci/run)"
cargo clippy --release -q -p uas_workbench --all-targets -- -D warnings

echo "== maturin develop --release (uas_workbench into the venv)"
(
    cd python
    VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" maturin develop --release -q
)

echo "== pytest python/tests"
WORKBENCH_BIN="$CARGO_TARGET_DIR/release/workbench" "$venv/bin/python" -m pytest python/tests -q -p no:cacheprovider
