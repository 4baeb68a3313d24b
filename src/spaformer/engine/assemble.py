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
one factor. The default order, when none is given, is the parts in the order they were passed.

If the parts are given in their assembled pose (``ground_truth=True``), the record's poses are the
ground truth and every part gets its part chamfer (the metric protocol, matched within groups).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from spaformer.data.importers.common import MESH_EXTENSIONS, MeshReadError, SourceFormatError, load_mesh
from spaformer.data.loader import collate, to_sequence
from spaformer.data.record import Assembly, BuildConfig, build_assembly, validate_order
from spaformer.engine.checkpoint import CheckpointError, load_checkpoint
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
    if ext not in PART_EXTENSIONS:
        raise PartFormatError(f"{p}: unknown part format {ext or '(no extension)'!r}; expected one of "
                              f"{', '.join(PART_EXTENSIONS)}")
    if not p.is_file():
        raise PartFormatError(f"{p}: part file does not exist")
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

    def save(self, out_dir: str | os.PathLike, overwrite: bool = False, pictures: bool = True) -> Path:
        """Write poses.json, assembled.ply, assembled.glb (mesh inputs), assembled.png (the prediction,
        above the ground truth when it is known), steps.png and viewer.html into ``out_dir``
        atomically (a temp dir renamed into place)."""
        from spaformer.viz.render import part_colors, render_assembly, render_comparison, render_steps
        from spaformer.viz.viewer import write_viewer

        out = Path(out_dir)
        if out.exists() and not overwrite:
            raise FileExistsError(f"{out}: already exists (pass --overwrite / overwrite=True to replace it)")
        tmp = out.with_name(out.name + ".tmp")
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        try:
            (tmp / "poses.json").write_text(json.dumps(self.poses_json(), indent=1))
            colors = part_colors(self.num_parts)
            _write_cloud_ply(tmp / "assembled.ply", self.assembled, colors)
            if all(m is not None for m in self.meshes):
                _write_glb(tmp / "assembled.glb", self.meshes, self.transforms, colors)
            if pictures:
                pa = self.part_accuracy
                title = f"{self.num_parts} parts" + (f", PA {100 * pa:.0f}%" if pa is not None else "")
                if self.gt_assembled is not None:  # prediction above the ground truth, same colours
                    render_comparison(self.assembled, self.gt_assembled, tmp / "assembled.png", title=title)
                else:
                    render_assembly(self.assembled, tmp / "assembled.png", title=title)
                render_steps(self.assembled, self.order, tmp / "steps.png", columns=min(self.num_parts, 6))
            write_viewer(tmp / "viewer.html", self.assembled, self.order, names=self.names,
                         gt_parts=self.gt_assembled, errors=self.part_errors, title=out.name)
            if out.exists():
                shutil.rmtree(out)
            os.replace(tmp, out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return out


def _write_cloud_ply(path: Path, parts: np.ndarray, colors: np.ndarray) -> None:
    import trimesh

    pts = parts.reshape(-1, 3)
    rgba = np.concatenate([np.repeat(colors, parts.shape[1], axis=0), np.ones((len(pts), 1))], axis=1)
    trimesh.PointCloud(pts, colors=(rgba * 255).astype(np.uint8)).export(str(path))


def _write_glb(path: Path, meshes: Sequence[tuple[np.ndarray, np.ndarray] | None], transforms: np.ndarray,
               colors: np.ndarray) -> None:
    import trimesh

    scene = trimesh.Scene()
    for i, m in enumerate(meshes):
        assert m is not None
        mesh = trimesh.Trimesh(m[0], m[1], process=False)
        mesh.apply_transform(transforms[i])
        mesh.visual.face_colors = np.append((colors[i] * 255).astype(np.uint8), 255)
        scene.add_geometry(mesh, node_name=f"part_{i}")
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

    def assemble(
        self,
        parts: Sequence[Any],
        order: Sequence[int] | None = None,
        *,
        seed: int = 0,
        ground_truth: bool = False,
    ) -> AssemblyResult:
        """Assemble ``parts`` (paths, (N, 3) arrays or trimesh meshes, any pose and scale).

        order: ``order[k]`` = the part assembled at step k (default: the input order). With
        ``ground_truth`` the parts are taken as given in their assembled pose, and each gets its
        part chamfer against it.
        """
        if len(parts) == 0:
            raise ValueError("no parts to assemble")
        if len(parts) > self.max_parts:
            raise ValueError(f"{len(parts)} parts given; this model ({self.checkpoint}) assembles at most "
                             f"{self.max_parts}")
        inputs = [as_part(p, i) for i, p in enumerate(parts)]
        names = [p.name for p in inputs]
        if order is None:
            order_arr, source = np.arange(len(inputs), dtype=np.int64), "input order (default)"
        else:
            order_arr, source = validate_order(np.asarray(order), len(inputs), "order"), "given"
        rng = np.random.default_rng(seed)
        sampled = [sample_part(p, self.n_points, rng) for p in inputs]
        record = build_assembly(sampled, shape_id="assemble", category="object", given_order=order_arr,
                                part_names=names, config=BuildConfig(n_points=self.n_points,
                                                                     max_parts=self.max_parts))
        batch = collate([to_sequence(record, order_arr)])
        pred_slots = self._predict(batch).numpy().astype(np.float64)
        pred = np.empty_like(pred_slots)
        pred[order_arr] = pred_slots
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
            errors = np.empty(len(inputs))
            errors[order_arr] = np.asarray(rec.part_cd)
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
