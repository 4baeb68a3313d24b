"""``spaformer demo``: assemble the built-in demo objects with shipped weights, no training needed.

The demo objects (``spaformer/assets/demo/<name>/partNN.*`` + ``order.txt``, listed in
``demo.json``; built by ``assets/demo/build_demo.py``) are given in their assembled pose. For each
object every part is first moved by a seeded random rigid motion (a uniform random rotation and a
translation of about the object's size) and assembled from that pose; the moved part files are
written to ``OUT/inputs/<name>/`` so the same run can be repeated with ``spaformer assemble``.
The parts as given are assembled too (same seed, ``ground_truth=True``): that gives each part's
error and the part accuracy, and the largest difference between the two predictions shows the
pose invariance. Each result is written with :meth:`AssemblyResult.save` to ``OUT/<name>/`` (its
viewer shows the ground truth), and ``OUT/index.html`` links every viewer page.
"""

from __future__ import annotations

import argparse
import dataclasses
import html
import json
import shutil
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from spaformer.cli.options import add_device, seed
from spaformer.engine.weights import DEFAULT_WEIGHTS  # light: no torch

if TYPE_CHECKING:  # the engine (torch) is imported when the demo runs, not for --help
    import numpy as np

    from spaformer.engine.assemble import Assembler, AssemblyResult

DEMO_DIR = "assets/demo"
DEFAULT_OUT = Path("runs") / "demo"  # runs/ holds every command's outputs (and is git-ignored in a clone)


@dataclasses.dataclass(frozen=True)
class DemoObject:
    """One built-in object: its folder, kind (synthetic / furniture), category and part files."""

    name: str
    kind: str
    category: str
    folder: Path
    parts: tuple[str, ...]

    def order(self) -> np.ndarray:
        from spaformer.engine.assemble import parse_order

        return parse_order((self.folder / "order.txt").read_text(), len(self.parts), str(self.folder / "order.txt"))


@dataclasses.dataclass(frozen=True)
class DemoRow:
    """The outcome of one object: its result and the invariance gap between moved and given parts."""

    obj: DemoObject
    result: AssemblyResult
    max_translation_gap: float  # normalised units
    max_rotation_gap_deg: float
    out_dir: Path


def demo_objects() -> list[DemoObject]:
    """The built-in demo objects, in the order of ``demo.json``."""
    root = resources.files("spaformer").joinpath(DEMO_DIR)
    if not isinstance(root, Path) or not (root / "demo.json").is_file():
        raise FileNotFoundError(f"{root}: the demo objects are not installed (no demo.json)")
    listing = json.loads((root / "demo.json").read_text())
    return [DemoObject(o["name"], o["kind"], o["category"], root / o["name"], tuple(o["parts"]))
            for o in listing["objects"]]


def select_objects(names: str | None) -> list[DemoObject]:
    """All demo objects, or those named in a comma-separated list (ValueError naming an unknown one)."""
    objects = demo_objects()
    if not names:
        return objects
    by_name = {o.name: o for o in objects}
    wanted = [n.strip() for n in names.split(",") if n.strip()]
    unknown = [n for n in wanted if n not in by_name]
    if unknown:
        raise ValueError(f"--objects: unknown demo object {unknown[0]!r} (have: {', '.join(by_name)})")
    return [by_name[n] for n in wanted]


def random_motion(rng: np.random.Generator, shift: float) -> tuple[np.ndarray, np.ndarray]:
    """A uniform random rotation (3, 3) and a N(0, shift^2)-per-axis translation (3,)."""
    import torch

    from spaformer.geometry.rotation import quat_to_matrix, random_quaternions

    gen = torch.Generator().manual_seed(int(rng.integers(2**31)))
    r = quat_to_matrix(random_quaternions(1, generator=gen, dtype=torch.float64))[0].numpy()
    return r, rng.normal(0.0, shift, 3)


def _extent(parts: list[np.ndarray]) -> float:
    import numpy as np

    pts = np.concatenate(parts)
    return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))


def run_object(asm: Assembler, obj: DemoObject, out: Path, seed: int) -> DemoRow:
    """Assemble one demo object from randomly moved parts; write OUT/inputs/<name>/ and OUT/<name>/.

    Each part is sampled once (its surface, seeded) in its given pose; the points and the mesh are
    moved by the same random motion. The moved points (``inputs/<name>/partNN.npy``, what the model
    sees) are assembled; the given points are assembled with ``ground_truth=True`` for the scores.
    """
    import numpy as np
    import torch
    import trimesh

    from spaformer.engine.assemble import PartInput, read_part, sample_part
    from spaformer.geometry.rotation import geodesic_angle

    given = [read_part(obj.folder / f) for f in obj.parts]
    order = obj.order()
    rng = np.random.default_rng(seed)
    sampled = [sample_part(p, asm.n_points, rng) for p in given]
    inputs = out / "inputs" / obj.name
    if inputs.exists():
        shutil.rmtree(inputs)
    inputs.mkdir(parents=True)
    moved, meshes = [], []
    for part, pts, f in zip(given, sampled, obj.parts, strict=True):
        r, t = random_motion(rng, _extent(sampled))
        stem = inputs / Path(f).stem
        np.save(stem.with_suffix(".npy"), pts @ r.T + t)
        moved.append(PartInput(f, None, pts @ r.T + t, str(stem.with_suffix(".npy"))))
        mesh = None
        if part.mesh is not None:
            mesh = (part.mesh[0] @ r.T + t, part.mesh[1])
            trimesh.Trimesh(mesh[0], mesh[1], process=False).export(str(stem.with_suffix(".ply")),
                                                                    file_type="ply")
        meshes.append(mesh)
    res = asm.assemble(moved, order, seed=seed)
    ref = asm.assemble([PartInput(f, None, pts, str(obj.folder / f)) for f, pts in zip(obj.parts, sampled,
                                                                                          strict=True)],
                       order, seed=seed, ground_truth=True)
    dt = float(np.abs(res.pred_poses[:, :3] - ref.pred_poses[:, :3]).max())
    dq = geodesic_angle(torch.from_numpy(res.pred_poses[:, 3:]), torch.from_numpy(ref.pred_poses[:, 3:]))
    shown = dataclasses.replace(res, part_errors=ref.part_errors, gt_assembled=ref.gt_assembled, meshes=meshes)
    shown.save(out / obj.name, overwrite=True)
    return DemoRow(obj, shown, dt, float(np.degrees(dq.max().item())), out / obj.name)


