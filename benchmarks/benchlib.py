"""What the benchmark scripts share: the machine record, timing (wall and CPU), the benchmarked models,
part counts, random packed batches and the JSON output. Imported by the ``bench_*.py`` scripts (run
as ``python benchmarks/bench_X.py``, so this folder is on ``sys.path``).

Every JSON a script writes holds ``machine`` (platform, CPUs, load average before and after),
``versions``, ``torch_threads``, the ``command`` and ``process_cpu_s`` / ``wall_s`` of the whole
run: ``process_cpu_s / wall_s`` well below the thread count means the run shared the cores.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy
import torch

from spaformer.data.batch import AssemblyBatch
from spaformer.engine.config import load_config
from spaformer.models import build_model
from spaformer.models.spaformer import SPAFormerConfig

RESULTS = Path(__file__).resolve().parent / "results"
QUICK_RESULTS = RESULTS / "quick"  # --quick runs write here, never over the committed results
THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OMP_WAIT_POLICY", "KMP_BLOCKTIME")  # recorded when set

# The benchmarked model sizes: the CPU quickstart, the published code's size (d_model 256), the paper's,
# and the general model without and with one pose feedback pass (model.feedback_passes) or four pose
# hypotheses (model.hypotheses).
MODEL_SIZES: dict[str, tuple[str, tuple[str, ...]]] = {
    "quickstart": ("quickstart", ()),
    "paper-d256": ("paper/base", ("model.d_model=256", "model.ffn_dim=1024")),
    "paper-d512": ("paper/base", ()),
    "general": ("general", ()),
    "general-feedback1": ("general", ("model.feedback_passes=1",)),
    "general-hypotheses4": ("general", ("model.hypotheses=4",)),
}


def model_config(size: str, overrides: Sequence[str] = ()) -> SPAFormerConfig:
    """The SPAFormer config of a named size (:data:`MODEL_SIZES`), plus dotted ``model.*`` overrides."""
    if size not in MODEL_SIZES:
        raise ValueError(f"unknown model size {size!r}; choose from {', '.join(MODEL_SIZES)}")
    name, base = MODEL_SIZES[size]
    return load_config(name, [*base, *overrides]).model_config()


def make_model(size: str, seed: int = 0, overrides: Sequence[str] = ()) -> torch.nn.Module:
    """A freshly initialised SPAFormer of ``size`` (weights fixed by ``seed``)."""
    torch.manual_seed(seed)
    return build_model("spaformer", model_config(size, overrides))


def part_counts(data: str | None, max_shapes: int = 2000) -> np.ndarray:
    """Parts per shape to draw batches from (S,) int.

    data: a dataset directory (its shapes' part counts) or None: the synthetic quickstart
    distribution, read from the generator itself (the part meshes of its first ``max_shapes``
    shapes, no sampling; ~2 s), so that no dataset needs to be built first.
    """
    if data is not None:
        from spaformer.data.store import open_dataset

        return np.asarray(open_dataset(data).part_counts, dtype=np.int64)
    from spaformer.data.synthetic import generate_parts, get_preset
    from spaformer.data.synthetic.builder import shape_tasks

    tasks = shape_tasks(get_preset("quickstart"))
    step = max(1, len(tasks) // max_shapes)
    return np.array([len(generate_parts(t.category, t.index, t.seed)) for t in tasks[::step]], dtype=np.int64)


def counts_at_mean(mean: float, batch: int) -> list[int]:
    """``batch`` part counts (floor/ceil of ``mean``) whose total is ``round(mean * batch)``."""
    if batch < 1 or mean < 1:
        raise ValueError(f"need batch >= 1 and mean >= 1, got batch {batch}, mean {mean}")
    total, low = int(round(mean * batch)), int(np.floor(mean))
    high = total - low * batch  # shapes that get low + 1 parts
    return [low + 1] * high + [low] * (batch - high)


def random_batch(counts: Sequence[int], n_points: int, gen: torch.Generator) -> AssemblyBatch:
    """A packed batch of random parts: shape k has ``counts[k]`` parts of ``n_points`` points (T, N, 3)
    with scale ~0.3, random GT poses (T, 7) and pairs of parts in one geometric group."""
    counts = [int(c) for c in counts]
    t = sum(counts)
    q = torch.randn(t, 4, generator=gen)
    q = q / q.norm(dim=-1, keepdim=True)
    q = torch.where(q[:, :1] < 0, -q, q)
    points = torch.randn(t, n_points, 3, generator=gen) * 0.3
    geo = torch.cat([torch.arange(c) // 2 for c in counts])
    return AssemblyBatch(
        points=points, input_points=points, input_geo_ids=geo,
        poses=torch.cat([torch.randn(t, 3, generator=gen) * 0.3, q], 1),
        geo_ids=geo,
        sym=torch.zeros(t, 3, dtype=torch.bool),
        part_offsets=torch.tensor(np.concatenate([[0], np.cumsum(counts)]), dtype=torch.long),
        contacts=torch.zeros(0, 5), contact_offsets=torch.zeros(len(counts) + 1, dtype=torch.long),
        orders=torch.cat([torch.arange(c) for c in counts]), indices=torch.arange(len(counts)),
        shape_ids=[f"s{i}" for i in range(len(counts))], categories=["Chair"] * len(counts),
    )


def sync(device: torch.device | str) -> None:
    """Wait for the device's queued work (CUDA); nothing on the CPU."""
    if torch.device(device).type == "cuda":
        torch.cuda.synchronize()


@dataclass
class Timing:
    """Median wall and process-CPU seconds of repeated calls, and every wall time."""

    median_s: float
    cpu_median_s: float
    times_s: list[float]

    def as_dict(self) -> dict[str, Any]:
        return {"median_s": self.median_s, "cpu_median_s": self.cpu_median_s, "times_s": self.times_s}


def measure(fn: Callable[[], object], repeats: int, warmup: int = 1,
            device: torch.device | str = "cpu") -> Timing:
    """Call ``fn`` ``warmup`` times untimed, then ``repeats`` times timed (wall: perf_counter; CPU:
    process_time, all threads of this process). ``device``: synchronised around each call."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    for _ in range(warmup):
        fn()
    walls, cpus = [], []
    for _ in range(repeats):
        sync(device)
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        sync(device)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return Timing(statistics.median(walls), statistics.median(cpus), walls)


def set_threads(threads: int | None) -> int:
    """Set torch's intra-op threads when given; returns the number in use."""
    if threads is not None:
        if threads < 1:
            raise ValueError(f"--threads must be >= 1, got {threads}")
        torch.set_num_threads(threads)
    return torch.get_num_threads()


class RunRecord:
    """The JSON record of one benchmark run: started at construction (load average, clocks), finished
    by :meth:`write` (load average after, wall and CPU seconds of the run)."""

    def __init__(self, benchmark: str, script: str, argv: Sequence[str] | None):
        self.data: dict[str, Any] = {
            "benchmark": benchmark,
            "command": " ".join([f"benchmarks/{script}", *(sys.argv[1:] if argv is None else argv)]),
            "machine": {"platform": platform.platform(),
                        "processor": platform.processor() or platform.machine(),
                        "cpus": os.cpu_count(), "load_average_before": list(os.getloadavg())},
            "versions": {"python": platform.python_version(), "torch": torch.__version__,
                         "numpy": np.__version__, "scipy": scipy.__version__},
            "torch_threads": torch.get_num_threads(),
            "thread_env": {k: os.environ[k] for k in THREAD_ENV if k in os.environ},
        }
        self._wall0, self._cpu0 = time.perf_counter(), time.process_time()

    def __setitem__(self, key: str, value: Any) -> None:
        self.data[key] = value

    def header(self) -> str:
        """One line: torch, threads, CPUs, load average so far."""
        m = self.data["machine"]
        return (f"torch {torch.__version__}, {torch.get_num_threads()} threads, {m['cpus']} CPUs, "
                f"load average {m['load_average_before'][0]:.2f} before, {os.getloadavg()[0]:.2f} now")

    def write(self, path: Path) -> Path:
        self.data["torch_threads"] = torch.get_num_threads()
        self.data["machine"]["load_average_after"] = list(os.getloadavg())
        self.data["wall_s"] = time.perf_counter() - self._wall0
        self.data["process_cpu_s"] = time.process_time() - self._cpu0
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.data, indent=1) + "\n")
        print(f"wrote {path}")
        return path


def default_out(name: str, quick: bool) -> Path:
    """Where a script writes its JSON: ``results/NAME.json``, or ``results/quick/NAME.json`` for --quick."""
    return (QUICK_RESULTS if quick else RESULTS) / f"{name}.json"


def fmt(x: Any) -> str:
    """A number as a short string (3-4 significant digits; thousands separated); others by str()."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return str(x)
    if isinstance(x, int):
        return f"{x:,}"
    a = abs(x)
    if a == 0 or a >= 1000:
        return f"{x:,.0f}"
    if a >= 10:
        return f"{x:.1f}"
    if a >= 0.01:
        return f"{x:.3f}"
    return f"{x:.2e}"


def print_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    """A plain right-aligned text table on stdout."""
    cells = [[str(h) for h in headers]] + [[fmt(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    for r in cells:
        print("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)))
