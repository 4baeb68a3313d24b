"""``spaformer data show --shape`` (ids first, ``#N`` an index) and ``data meshes`` (an object samples
the same points whether imported alone or with its siblings)."""

from __future__ import annotations

import numpy as np
import pytest

from spaformer.cli import main
from spaformer.data.store import open_dataset, write_dataset


@pytest.fixture(scope="module")
def numeric_ids(tmp_path_factory, tiny_shapes):
    """Two shapes whose ids are numbers, in the order ("1", "0"): id 1 is index 0 and id 0 is index 1."""
    import dataclasses

    shapes = [dataclasses.replace(tiny_shapes[0], shape_id="1"), dataclasses.replace(tiny_shapes[2], shape_id="0")]
    return write_dataset(tmp_path_factory.mktemp("ids") / "ds", shapes, {"test": ["1", "0"]})


@pytest.mark.parametrize(("shape", "title", "how"), [
    ("1", "1 (Table, 5 parts)", "id '1'"),
    ("#1", "0 (Box, 2 parts)", "index 1"),
    ("#-2", "1 (Table, 5 parts)", "index -2"),
    ("0", "0 (Box, 2 parts)", "id '0'"),
])
def test_show_reads_ids_first_and_hash_n_as_an_index(numeric_ids, tmp_path, capsys, shape, title, how):
    assert main(["data", "show", str(numeric_ids), "--shape", shape, "--out", str(tmp_path / "s.png")]) == 0
    out = capsys.readouterr().out
    assert f": {title}; --shape read as {how}" in out


def test_show_says_when_a_number_that_is_no_id_was_read_as_an_index(numeric_ids, tmp_path, capsys):
    assert main(["data", "show", str(numeric_ids), "--shape", "-1", "--out", str(tmp_path / "s.png")]) == 0
    assert "0 (Box, 2 parts); --shape read as index -1 (no shape has id '-1'; #-1 says index)" in \
        capsys.readouterr().out
    assert main(["data", "show", str(numeric_ids), "--shape", "#2", "--out", str(tmp_path / "s.png")]) == 1
    assert "index out of range for the 2 shapes" in capsys.readouterr().err


def test_an_object_samples_the_same_points_alone_and_with_its_siblings(tmp_path, hand):
    import trimesh

    root = tmp_path / "meshes"
    for name, shift in (("applaro", 0.0), ("other", 3.0)):
        obj = root / "Bench" / name
        obj.mkdir(parents=True)
        for i, (center, extents) in enumerate([((0, 0.5, 0), (1.0, 0.1, 0.6)), ((0.3, 0.2, 0), (0.1, 0.4, 0.1))]):
            box = trimesh.creation.box(extents=extents)
            box.apply_translation(np.add(center, shift))
            box.export(obj / f"part{i}.obj")
    common = ["--points", "32", "--workers", "1", "--no-progress"]
    assert main(["data", "meshes", str(root), "--out", str(tmp_path / "all"), *common]) == 0
    assert main(["data", "meshes", str(root / "Bench" / "applaro"), "--out", str(tmp_path / "one"), *common]) == 0
    both, alone = open_dataset(tmp_path / "all"), open_dataset(tmp_path / "one")
    assert alone.shape_ids == ["applaro"] and "Bench/applaro" in both.shape_ids
    a, b = alone[0], both[both.index_of("Bench/applaro")]
    assert np.array_equal(a.points, b.points) and np.array_equal(a.poses, b.poses)
