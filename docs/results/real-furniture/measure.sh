#!/usr/bin/env bash
# The measurements of docs/results/real-furniture/README.md. Run from the repository root after
# training configs/general.yaml into runs/general (and with the datasets of that config built).
#   bash docs/results/real-furniture/measure.sh [GENERAL_CHECKPOINT] [OUT]
set -euo pipefail
GEN=${1:-runs/general/checkpoints/best}
OUT=${2:-runs/real-furniture}
S=.venv/bin/spaformer
mkdir -p "$OUT"
# The 58 real IKEA objects, imported with the default options (a test set: never trained on).
[ -d data/furniture ] || $S data meshes ../shared/data/furniture_meshes --out data/furniture
# Synthetic shapes that neither model trained on: full's test split minus quickstart's train/val.
[ -d "$OUT/full-clean" ] || .venv/bin/python docs/results/real-furniture/clean_view.py \
    data/synthetic-full data/synthetic-quickstart "$OUT/full-clean"
for name in general:$GEN quickstart:quickstart; do
    tag=${name%%:*}; ckpt=${name#*:}
    $S evaluate "$ckpt" data/furniture --split test --order diagonal --out "$OUT/$tag-furniture" \
        --render 3 --no-progress --overwrite
    $S evaluate "$ckpt" data/furniture --split test --order predicted --out "$OUT/$tag-furniture-predicted" \
        --no-progress --overwrite || true   # needs an order predictor next to the checkpoint
    $S evaluate "$ckpt" "$OUT/full-clean" --split test --order diagonal --out "$OUT/$tag-synthetic" \
        --no-progress --overwrite
done
