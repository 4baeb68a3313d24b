"""PA of each order mode on the demo objects (their files are in the assembled pose: --gt).

    .venv/bin/python docs/results/order/demo_modes.py POSE_CKPT_WITH_ORDER_PREDICTOR
"""

import glob
import os
import sys
import time

from spaformer.engine.assemble import load

asm = load(sys.argv[1])
root = "src/spaformer/assets/demo"
tot = {}
for d in sorted(os.listdir(root)):
    files = sorted(glob.glob(f"{root}/{d}/part*"))
    if not files:
        continue
    row = []
    for mode in ["diagonal", "input", None, "refine"]:
        t = time.perf_counter()
        r = asm.assemble(files, mode, ground_truth=True)
        dt = time.perf_counter() - t
        name = mode or "default(predicted)"
        tot.setdefault(name, []).append((r.part_accuracy * len(files), len(files)))
        row.append(f"{name} {100 * r.part_accuracy:.1f} ({dt:.2f}s)")
    print(f"| {d} | {len(files)} | " + " | ".join(row) + " |", flush=True)
print({k: round(100 * sum(a for a, _ in v) / sum(n for _, n in v), 1) for k, v in tot.items()})
