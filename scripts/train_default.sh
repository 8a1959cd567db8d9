#!/usr/bin/env bash
# The exact command that trained the shipped model models/hmp_default.safetensors
# (see models/MODEL_CARD.md). Run from the repository root:
#
#     scripts/train_default.sh            # PYTHON=... HMP_DATA=... RUN_DIR=... STEPS=... to override
#
# One stage on the CPU, 3 x 256 GRU with the velocity skip (the unit predicts a
# change of velocity), the training split of all seven
# Bandai-Namco-Research-Motiondataset-2 archives, every augmentation (mirror,
# segment scaling, time warp 0.8-1.25 x, input noise, vertical rotation) and
# --still-start (windows that observe the person standing before clips that
# start at rest), and the base-position term of the loss weighted 30 x
# (--position-weight 30, the model card's pw30). The configuration was picked on leave-one-style-out folds
# (scripts/leave_one_style_out.py, docs/results/loso), never on the test split.
# The input noise stays: without it the forecast and the first predicted frame
# are better on every held-out style, but a person standing still before a
# raise is predicted worse than zero velocity (the model card, "Without input
# noise"); AUGMENT=mirror,scale,warp trains that candidate.
# Batches depend only on the seed and the step, so a run stopped early resumes
# (--resume $RUN_DIR/hmp_default.last.safetensors) onto the same trajectory.
# The best checkpoint (lowest validation loss) is copied into models/.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-.venv/bin/python}
HMP_DATA=${HMP_DATA:-../shared/data/bandai-namco-2}
RUN_DIR=${RUN_DIR:-runs/default}
STEPS=${STEPS:-8000}      # the shipped checkpoint: step 8000, the lowest validation loss
THREADS=${THREADS:-2}     # torch threads; batches do not depend on it
AUGMENT=${AUGMENT:-all}   # mirror,scale,warp: the candidate without input noise (model card)
NOISE_FRACTION=${NOISE_FRACTION:-1}   # share of windows given the input noise (the model card's half8000: 0.5)
NOISE_SCALE=${NOISE_SCALE:-1}         # the noise's sigmas, times 2 mm / 0.005 rad (with NOISE_UNIFORM=1: the largest)
NOISE_UNIFORM=${NOISE_UNIFORM:-0}     # 1: each noisy window's scale uniform in [0, NOISE_SCALE]
NOISE_LEVEL_INPUT=${NOISE_LEVEL_INPUT:-0}   # 1: the network reads its history's noise level
NOISE_ANCHORED=${NOISE_ANCHORED:-0}         # 1: targets moved by the last observed frame's noise
POSITION_WEIGHT=${POSITION_WEIGHT:-30}      # the loss's base-position term (30: the shipped pw30; 1: the paper)
HIDDEN=${HIDDEN:-256}     # GRU units per layer
LAYERS=${LAYERS:-3}
SHIP_TO=${SHIP_TO-models/hmp_default.safetensors}    # where the best checkpoint is copied (SHIP_TO= : nowhere)
mkdir -p "$RUN_DIR"
EXTRA=()
if [ "$NOISE_UNIFORM" = 1 ]; then EXTRA+=(--noise-uniform); fi
if [ "$NOISE_LEVEL_INPUT" = 1 ]; then EXTRA+=(--noise-level-input); fi
if [ "$NOISE_ANCHORED" = 1 ]; then EXTRA+=(--noise-anchored); fi

"$PYTHON" -m hmp_ros.cli train --data "$HMP_DATA" --out "$RUN_DIR/hmp_default.safetensors" \
    --hidden "$HIDDEN" --layers "$LAYERS" --velocity-skip --batch 64 --lr 1e-3 --epochs 100 \
    --val-fraction 0.1 --val-every 500 --seed 0 --device cpu --threads "$THREADS" --no-progress \
    --still-start --augment "$AUGMENT" --noise-fraction "$NOISE_FRACTION" --noise-scale "$NOISE_SCALE" \
    --position-weight "$POSITION_WEIGHT" --max-steps "$STEPS" "${EXTRA[@]}"

if [ -n "$SHIP_TO" ]; then
    cp "$RUN_DIR/hmp_default.safetensors" "$SHIP_TO"
    echo "shipped: $SHIP_TO"
fi
