#!/usr/bin/env bash
# The commands behind the result tables of README.md and models/MODEL_CARD.md:
# every experiment on the test split of the shared data, with the shipped model.
#
#     scripts/reproduce_results.sh [OUT_DIR]       # default out/results
#
# Run from the repository root after `make venv`; HMP_DATA overrides the data
# directory; CROSSING_WINDOWS=N limits the crossing experiment to N windows
# (each takes about 40 s per variant on one CPU core; default: all).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/results}
DATA=${HMP_DATA:-../shared/data/bandai-namco-2}
HMP=.venv/bin/hmp
LIMIT=()
[[ -n "${CROSSING_WINDOWS:-}" ]] && LIMIT=(--max-windows "$CROSSING_WINDOWS")

$HMP evaluate --experiment forecast --data "$DATA" --out "$OUT/forecast"
$HMP evaluate --experiment reaching --out "$OUT/reaching" \
    --data "$DATA/raise-up-right-hand.tar.xz" "$DATA/raise-up-left-hand.tar.xz" "$DATA/raise-up-both-hands.tar.xz"
$HMP evaluate --experiment obstacle --out "$OUT/obstacle" \
    --data "$DATA/walk.tar.xz" "$DATA/walk-turn-left.tar.xz" "$DATA/walk-turn-right.tar.xz"
$HMP evaluate --experiment crossing --out "$OUT/crossing" ${LIMIT[@]+"${LIMIT[@]}"} \
    --data "$DATA/walk.tar.xz"
