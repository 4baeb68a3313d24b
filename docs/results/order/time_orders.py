"""Time the order modes on the synthetic test split (assembly only, no scoring): one thread, best of 3.

    .venv/bin/python docs/results/order/time_orders.py POSE_CKPT_WITH_ORDER_PREDICTOR DATASET
"""

import sys
import time

import torch
from torch.utils.data import DataLoader

from spaformer.data.loader import AssemblyDataset, collate
from spaformer.data.store import open_dataset
from spaformer.engine.inference import checkpoint_predictor
from spaformer.engine.ordering import OrderedPredictor, load_order_predictor, parse_order_spec

torch.set_num_threads(1)
W = sys.argv[1]
store = open_dataset(sys.argv[2])
batches = list(DataLoader(AssemblyDataset(store, "test", "diagonal"), batch_size=64, collate_fn=collate))
pose, info = checkpoint_predictor(W, "cpu")
om = load_order_predictor(W + "/order_predictor")
def clock(f, reps=3):
    best = 1e9
    for _ in range(reps):
        t = time.perf_counter()
        for b in batches:
            f(b)
        best = min(best, time.perf_counter() - t)
    return 1000 * best / len(store.split("test"))
print(f"pose model alone (GT order): {clock(pose):.2f} ms/shape")
print(f"order predictor alone: {clock(om.orders):.2f} ms/shape")
for mode in ["predicted", "refine", "input"]:
    op = OrderedPredictor(pose, parse_order_spec(mode), "diagonal", om)
    print(f"pose + order {mode}: {clock(op):.2f} ms/shape")
op = OrderedPredictor(pose, parse_order_spec("predicted"), "diagonal", om, search=4)
print(f"pose + order predicted, search 4: {clock(op, 1):.2f} ms/shape")
