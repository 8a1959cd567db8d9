#!/usr/bin/env bash
# The exact commands that trained the shipped model models/hmp_default.safetensors
# (see models/MODEL_CARD.md). Run from the repository root:
#
#     scripts/train_default.sh            # PYTHON=... HMP_DATA=... RUN_DIR=... to override
#
# Two stages on the CPU, 3 x 256, training split of all seven
# Bandai-Namco-Research-Motiondataset-2 archives:
#   1. 45 minutes on the plain 2 s windows;
#   2. resumed (weights, optimiser, schedule) for 28 minutes with --still-start,
#      which adds windows that observe the person standing still before clips
#      that start at rest (the first frame held) and pads short clips the same
#      way: the situation of the reaching experiment, where the observed second
#      ends at the raise onset. Stage 1 alone never sees a motion set in from rest.
# The best checkpoint of stage 2 (lowest validation loss) is copied into models/.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-.venv/bin/python}
HMP_DATA=${HMP_DATA:-../shared/data/bandai-namco-2}
RUN_DIR=${RUN_DIR:-runs/default}
mkdir -p "$RUN_DIR"
COMMON=(--hidden 256 --layers 3 --batch 64 --lr 1e-3 --epochs 40
        --val-fraction 0.1 --val-every 200 --seed 0 --device cpu --threads 2 --no-progress)

"$PYTHON" -m hmp_ros.cli train --data "$HMP_DATA" --out "$RUN_DIR/stage1.safetensors" \
    "${COMMON[@]}" --max-minutes 45

"$PYTHON" -m hmp_ros.cli train --data "$HMP_DATA" --out "$RUN_DIR/stage2.safetensors" \
    --resume "$RUN_DIR/stage1.last.safetensors" "${COMMON[@]}" --max-minutes 28 --still-start

cp "$RUN_DIR/stage2.safetensors" models/hmp_default.safetensors
echo "shipped: models/hmp_default.safetensors"
