#!/usr/bin/env bash
# The book (docs/): mdbook (crates.io, pinned, installed once into ~/.cache/workbench-tools,
# like the cargo target folder outside the clone), the generated reference pages current,
# and every relative link of the book and the README pointing at a file that exists.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/workbench-target}"
tools="$HOME/.cache/workbench-tools"
MDBOOK_VERSION=0.4.52

if ! "$tools/bin/mdbook" --version 2>/dev/null | grep -q "v$MDBOOK_VERSION"; then
    echo "== installing mdbook $MDBOOK_VERSION into $tools"
    CARGO_TARGET_DIR="$tools/target" cargo install --locked --quiet mdbook \
        --version "$MDBOOK_VERSION" --root "$tools" --no-default-features --features search
fi

echo "== the generated reference is current (workbench reference --check)"
"$CARGO_TARGET_DIR/release/workbench" reference --check

echo "== mdbook build docs"
"$tools/bin/mdbook" build docs

echo "== links of the book and the README"
python3 .ci/check_links.py README.md docs/src
