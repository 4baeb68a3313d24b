#!/usr/bin/env bash
# The measurements of docs/results/real-furniture/README.md, from the repository root:
#   bash docs/results/real-furniture/measure.sh [GENERAL_CHECKPOINT] [OUT]
# (default: the shipped `general` weights and runs/real-furniture). Needs data/synthetic-full,
# data/synthetic-quickstart and the ShapeAssembly test set (commands in the README).
set -euo pipefail
GEN=${1:-general}
OUT=${2:-runs/real-furniture}
S=.venv/bin/spaformer
export OMP_NUM_THREADS=1
mkdir -p "$OUT"
# The 58 real IKEA objects, imported with the default options (a test set: never trained on).
[ -d data/furniture ] || $S data meshes ../shared/data/furniture_meshes --out data/furniture
# Synthetic shapes that neither model trained on: full's test split minus quickstart's train/val.
[ -d "$OUT/full-clean" ] || .venv/bin/python docs/results/real-furniture/clean_view.py \
    data/synthetic-full data/synthetic-quickstart "$OUT/full-clean"
for name in general:$GEN quickstart:quickstart; do
    tag=${name%%:*}; ckpt=${name#*:}
    ev() { $S evaluate "$ckpt" "$1" --split test --no-progress --overwrite --out "$OUT/$tag-$2" "${@:3}"; }
    ev data/furniture furniture --order diagonal --render 3
    ev data/furniture furniture-predicted --order predicted
    ev data/shapeassembly-test shapeassembly --order diagonal
    ev data/shapeassembly-test shapeassembly-predicted --order predicted
    ev data/synthetic-quickstart quickstart-test --order diagonal
    ev "$OUT/full-clean" synthetic-clean --order diagonal
done
# Where the real objects' loss comes from: rotations or translations (error_split.py).
.venv/bin/python docs/results/real-furniture/error_split.py "$GEN" data/furniture > "$OUT/general-error-split.md"