def write_index(path: Path, rows: list[DemoRow], weights: str) -> None:
    """A small HTML page: one row per object with its picture, part accuracy and viewer link."""
    cells = []
    for r in rows:
        pa = r.result.part_accuracy
        name = html.escape(r.obj.name)
        cells.append(
            f"<tr><td><a href='{name}/viewer.html'>{name}</a></td><td>{html.escape(r.obj.kind)}</td>"
            f"<td>{r.result.num_parts}</td><td>{'n/a' if pa is None else f'{100 * pa:.1f}%'}</td>"
            f"<td><a href='{name}/viewer.html'><img src='{name}/assembled.png' height='160'></a></td></tr>")
    path.write_text(
        "<!doctype html><html><head><meta charset='utf-8'><title>spaformer demo</title>"
        "<style>body{font-family:sans-serif}td,th{padding:4px 10px;border-bottom:1px solid #ddd}</style>"
        f"</head><body><h1>spaformer demo</h1><p>weights: {html.escape(weights)}. Each object was assembled "
        "from part files moved by random rigid motions; part accuracy (PA) is the share of parts with "
        "part chamfer &lt; 0.01. Click an object for its interactive viewer.</p><table>"
        "<tr><th>object</th><th>kind</th><th>parts</th><th>PA</th><th>prediction</th></tr>"
        + "".join(cells) + "</table></body></html>\n")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="assemble the built-in demo objects with the shipped weights (no training needed)",
        description="Assemble a few built-in synthetic shapes and real IKEA furniture models, each part "
                    "first moved by a random rigid motion, and write their viewer pages and an index page.",
    )
    p.add_argument("--out", type=Path, default=DEFAULT_OUT,
                   help=f"output directory (default: ./{DEFAULT_OUT}, in the current directory)")
    p.add_argument("--weights", default=DEFAULT_WEIGHTS,
                   help=f"name of shipped weights or a checkpoint path (default: {DEFAULT_WEIGHTS})")
    p.add_argument("--objects", default=None, help="comma-separated demo objects to run (default: all)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the random part motions and the sampling")
    add_device(p)
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out directory")
    p.set_defaults(func=run)


def format_table(rows: list[DemoRow]) -> str:
    lines = [f"{'object':<22} {'kind':<10} {'parts':>5} {'PA':>6}  {'pose gap (t, deg)':>18}"]
    for r in rows:
        pa = r.result.part_accuracy
        lines.append(f"{r.obj.name:<22} {r.obj.kind:<10} {r.result.num_parts:>5} "
                     f"{'n/a' if pa is None else f'{100 * pa:.1f}%':>6}  "
                     f"{r.max_translation_gap:>9.1e}, {r.max_rotation_gap_deg:.1e}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    out: Path = args.out
    if out.exists() and not args.overwrite:
        raise FileExistsError(f"{out}: already exists (pass --overwrite to replace it)")
    from spaformer.engine.assemble import load

    objects = select_objects(args.objects)
    from spaformer import safety

    demo_kind = safety.Kind("demo", ("index.html", "inputs", "*.tmp", "*.old", *(o.name for o in demo_objects())),
                            legacy_file="index.html")
    safety.check_output_path(out, "--out")
    if out.exists() and not safety.is_empty_dir(out) and not safety.owns(out, demo_kind):
        raise safety.UnsafeOutputError(f"--out {out}: refusing to write into it: "
                                       f"{safety.why_not_owned(out, demo_kind)}; choose a new or empty directory")
    asm = load(args.weights, device=args.device)
    out.mkdir(parents=True, exist_ok=True)  # --overwrite replaces only what the demo writes
    safety.write_marker(out, demo_kind, "spaformer demo")
    rows: list[DemoRow] = []
    for obj in objects:
        rows.append(run_object(asm, obj, out, args.seed))
    write_index(out / "index.html", rows, f"{args.weights} ({asm.checkpoint})")
    print(f"weights: {args.weights} ({asm.checkpoint}); parts moved by random rigid motions (seed {args.seed})")
    print(format_table(rows))
    print("PA: part accuracy against the parts' given (assembled) pose; pose gap: largest difference of "
          "the predicted normalised poses between moved and given parts")
    print(f"index: {(out / 'index.html').resolve()}")
    return 0

