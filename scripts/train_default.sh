#!/usr/bin/env bash
# The exact command that trained the shipped model models/hmp_default.safetensors
# (see models/MODEL_CARD.md). Run from the repository root:
#
#     scripts/train_default.sh            # PYTHON=... HMP_DATA=... RUN_DIR=... to override
#
# Trains 3 x 256 on the training split of all Bandai-Namco-Research-Motiondataset-2
# archives on the CPU for at most 45 minutes, then copies the best checkpoint
# (lowest validation loss) into models/. The resumable latest state stays in RUN_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
HMP_DATA=${HMP_DATA:-../shared/data/bandai-namco-2}
RUN_DIR=${RUN_DIR:-runs/default}
mkdir -p "$RUN_DIR"

"$PYTHON" -m hmp_ros.cli train \
    --data "$HMP_DATA" \
    --out "$RUN_DIR/hmp_default.safetensors" \
    --hidden 256 --layers 3 \
    --batch 64 --lr 1e-3 --epochs 40 --max-minutes 45 \
    --val-fraction 0.1 --val-every 200 \
    --seed 0 --device cpu --threads 2 --no-progress

cp "$RUN_DIR/hmp_default.safetensors" models/hmp_default.safetensors
echo "shipped: models/hmp_default.safetensors"
