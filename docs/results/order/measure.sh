#!/usr/bin/env bash
# Measure the order modes of docs/results/order/README.md. Usage (from the repository root):
#   docs/results/order/measure.sh POSE_CKPT_WITH_ORDER_PREDICTOR POSE_CKPT_WITHOUT OUT_DIR DATA_NAME=DATASET...
# e.g. docs/results/order/measure.sh /work/order_runs/quickstart-with-order quickstart /work/order_runs/eval \
#        synthetic=/tmp/order_qs furniture=/tmp/furniture
set -euo pipefail
with="$1"; without="$2"; out="$3"; shift 3
for spec in "$@"; do
  name="${spec%%=*}"; data="${spec#*=}"
  for mode in diagonal predicted refine input; do
    OMP_NUM_THREADS=1 .venv/bin/spaformer evaluate "$with" "$data" --order "$mode" --no-progress --overwrite \
      --out "$out/$name-$mode" > "$out/$name-$mode.log"
  done
  OMP_NUM_THREADS=1 .venv/bin/spaformer evaluate "$with" "$data" --order predicted --order-search 4 --no-progress \
    --overwrite --out "$out/$name-search4" > "$out/$name-search4.log"
  # refine without an order predictor starts from the input order
  OMP_NUM_THREADS=1 .venv/bin/spaformer evaluate "$without" "$data" --order refine --no-progress --overwrite \
    --out "$out/$name-refine_from_input" > "$out/$name-refine_from_input.log"
done
