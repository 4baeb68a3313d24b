"""Run every benchmark script in this folder in turn (``make bench``); each writes its JSON to
``benchmarks/results/`` (with ``--quick``: small sizes, JSON to ``benchmarks/results/quick/``, so the
committed results stay). Prints each script's output and wall time, then the total.

    python benchmarks/run_all.py                      # the full set (under 15 minutes on a quiet 2-core CPU)
    python benchmarks/run_all.py --quick              # a smoke run of every script (~1-2 minutes)
    python benchmarks/run_all.py --only chamfer,train_step -- --threads 1   # a subset; extra arguments
                                                                            # go to every selected script
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

# Arguments of the full run (``make bench``) beyond each script's defaults, chosen to fit the 15 minutes.
FULL_ARGS: dict[str, list[str]] = {
    "bench_evaluate.py": ["--repeats", "1", "--predictors", "gt,noisy-gt:0.05"],
    "bench_train_step.py": ["--repeats", "2"],
}
# The smoke run's arguments (``--quick`` where a script has it).
QUICK_ARGS: dict[str, list[str]] = {
    "bench_evaluate.py": ["--shapes", "42", "--points", "64", "--repeats", "1",
                          "--cache", "/tmp/spaformer-bench-quick", "--out", str(HERE / "results/quick/evaluate.json")],
}


def scripts(only: str | None) -> list[Path]:
    """The ``bench_*.py`` scripts, sorted; ``only``: comma-separated names (``chamfer`` or ``bench_chamfer.py``)."""
    found = sorted(HERE.glob("bench_*.py"))
    if not only:
        return found
    names = {n.strip().removeprefix("bench_").removesuffix(".py") for n in only.split(",") if n.strip()}
    known = {p.stem.removeprefix("bench_") for p in found}
    unknown = sorted(names - known)
    if unknown:
        raise SystemExit(f"--only: unknown benchmark(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    return [p for p in found if p.stem.removeprefix("bench_") in names]


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes: a smoke run of every script")
    parser.add_argument("--only", default=None, help="comma-separated benchmarks, e.g. chamfer,train_step")
    parser.add_argument("extra", nargs="*", help="arguments passed to every script (after --)")
    args = parser.parse_args(argv)
    failed, times = [], []
    start = time.perf_counter()
    for script in scripts(args.only):
        table = QUICK_ARGS if args.quick else FULL_ARGS
        default = ["--quick"] if args.quick else []
        cmd = [sys.executable, str(script), *table.get(script.name, default), *args.extra]
        print(f"== {script.name}: {' '.join(cmd[2:])}", flush=True)
        t0 = time.perf_counter()
        if subprocess.run(cmd).returncode != 0:
            failed.append(script.name)
        times.append((script.name, time.perf_counter() - t0))
    print("== wall time per script: " + ", ".join(f"{n} {t:.0f} s" for n, t in times)
          + f"; total {time.perf_counter() - start:.0f} s")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
