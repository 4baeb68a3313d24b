"""Assemble your own parts: a trained checkpoint + part files (or arrays, or meshes) -> poses.

The path is the training path: every part is sampled to the model's points per part (meshes by
:func:`~spaformer.geometry.frames.sample_mesh_points`, clouds by
:func:`~spaformer.geometry.frames.resample_points`), then ONE call of
:func:`~spaformer.data.record.build_assembly` canonicalises and normalises all parts, exactly as
an importer does, and the model predicts each part's pose ``[t̂, q̂]`` in the normalised frame.

Frames (column vectors, ``s`` = the record's ``scale``, ``C`` = its ``center``, ``[t_i, q_i]`` =
the record's pose of part i, which maps its canonical points to the normalised *input* frame):

- input -> canonical: ``p = R(q_i)^T (s (y - C) - t_i)`` (y: a point in the part file's frame);
- canonical -> normalised assembled: ``x = R(q̂_i) p + t̂_i`` (the prediction);
- normalised assembled -> **output frame**: ``z = x / s``, i.e. the assembled shape in the input's
  units (its origin is the normalised frame's origin; no rotation).

So the transform of part i from its file's frame to the output frame is the rigid motion
``z = A_i y + b_i`` with ``A_i = R(q̂_i) R(q_i)^T`` and ``b_i = -A_i C + (t̂_i - A_i t_i) / s``
(:attr:`AssemblyResult.transforms`, 4x4). It needs no scale because the whole input is scaled by
one factor.

The assembly order is one of the modes of :mod:`spaformer.engine.ordering`: ``predicted`` (the
default when the checkpoint directory holds an ``order_predictor/``), ``input`` (the default
otherwise, with :attr:`Assembler.order_warning` saying the model was trained on another pattern),
``refine``, a GT pattern (with ``ground_truth``) or explicit part indices. Each part's surface
sample is seeded by ``seed`` and the part's own data, not its position, so with ``predicted`` the
poses do not depend on the order the parts are passed in.

If the parts are given in their assembled pose (``ground_truth=True``), the record's poses are the
ground truth and every part gets its part chamfer (the metric protocol, matched within groups).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from spaformer import safety
from spaformer.data.importers.common import MESH_EXTENSIONS, MeshReadError, SourceFormatError, load_mesh
from spaformer.data.loader import collate, to_sequence
from spaformer.data.record import Assembly, BuildConfig, build_assembly, validate_order
from spaformer.engine.checkpoint import CheckpointError, load_checkpoint
from spaformer.engine.ordering import (
    OrderedPredictor,
    OrderSpec,
    load_order_predictor,
    order_predictor_dir,
    parse_order_spec,
    training_pattern,
)
from spaformer.engine.trainer import make_predictor, resolve_device
from spaformer.geometry.frames import (
    DegenerateGeometryError,
    check_points,
    resample_points,
    sample_mesh_points,
)
from spaformer.geometry.rotation import apply_pose, quat_to_matrix

CLOUD_EXTENSIONS = (".npy", ".xyz", ".ply")
PART_EXTENSIONS = tuple(sorted(set(MESH_EXTENSIONS) | set(CLOUD_EXTENSIONS)))
POSES_FORMAT = "spaformer-poses"


class PartFormatError(SourceFormatError):
    """A part file has an unknown format or holds no usable points/mesh."""


@dataclass(frozen=True)
class PartInput:
    """One part as read: a name, a mesh (vertices (V, 3), faces (F, 3)) or None, and a cloud (M, 3)
    (the mesh's vertices for a mesh; only used when there is no mesh). All in the input's frame."""

    name: str
    mesh: tuple[np.ndarray, np.ndarray] | None
    cloud: np.ndarray | None
    source: str | None = None


def _read_cloud_file(path: Path) -> np.ndarray:
    ext = path.suffix.lower()
    try:
        if ext == ".npy":
            safety.check_npy_size(path)  # a forged header: refused before allocating what it claims
            arr = np.load(path, allow_pickle=False)
        else:
            arr = np.loadtxt(path, ndmin=2, comments="#")
            arr = arr[:, :3] if arr.ndim == 2 and arr.shape[1] >= 3 else arr
    except ValueError as e:
        raise PartFormatError(f"{path}: not a readable {ext} point cloud ({str(e).splitlines()[0]})") from e
    return check_points(arr, str(path))


def read_part(path: str | os.PathLike) -> PartInput:
    """Read one part file: a mesh (OBJ/STL/PLY/OFF/GLB/glTF) or a point cloud (.npy (N, 3), .xyz
    text with x y z columns, .ply without faces). Raises PartFormatError / MeshReadError /
    DegenerateGeometryError naming the file."""
    p = Path(path)
    ext = p.suffix.lower()
    if (problem := safety.not_a_file(p, "part file")) is not None:  # a folder, FIFO or device: say so
        raise PartFormatError(problem)
    if ext not in PART_EXTENSIONS:
        raise PartFormatError(f"{p}: unknown part format {ext or '(no extension)'!r}; expected one of "
                              f"{', '.join(PART_EXTENSIONS)}")
    if ext in (".npy", ".xyz"):
        return PartInput(p.name, None, _read_cloud_file(p), str(path))
    if ext == ".ply":
        import trimesh

        try:
            loaded = trimesh.load(str(p), process=False)
        except Exception as e:  # trimesh raises many types for a corrupt file; all mean "unreadable"
            raise MeshReadError(f"{p}: unreadable PLY ({type(e).__name__}: {e})") from e
        if isinstance(loaded, trimesh.PointCloud):
            return PartInput(p.name, None, check_points(np.asarray(loaded.vertices), str(p)), str(path))
    verts, faces = load_mesh(p)
    return PartInput(p.name, (verts, faces), None, str(path))


def as_part(part: Any, index: int) -> PartInput:
    """A path, an (N, 3) array or a trimesh mesh -> :class:`PartInput`."""
    if isinstance(part, (str, os.PathLike)):
        return read_part(part)
    if isinstance(part, PartInput):
        return part
    try:
        import trimesh
    except ImportError:  # pragma: no cover - trimesh is a dependency
        trimesh = None
    if trimesh is not None and isinstance(part, trimesh.Trimesh):
        name = f"part {index}"
        verts = check_points(np.asarray(part.vertices), f"{name} vertices")
        return PartInput(name, (verts, np.asarray(part.faces, dtype=np.int64).reshape(-1, 3)), None)
    arr = np.asarray(part)
    return PartInput(f"part {index}", None, check_points(arr, f"part {index}"))


def part_seed(part: PartInput, seed: int) -> list[int]:
    """The seed of a part's surface sample and of its model-input subset: ``seed`` and a checksum
    of the part's own geometry that does not change when the part is moved, so a part gets the
    same points wherever it stands among the inputs and in whatever pose it is given: the
    distances of its points (a mesh: its vertices) to their centroid, in the order given, rounded
    to 1e-5 of the largest one."""
    arrays = part.mesh if part.mesh is not None else (part.cloud,)
    pts = np.asarray(arrays[0], dtype=np.float64)
    dist = np.linalg.norm(pts - pts.mean(axis=0), axis=1)
    scale = float(dist.max()) or 1.0
    crc = zlib.crc32(np.rint(dist / scale * 1e5).astype(np.int64).tobytes())
    for arr in arrays[1:]:  # a mesh's faces
        crc = zlib.crc32(np.ascontiguousarray(arr).tobytes(), crc)
    return [int(seed) & 0xFFFFFFFF, crc]


def sample_part(part: PartInput, n_points: int, rng: np.random.Generator) -> np.ndarray:
    """``n_points`` points (n, 3) float64 of a part in its input frame (meshes: surface samples)."""
    if part.mesh is not None:
        return sample_mesh_points(part.mesh[0], part.mesh[1], n_points, rng, name=part.name)
    assert part.cloud is not None
    return resample_points(part.cloud, n_points)


def parse_order(text: str, num_parts: int, name: str = "--order") -> np.ndarray:
    """``"3,1,0,2"`` (commas or whitespace) -> a validated permutation (P,) int64."""
    tokens = text.replace(",", " ").split()
    try:
        values = [int(t) for t in tokens]
    except ValueError:
        raise ValueError(f"{name}: expected part indices like 3,1,0,2, got {text.strip()[:80]!r}") from None
    return validate_order(np.asarray(values, dtype=np.int64), num_parts, name)


def pose_matrix(pose: np.ndarray) -> np.ndarray:
    """``[t, q]`` (7,) -> the 4x4 matrix of ``x = R(q) p + t`` (float64)."""
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(torch.as_tensor(pose[3:], dtype=torch.float64)).numpy()
    m[:3, 3] = pose[:3]
    return m


def input_to_output(
    record_pose: np.ndarray, pred_pose: np.ndarray, scale: float, center: np.ndarray
) -> np.ndarray:
    """The 4x4 rigid transform from a part file's frame to the output frame (module docstring)."""
    a = pose_matrix(pred_pose)[:3, :3] @ pose_matrix(record_pose)[:3, :3].T
    t_rec = np.asarray(record_pose[:3], np.float64)
    t_hat = np.asarray(pred_pose[:3], np.float64)
    m = np.eye(4)
    m[:3, :3] = a
    m[:3, 3] = -a @ np.asarray(center, np.float64) + (t_hat - a @ t_rec) / scale
    return m


@dataclass
class AssemblyResult:
    """The result of assembling P parts (part i = the i-th input).

    names: P part names; sources: the file of each part as given (None for arrays/meshes);
    order: (P,) the assembly order (``order[k]`` = part of step k); steps: (P,) step of each part;
    pred_poses: (P, 7) ``[t̂, q̂]`` in the normalised frame; transforms: (P, 4, 4) file frame ->
    output frame; input_points: (P, N, 3) the sampled points in each file's frame; assembled:
    (P, N, 3) the parts assembled, output frame; gt_assembled: (P, N, 3) in the output frame or
    None; part_errors: (P,) part chamfer (normalised units) or None; record: the
    :class:`Assembly` the model saw; meshes: per part (vertices, faces) or None.
    """

    names: list[str]
    sources: list[str | None]
    order: np.ndarray
    steps: np.ndarray
    pred_poses: np.ndarray
    transforms: np.ndarray
    input_points: np.ndarray
    assembled: np.ndarray
    gt_assembled: np.ndarray | None
    part_errors: np.ndarray | None
    record: Assembly
    meshes: list[tuple[np.ndarray, np.ndarray] | None]
    checkpoint: str
    order_source: str

    @property
    def num_parts(self) -> int:
        return len(self.names)

    @property
    def part_accuracy(self) -> float | None:
        """Share of parts with part chamfer < 0.01 (needs ground truth)."""
        from spaformer.scoring.metrics import PA_THRESHOLD

        return None if self.part_errors is None else float((self.part_errors < PA_THRESHOLD).mean())

    def poses_json(self) -> dict[str, Any]:
        return {
            "format": POSES_FORMAT,
            "version": 1,
            "checkpoint": self.checkpoint,
            "order": self.order.tolist(),
            "order_source": self.order_source,
            "scale": float(self.record.scale),
            "center": [float(v) for v in self.record.center],
            "frames": "transform maps a point of the part file (column vector, homogeneous) to the "
                      "assembled output frame = normalised assembled frame / scale (input units); "
                      "pose_normalised is [tx, ty, tz, qw, qx, qy, qz] of the canonical part in the "
                      "normalised frame",
            "part_accuracy": self.part_accuracy,
            "parts": [
                {
                    "name": self.names[i],
                    "file": self.sources[i],
                    "step": int(self.steps[i]),
                    "transform": self.transforms[i].tolist(),
                    "pose_normalised": [float(v) for v in self.pred_poses[i]],
                    "part_chamfer": None if self.part_errors is None else float(self.part_errors[i]),
                }
                for i in range(self.num_parts)
            ],
        }

    def output_meshes(self) -> list[tuple[np.ndarray, np.ndarray] | None]:
        """Each part's mesh (vertices (V, 3), faces (F, 3)) moved by its transform into the output
        frame, or None for a point-cloud part."""
        out: list[tuple[np.ndarray, np.ndarray] | None] = []
        for mesh, tf in zip(self.meshes, self.transforms, strict=True):
            out.append(None if mesh is None else (np.asarray(mesh[0]) @ tf[:3, :3].T + tf[:3, 3], np.asarray(mesh[1])))
        return out

    def save(self, out_dir: str | os.PathLike, overwrite: bool = False, pictures: bool = True) -> Path:
        """Write poses.json, assembled.ply, assembled.glb (mesh inputs), assembled.png (the prediction,
        above the ground truth when it is known), steps.png and viewer.html into ``out_dir``
        atomically (a temp dir renamed into place). An existing ``out_dir`` is replaced only with
        ``overwrite`` and only if it is an assembly output (:func:`spaformer.safety.owns`)."""
        from spaformer.scoring.metrics import PA_THRESHOLD
        from spaformer.viz.render import part_colors, render_assembly, render_comparison, render_steps
        from spaformer.viz.viewer import write_viewer

        out = Path(out_dir)
        if out.exists() and not overwrite:
            raise FileExistsError(f"{out}: already exists (pass --overwrite / overwrite=True to replace it)")
        safety.check_output_path(out, "--out")
        safety.check_replaceable(out, safety.ASSEMBLY_DIR)
        tmp = safety.fresh_temporary(out, safety.ASSEMBLY_DIR)
        try:
            (tmp / "poses.json").write_text(json.dumps(self.poses_json(), indent=1))
            colors = part_colors(self.num_parts)
            _write_cloud_ply(tmp / "assembled.ply", self.assembled, colors)
            if all(m is not None for m in self.meshes):
                _write_glb(tmp / "assembled.glb", self.meshes, self.transforms, colors, self.names)
            _write_posed_parts(tmp / PARTS_DIR, self.output_meshes(), self.names, self.sources)
            pa = self.part_accuracy
            correct = None if self.part_errors is None else self.part_errors < PA_THRESHOLD
            # the object's name, and PA rounded as `spaformer assemble` prints it
            title = f"{out.name}: {self.num_parts} parts" + (f", PA {100 * pa:.1f}%" if pa is not None else "")
            if pictures:
                if self.gt_assembled is not None:  # prediction above the ground truth, same colours
                    render_comparison(self.assembled, self.gt_assembled, tmp / "assembled.png", title=title,
                                      correct=correct, names=self.names)
                else:
                    render_assembly(self.assembled, tmp / "assembled.png", title=title)
                render_steps(self.assembled, self.order, tmp / "steps.png", columns=min(self.num_parts, 6),
                             names=self.names, title=title)
            metrics = None if correct is None else {"PA": 100 * pa, "SR": 100.0 * bool(correct.all())}
            write_viewer(tmp / "viewer.html", self.assembled, self.order, names=self.names,
                         gt_parts=self.gt_assembled, errors=self.part_errors, title=title, correct=correct,
                         metrics=metrics, meshes=self.output_meshes())
            safety.publish(tmp, out, safety.ASSEMBLY_DIR, "spaformer assemble")
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return out


def _write_cloud_ply(path: Path, parts: np.ndarray, colors: np.ndarray) -> None:
    import trimesh

    pts = parts.reshape(-1, 3)
    rgba = np.concatenate([np.repeat(colors, parts.shape[1], axis=0), np.ones((len(pts), 1))], axis=1)
    trimesh.PointCloud(pts, colors=(rgba * 255).astype(np.uint8)).export(str(path))


PARTS_DIR = "parts"  # each mesh part in its predicted pose, parts/<name>.<ext>
_EXPORTABLE = {".obj", ".stl", ".ply", ".off", ".glb"}  # an input's own format where trimesh writes it


def part_stems(names: Sequence[str]) -> list[str]:
    """File-safe, unique stems of part names: ``["leg.stl", "leg.obj", "top"]`` -> ``["leg", "leg_1",
    "top"]`` (the extension dropped; repeats numbered by their part index)."""
    out: list[str] = []
    for i, name in enumerate(names):
        stem = re.sub(r"[^A-Za-z0-9._-]+", "_", Path(name).stem).strip("._") or f"part_{i}"
        out.append(stem if stem not in out else f"{stem}_{i}")
    return out


def _write_posed_parts(folder: Path, meshes: Sequence[tuple[np.ndarray, np.ndarray] | None], names: Sequence[str],
                       sources: Sequence[str | None]) -> None:
    """``folder/<stem>.<ext>``: every mesh part moved into the output frame (its file's format, PLY for
    formats trimesh cannot write and for meshes given in memory); nothing when no part is a mesh."""
    import trimesh

    if all(m is None for m in meshes):
        return
    folder.mkdir()
    for m, stem, src in zip(meshes, part_stems(names), sources, strict=True):
        if m is None:
            continue
        ext = Path(src).suffix.lower() if src else ""
        ext = ext if ext in _EXPORTABLE else ".ply"
        trimesh.Trimesh(m[0], m[1], process=False).export(str(folder / f"{stem}{ext}"), file_type=ext[1:])


def _write_glb(path: Path, meshes: Sequence[tuple[np.ndarray, np.ndarray] | None], transforms: np.ndarray,
               colors: np.ndarray, names: Sequence[str]) -> None:
    """One GLB scene: part i's mesh moved by its transform, its colour, its node and mesh named after
    the input part (:func:`part_stems`)."""
    import trimesh

    scene = trimesh.Scene()
    for i, (m, stem) in enumerate(zip(meshes, part_stems(names), strict=True)):
        assert m is not None
        mesh = trimesh.Trimesh(m[0], m[1], process=False)
        mesh.apply_transform(transforms[i])
        mesh.visual.face_colors = np.append((colors[i] * 255).astype(np.uint8), 255)
        scene.add_geometry(mesh, node_name=stem, geom_name=stem)
    path.write_bytes(scene.export(file_type="glb"))


def _points_per_part(meta: dict[str, Any], path: Path) -> int:
    """The checkpoint's points per part: its data record, else its experiment's dataset meta.json."""
    n = meta.get("data", {}).get("points_per_part")
    if isinstance(n, int) and n > 0:
        return n
    data_path = meta.get("experiment", {}).get("data", {}).get("path")
    if data_path and (Path(data_path) / "meta.json").is_file():
        try:
            return int(json.loads((Path(data_path) / "meta.json").read_text())["points_per_part"])
        except (ValueError, KeyError, TypeError):
            pass
    raise CheckpointError(f"{path}: cannot tell the model's points per part (its training data "
                          f"{data_path!r} is not here); pass --points / n_points=")


class Assembler:
    """A loaded checkpoint that assembles parts (see the module docstring for the frames)."""

    def __init__(self, checkpoint: str | os.PathLike, n_points: int | None = None, device: str = "cpu"):
        from spaformer.engine.weights import resolve_weights  # a path, else a shipped checkpoint's name

        ck = load_checkpoint(resolve_weights(checkpoint))
        self.checkpoint = str(ck.path)
        dev = resolve_device(device)
        self.model = ck.build_model().to(dev)
        self.model.eval()
        self._predict = make_predictor(self.model, dev)
        self.max_parts = int(ck.model_config.get("max_parts", 20))
        if n_points is not None and n_points < 1:
            raise ValueError(f"points per part must be >= 1, got {n_points}")
        self.n_points = n_points if n_points is not None else _points_per_part(ck.meta, ck.path)
        self.points_source = "given" if n_points is not None else "checkpoint"
        safety.check_points_per_part(self.n_points, "--points" if n_points is not None
                                     else f"{ck.path / 'checkpoint.json'}: data.points_per_part")
        from spaformer.engine.inference import checkpoint_inputs

        self.inputs = checkpoint_inputs(ck.meta, ck.path)  # how the model reads its parts
        self.pattern = training_pattern(ck.meta)
        found = order_predictor_dir(ck.path)
        self.order_model = load_order_predictor(found, dev) if found is not None else None

    @property
    def default_order(self) -> str:
        """``predicted`` when the checkpoint has an order predictor, else ``input``."""
        return "predicted" if self.order_model is not None else "input"

    @property
    def order_warning(self) -> str | None:
        """The one-line warning of assembling in the input order by default (None with a predictor)."""
        if self.order_model is not None:
            return None
        return (f"warning: {self.checkpoint} has no order predictor: assembling in the input order, but the "
                f"model was trained on {self.pattern!r} orders; choose with --order predicted|input|refine|"
                f"{self.pattern}|3,1,0,2 (or --order-file)")

    def _order_spec(self, order: Sequence[int] | str | None, ground_truth: bool, num_parts: int
                    ) -> tuple[OrderSpec, np.ndarray | None]:
        if order is None:
            return OrderSpec(self.default_order), None
        if isinstance(order, str):
            spec = parse_order_spec(order)
            if spec.needs_ground_truth and not ground_truth:
                raise ValueError(f"--order {spec.pattern}: this pattern is computed from the assembled ground "
                                 f"truth; give the parts in their assembled pose with --gt, or use --order "
                                 f"predicted, refine or input")
            if spec.kind != "explicit":
                return spec, None
            return spec, parse_order(order, num_parts)
        return OrderSpec("explicit", text=",".join(map(str, order))), validate_order(np.asarray(order),
                                                                                     num_parts, "order")

    def assemble(
        self,
        parts: Sequence[Any],
        order: Sequence[int] | str | None = None,
        *,
        seed: int = 0,
        ground_truth: bool = False,
        search: int = 1,
    ) -> AssemblyResult:
        """Assemble ``parts`` (paths, (N, 3) arrays or trimesh meshes, any pose and scale).

        order: ``order[k]`` = the part assembled at step k, or a mode of
        :mod:`spaformer.engine.ordering` (``"predicted"``, ``"input"``, ``"refine"``, a pattern name
        with ``ground_truth``, ``"3,1,0,2"``); default :attr:`default_order`. With ``ground_truth``
        the parts are taken as given in their assembled pose, and each gets its part chamfer
        against it. search: assemble with the ``search`` most likely predicted orders and keep the
        most self-consistent assembly (``--order-search``; needs the ``predicted`` order).
        """
        if len(parts) == 0:
            raise ValueError("no parts to assemble")
        if len(parts) > self.max_parts:
            raise ValueError(f"{len(parts)} parts given; this model ({self.checkpoint}) assembles at most "
                             f"{self.max_parts}")
        inputs = [as_part(p, i) for i, p in enumerate(parts)]
        names = [p.name for p in inputs]
        spec, explicit = self._order_spec(order, ground_truth, len(inputs))
        seeds = [part_seed(p, seed) for p in inputs]
        sampled = [sample_part(p, self.n_points, np.random.default_rng(s)) for p, s in zip(inputs, seeds, strict=True)]
        record = build_assembly(sampled, shape_id="assemble", category="object", given_order=explicit,
                                part_names=names, config=BuildConfig(n_points=self.n_points,
                                                                     max_parts=self.max_parts))
        # slot i = input i; each part's model points are drawn by its own seed (order-independent)
        batch = collate([to_sequence(record, np.arange(len(inputs)), inputs=self.inputs, seed_key=[seed],
                                     part_keys=[s[1] for s in seeds])])
        ordered = OrderedPredictor(self._predict, spec, self.pattern, self.order_model, search=search,
                                   explicit=None if explicit is None else (lambda b, _batch: explicit))
        pred_slots = ordered(batch).numpy().astype(np.float64)
        pred = pred_slots  # the batch's slots are the inputs
        order_arr = ordered.last_orders[0]
        source = spec.label() + (" (default)" if order is None else "")
        if spec.kind == "refine":
            source += f" ({ordered.refine_rounds[0]} re-assemblies)"
        if search > 1:
            source += f" (best of {search} by self-consistency)"
        steps = np.empty(len(inputs), dtype=np.int64)
        steps[order_arr] = np.arange(len(inputs))
        scale = float(record.scale)
        canon = torch.from_numpy(record.points).double()
        assembled = apply_pose(torch.from_numpy(pred), canon).numpy() / scale
        rec_poses = record.poses.astype(np.float64)
        transforms = np.stack([input_to_output(rec_poses[i], pred[i], scale, record.center)
                               for i in range(len(inputs))])
        gt_assembled = errors = None
        if ground_truth:
            from spaformer.scoring.metrics import score_batch

            rec = score_batch(batch, torch.from_numpy(pred_slots).float())[0]
            errors = np.asarray(rec.part_cd, dtype=np.float64)
            gt_assembled = record.assembled_points().astype(np.float64) / scale
        return AssemblyResult(
            names=names, sources=[p.source for p in inputs], order=order_arr, steps=steps,
            pred_poses=pred, transforms=transforms,
            input_points=np.stack(sampled), assembled=assembled, gt_assembled=gt_assembled,
            part_errors=errors, record=record, meshes=[p.mesh for p in inputs],
            checkpoint=self.checkpoint, order_source=source,
        )


AssemblyPipeline = Assembler


def load(checkpoint: str | os.PathLike, n_points: int | None = None, device: str = "cpu") -> Assembler:
    """``spaformer.load(checkpoint).assemble(parts, order)``: see :class:`Assembler`."""
    return Assembler(checkpoint, n_points=n_points, device=device)


__all__ = [
    "Assembler", "AssemblyPipeline", "AssemblyResult", "DegenerateGeometryError",
    "PartFormatError", "load", "parse_order", "read_part",
]
