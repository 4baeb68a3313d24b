"""Flat-pack furniture: the board shapes (sizes and areas by hand), every new kind as a valid record,
the fused decompositions (hand-derived extents), determinism and the streams of a flat-pack build."""

from __future__ import annotations

import numpy as np
import pytest

from spaformer.data.synthetic import flatpack_furnishings, flatpack_seating, flatpack_storage, flatpack_tables, panels
from spaformer.data.synthetic import primitives as pr
from spaformer.data.synthetic.builder import ShapeTask, generate_parts, isolated_parts, parts_to_record
from spaformer.data.synthetic.categories import FLATPACK_GENERATORS
from spaformer.geometry.frames import triangle_areas

KINDS = {
    "Chair": (flatpack_seating.chair, flatpack_seating.KINDS),
    "Table": (flatpack_tables.table, flatpack_tables.KINDS),
    "StorageFurniture": (flatpack_storage.storage_furniture, flatpack_storage.KINDS),
    "Bed": (flatpack_furnishings.bed, flatpack_furnishings.KINDS),
}


def area(m: pr.Mesh) -> float:
    return float(triangle_areas(m.vertices, m.faces).sum())


def test_grid_extrusion_of_an_arch_has_only_its_outer_surface():
    # Cells (0,0) (0,1) (1,1) (2,0) (2,1) of a 3 x 2 grid of unit cells: an arch, 5 cells of area 1.
    filled = np.array([[True, True], [False, True], [True, True]])
    m = pr.grid_extrusion([0, 1, 2, 3], [0, 1, 2], filled, 0.5)
    # Front and back 2 * 5; walls: the outline 1+1+1+1+1+2+3+2 = 12 long, 0.5 deep. No inner walls.
    assert area(m) == pytest.approx(10 + 12 * 0.5)
    np.testing.assert_allclose(m.bounds, [[0, 0, -0.25], [3, 2, 0.25]])
    turned = pr.grid_extrusion([0, 1, 2, 3], [0, 1, 2], filled, 0.5, axes=(2, 1))
    np.testing.assert_allclose(turned.bounds, [[-0.25, 0, 0], [0.25, 2, 3]])  # u along z, v along y


def test_grid_extrusion_of_a_frame_has_inner_walls():
    filled = np.ones((3, 3), dtype=bool)
    filled[1, 1] = False
    m = pr.grid_extrusion([0, 1, 2, 3], [0, 1, 2, 3], filled, 0.2)
    assert area(m) == pytest.approx(2 * 8 + (12 + 4) * 0.2)


def test_grid_extrusion_rejects_bad_grids():
    with pytest.raises(ValueError, match="filled must be"):
        pr.grid_extrusion([0, 1], [0, 1], np.ones((2, 1), bool), 1.0)
    with pytest.raises(ValueError, match="increasing"):
        pr.grid_extrusion([0, 0, 1], [0, 1], np.ones((2, 1), bool), 1.0)
    with pytest.raises(ValueError, match="axes"):
        pr.grid_extrusion([0, 1], [0, 1], np.ones((1, 1), bool), 1.0, axes=(1, 1))


def test_legged_frame_is_two_legs_and_a_rail():
    # 1.0 wide, 0.8 tall, legs 0.1, one rail from 0.7 to 0.8: a U-frame (the seat rail of a chair).
    assert panels.frame_holes(1.0, 0.8, 0.1, [(0.7, 0.8)]) == [(0.1, 0.0, 0.9, 0.7)]
    m = panels.legged_frame(1.0, 0.8, 0.1, [(0.7, 0.8)], 0.02, center=(0, 0.4, 0))
    np.testing.assert_allclose(m.bounds, [[-0.5, 0, -0.01], [0.5, 0.8, 0.01]])
    # Face 2 * 0.1 * 0.8 + 0.8 * 0.1 = 0.24 (twice); outline 1 + 2 * 0.8 + 2 * 0.1 + 2 * 0.7 + 0.8 = 5.0.
    assert area(m) == pytest.approx(2 * 0.24 + 5.0 * 0.02)
    # A low stretcher as well (an H); a band reaching the top and one lower down leave two holes.
    assert panels.frame_holes(1.0, 0.8, 0.1, [(0.2, 0.25), (0.7, 0.8)]) == [
        (0.1, 0.0, 0.9, 0.2),
        (0.1, 0.25, 0.9, 0.7),
    ]


def test_board_with_a_notch_and_a_slot():
    # A side panel 0.5 deep, 1.0 tall, with feet: a notch at the bottom; and a handle slot.
    m = panels.board(0.5, 1.0, 0.02, [(0.1, 0.0, 0.4, 0.1), (0.2, 0.8, 0.3, 0.85)], axes=(2, 1))
    face = 0.5 * 1.0 - 0.3 * 0.1 - 0.1 * 0.05
    outline = 2 * (0.5 + 1.0) + 2 * 0.1 + 2 * (0.1 + 0.05)  # the notch adds its two sides, the slot its rim
    assert area(m) == pytest.approx(2 * face + outline * 0.02)
    np.testing.assert_allclose(m.bounds, [[-0.01, -0.5, -0.25], [0.01, 0.5, 0.25]])


