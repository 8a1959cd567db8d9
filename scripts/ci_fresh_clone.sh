#!/usr/bin/env bash
# Run .ci/run as CI does: a fresh clone of HEAD in a temporary folder, with
# ../shared beside it and CI=true. The clone (and its ~6.5 GiB .venv) is
# removed afterwards, pass or fail: leftover clones fill the disk that CI's own
# install needs on this same machine.
#
#   scripts/ci_fresh_clone.sh [--keep]    # --keep: leave the clone for a look
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
KEEP=0
[[ "${1:-}" == --keep ]] && KEEP=1
[[ -d "$ROOT/../shared" ]] || { echo "ci_fresh_clone: no ../shared beside $ROOT" >&2; exit 2; }

WORK="$(mktemp -d "${TMPDIR:-/tmp}/hmp_ros-ci.XXXXXX")"
cleanup() {
    if (( KEEP )); then
        echo "ci_fresh_clone: clone kept in $WORK/hmp_ros"
    else
        rm -rf "$WORK"
    fi
}
trap cleanup EXIT
git clone -q "$ROOT" "$WORK/hmp_ros"
ln -s "$(cd "$ROOT/../shared" && pwd)" "$WORK/shared"
echo "ci_fresh_clone: $(git -C "$WORK/hmp_ros" log --oneline -1) in $WORK"
cd "$WORK/hmp_ros"
CI=true bash .ci/run </dev/null
