#!/usr/bin/env bash
# The recordings as a user sees them: a tiny training's run.rrd, an evaluation's eval.rrd, a
# multi-agent evaluation's eval.rrd and a tiny comparison's comparison.rrd are checked with `rerun rrd verify`, rendered in the real
# rerun web viewer (rerun-sdk 0.36.3, the SDK version the workbench writes) by headless
# Chromium, and their views checked pixel by pixel (.ci/viewer_check.py).
#
# Installs what it needs on a fresh machine: Debian's chromium (apt-get), and a venv with
# rerun-sdk, numpy and Pillow under $VIEWER_TOOLS (default ~/.cache/workbench-viewer).
# Screenshots are kept in $VIEWER_SHOTS (default ~/.cache/workbench-viewer/screenshots).
# usage: .ci/viewer.sh [WORKBENCH_BINARY]
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(readlink -f "${1:-${CARGO_TARGET_DIR:-target}/release/workbench}")
tools=${VIEWER_TOOLS:-$HOME/.cache/workbench-viewer}
shots=${VIEWER_SHOTS:-$tools/screenshots}

if ! command -v chromium >/dev/null 2>&1; then
  echo "== installing chromium (apt-get)"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi
if [ ! -x "$tools/venv/bin/rerun" ]; then
  echo "== installing rerun-sdk 0.36.3 into $tools/venv"
  python3 -m venv "$tools/venv"
  "$tools/venv/bin/pip" install -q rerun-sdk==0.36.3 numpy pillow websocket-client
fi
export PATH="$tools/venv/bin:$PATH"
rerun analytics disable >/dev/null 2>&1 || true

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$shots"

echo "== recordings"
# A tiny training: four validation points, so every training plot has a line.
"$bin" -q run static_circle --steps 65536 --seed 1 --out "$work/run" \
  --set run.eval_every=16384 --set run.eval_episodes=20 >/dev/null
# An evaluation of the shipped moving_stochastic policy (its 500 episodes).
"$bin" -q eval moving_stochastic --out "$work/eval" >/dev/null
# A multi-agent evaluation: the shipped multi_circle_8 policy, three episodes.
"$bin" -q eval multi_circle_8 --set evaluation.protocol.episodes=3 --out "$work/multi" >/dev/null
# A comparison of two variants, one seed each.
"$bin" -q compare static_circle --variant paper --variant strong_goal:reward.c_g=0.014 \
  --seeds 1 --steps 32768 --out "$work/compare" >/dev/null

status=0
for kind in run eval multi compare; do
  case $kind in
    run) rrd=$work/run/run.rrd ;;
    eval) rrd=$work/eval/eval.rrd ;;
    multi) rrd=$work/multi/eval.rrd ;;
    compare) rrd=$work/compare/comparison.rrd ;;
  esac
  echo "== rerun rrd verify $kind ($(du -h "$rrd" | cut -f1))"
  rerun rrd verify "$rrd" || status=1
  python3 .ci/viewer_check.py "$kind" "$rrd" "$shots/$kind.png" || status=1
done
echo "screenshots: $shots"
exit $status