def test_l_and_u_profiles():
    m = panels.l_profile(0.3, 0.2, 0.02, 1.0, axes=(0, 2), corner=(1.0, 0.5, 1.0), signs=(-1, -1))
    np.testing.assert_allclose(m.bounds, [[0.7, 0.0, 0.8], [1.0, 1.0, 1.0]])  # arms point inwards
    section = 0.3 * 0.02 + 0.02 * (0.2 - 0.02)
    assert area(m) == pytest.approx(2 * section + 2 * (0.3 + 0.2) * 1.0)
    u = panels.u_profile(0.6, 0.3, 0.02, 1.0, axes=(0, 1))
    np.testing.assert_allclose(u.bounds, [[-0.3, 0, -0.5], [0.3, 0.3, 0.5]])
    section = 0.6 * 0.02 + 2 * 0.02 * 0.28
    outline = 2 * 0.6 + 4 * 0.3 - 2 * 0.02
    assert area(u) == pytest.approx(2 * section + outline * 1.0)


def test_tray_is_a_top_on_an_apron_ring():
    m = panels.tray(1.0, 0.6, 0.03, 0.1, 0.02, 0.05, (0, 0.7, 0))
    lo, hi = m.bounds
    np.testing.assert_allclose([lo[0], hi[0], lo[2], hi[2], hi[1]], [-0.5, 0.5, -0.3, 0.3, 0.715])
    assert lo[1] == pytest.approx(0.7 - 0.015 - 0.1 + 0.002)  # the apron hangs 0.1 under the top


def test_drawer_is_five_boards_behind_its_front():
    boards = panels.drawer(0.5, 0.2, 0.4, 0.015, (0.0, 0.5, 0.3), grip=True, key="d")
    assert [b[0] for b in boards] == ["drawer_front", "drawer_side", "drawer_side", "drawer_back", "drawer_bottom"]
    assert [b[2] for b in boards] == ["d_front", "d_side", "d_side", "d_back", "d_bottom"]
    front = boards[0][1].bounds
    np.testing.assert_allclose(front, [[-0.25, 0.4, 0.2925], [0.25, 0.6, 0.3075]])
    for label, mesh, _ in boards[1:]:
        lo, hi = mesh.bounds
        assert front[0, 0] < lo[0] and hi[0] < front[1, 0], label  # the box is narrower than its front
        assert front[0, 1] < lo[1] and hi[1] < front[1, 1], label
        assert hi[2] <= front[0, 2] + 0.0021, label  # behind the front (2 mm into it at most)
    # The grip: a slot through the front, so it has less face than a plain 0.5 x 0.2 board.
    assert area(boards[0][1]) < 2 * 0.5 * 0.2 + 2 * (0.5 + 0.2) * 0.015


@pytest.mark.parametrize("category", list(KINDS))
def test_every_flatpack_kind_gives_valid_records(category):
    """Every kind, built through the builder's own path (sampling, ``build_assembly``, contact
    retries): a valid record of 2..20 parts, every part touching another, copies of one prototype
    in one geometric group."""
    gen, kinds = KINDS[category]
    assert FLATPACK_GENERATORS[category] is gen
    for j, kind in enumerate(kinds):
        for k in range(2):
            parts = gen(np.random.default_rng([7, j, k]), kind=kind)
            assert 2 <= len(parts) <= 20, (kind, len(parts))
            asm = parts_to_record(parts, ShapeTask(category, 100 * j + k, 0, 256))
            asm.validate()
            assert list(asm.sem_labels) == [p.label for p in parts]
            assert isolated_parts(asm) == 0, (kind, k)
            by_key: dict[str, set[int]] = {}
            for p, g in zip(parts, asm.geo_ids.tolist(), strict=True):
                by_key.setdefault(p.key, set()).add(g)
            assert all(len(g) == 1 for g in by_key.values()), (kind, by_key)
    with pytest.raises(ValueError, match="kind 'sofa'"):
        gen(np.random.default_rng(0), kind="sofa")


class MidRng:
    """A stand-in random generator: every uniform draw is the middle of its range, ``random()`` is
    ``r`` (0.99: no optional part; 0: every one), ``choice`` the first option, ``integers`` the
    lowest value; so the generators' sizes can be derived by hand."""

    def __init__(self, r: float = 0.99):
        self.r = r

    def uniform(self, low: float, high: float) -> float:
        return (low + high) / 2

    def random(self) -> float:
        return self.r

    def choice(self, options, p=None):
        return options[0]

    def integers(self, low: int, high: int | None = None) -> int:
        return low


def _part(parts, label):
    (match,) = [p for p in parts if p.label == label]
    return match.mesh.bounds


def test_chair_back_frame_spans_the_rear_legs_and_the_back():
    parts = flatpack_seating.chair(MidRng(), kind="frames")
    assert [p.label for p in parts] == ["back_frame", "front_frame", "side_rail", "side_rail", "seat"]
    # w = 0.48, d = 0.45, h = 0.45, seat 0.025 thick (under = 0.425); legs 0.0425 wide, frames 0.035
    # thick; back 0.425 above the seat board's underside, sunk 4 mm: the frame rises from the
    # floor to 0.425 + 0.425 + 0.025 - 0.004 = 0.871, its plane at the back of the seat.
    np.testing.assert_allclose(_part(parts, "back_frame"), [[-0.24, 0, -0.225], [0.24, 0.871, -0.19]], atol=1e-9)
    np.testing.assert_allclose(_part(parts, "front_frame"), [[-0.24, 0, 0.19], [0.24, 0.425, 0.225]], atol=1e-9)
    # Through the builder: in the assembled record (normalised so the largest part extent, the back
    # frame's 0.871, is 1) the back frame is as tall as the whole chair and as wide as the seat.
    asm = parts_to_record(parts, ShapeTask("Chair", 0, 0, 1000))
    world = asm.assembled_points()
    frame, every = np.ptp(world[0], axis=0), np.ptp(world.reshape(-1, 3), axis=0)
    np.testing.assert_allclose(frame[1], every[1], atol=1e-6)
    np.testing.assert_allclose(frame[[0, 2]] / frame[1], [0.48 / 0.871, 0.035 / 0.871], rtol=0.01)
    assert 0.97 < frame[1] <= 1.0  # the scale comes from the PCA frame of the samples, turned a little


def test_side_frame_holds_front_leg_rear_leg_and_back_post():
    parts = flatpack_seating.chair(MidRng(r=0.0), kind="side_frames")
    # A tall frame (r = 0): one board 0.026 thick from the floor to h + back = 0.45 + 0.425, as
    # deep as the seat (0.45), with the rear post going on up as the back post.
    lo, hi = [p for p in parts if p.label == "side_frame"][0].mesh.bounds
    np.testing.assert_allclose([lo[1], hi[1], lo[2], hi[2], hi[0] - lo[0]], [0, 0.875, -0.225, 0.225, 0.026])


def test_table_leg_frames_reach_from_the_floor_to_the_top():
    parts = flatpack_tables.table(MidRng(), kind="panel_sides")
    # h = 0.735, top 0.035 thick: the U-frames stand on the floor and reach 4 mm into the top.
    frames = [p.mesh.bounds for p in parts if p.label in ("leg_frame", "side_leg_frame")]
    assert len(frames) == 4
    for lo, hi in frames:
        assert lo[1] == pytest.approx(0.0) and hi[1] == pytest.approx(0.735 - 0.035 + 0.004)


def test_flatpack_shapes_are_deterministic_and_nested():
    for c in FLATPACK_GENERATORS:
        a = generate_parts(c, 3, seed=2, flatpack_share=0.5)
        b = generate_parts(c, 3, seed=2, flatpack_share=0.5)
        assert [p.key for p in a] == [p.key for p in b]
        for p, q in zip(a, b, strict=True):
            np.testing.assert_array_equal(p.mesh.vertices, q.mesh.vertices)
    # The style is the first draw u of the shape's stream (seed, category 0, k, 0, 1): flat-pack
    # when u < share. So shares 0.3 and 0.6 give the same shape unless 0.3 <= u < 0.6.
    seen = set()
    for k in range(16):
        u = np.random.default_rng([0, 0, k, 0, 1]).random()
        low = generate_parts("Chair", k, flatpack_share=0.3)
        high = generate_parts("Chair", k, flatpack_share=0.6)
        same = len(low) == len(high) and all(
            np.array_equal(p.mesh.vertices, q.mesh.vertices) for p, q in zip(low, high, strict=True)
        )
        assert same == (not 0.3 <= u < 0.6), (k, u)
        seen.add(0.3 <= u < 0.6)
    assert seen == {True, False}


def test_a_flatpack_build_repeats_no_classic_shape():
    """Every shape of a build with a share > 0 comes from other streams, classic ones too (so the
    `flatpack` set holds no shape of the `full` set's test split)."""
    for c in ("Mug", "Chair"):
        classic = generate_parts(c, 0)
        other = generate_parts(c, 0, flatpack_share=1e-9)  # classic style, other stream
        assert not np.array_equal(classic[0].mesh.vertices, other[0].mesh.vertices)
    with pytest.raises(ValueError, match="flatpack_share"):
        generate_parts("Chair", 0, flatpack_share=1.5)


def test_flatpack_share_one_gives_new_decompositions():
    labels = {p.label for c in FLATPACK_GENERATORS for k in range(40) for p in generate_parts(c, k, flatpack_share=1.0)}
    assert {
        "back_frame",
        "front_frame",
        "side_frame",
        "seat_back",
        "leg_frame",
        "end_frame",
        "drawer_front",
        "drawer_side",
        "drawer_bottom",
        "plinth",
        "post",
        "bracket",
        "headboard",
    } <= labels
