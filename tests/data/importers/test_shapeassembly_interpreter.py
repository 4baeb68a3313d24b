"""The ShapeAssembly interpreter: hand-derived cases, SEMANTICS.md's synthetic worked examples
(sections 11.4, 11.5) and properties (mirrored copies, even spacing, coinciding attach points)."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from spaformer.data.importers.shapeassembly import execute_block, execute_program, parse_program
from spaformer.data.importers.shapeassembly.solvers import FINE_TOL, Cuboid, min_rotation, nearest_lattice_pair

ATOL = 1e-3


def run(text: str):
    return execute_program(parse_program(text, "test.txt"))


def block(lines: list[str], bbox=(1.0, 1.0, 1.0), name="Program_0") -> str:
    body = "".join(f"\t{ln}\n" for ln in lines)
    return f"Assembly {name} {{\n\tbbox = Cuboid({bbox[0]}, {bbox[1]}, {bbox[2]}, True)\n{body}}}\n"


def check_leaf(leaf, center, sizes, right=(1, 0, 0), up=(0, 1, 0), front=(0, 0, 1), atol=ATOL):
    np.testing.assert_allclose(leaf.box.center, center, atol=atol)
    np.testing.assert_allclose(leaf.box.sizes, sizes, atol=atol)
    np.testing.assert_allclose(leaf.box.axes, np.array([right, up, front], dtype=float).T, atol=atol)


# -- hand-derived cases -------------------------------------------------------------------------

def test_first_attach_translates():
    # bottom centre of a 0.2 x 0.4 x 0.2 box onto bbox (0.25, 0, 0.5) = (-0.25, -0.5, 0).
    leaves = run(block(["cube0 = Cuboid(0.2, 0.4, 0.2, True)",
                        "attach(cube0, bbox, 0.5, 0, 0.5, 0.25, 0, 0.5)"]))
    check_leaf(leaves[0], (-0.25, -0.3, 0.0), (0.2, 0.4, 0.2), atol=1e-12)


def test_squeeze_aligned_hangs_from_the_face_without_stretching():
    # Section 5: an aligned cuboid is placed by its top; the second attach (solver G) stops because
    # the box lies inside bbox. Top centre onto bbox (0.1, 1, 0.9) = (-0.4, 0.5, 0.4).
    leaves = run(block(["cube0 = Cuboid(0.1, 0.3, 0.1, True)", "squeeze(cube0, bbox, bbox, top, 0.1, 0.9)"]))
    check_leaf(leaves[0], (-0.4, 0.35, 0.4), (0.1, 0.3, 0.1), atol=1e-12)


def test_solver_g_grows_to_contact():
    # cube1 spans y in [-0.5, -0.3] and cube0 y in [0.4, 0.5]; the nearest lattice pair (smallest
    # indices) is x = (-0.2, -0.3, -0.2) on cube1, y = (-0.2, 0.4, -0.2) on cube0: rho = (0, 1, 0),
    # kappa = (-1/2, 1/2, -1/2), D = (0, 0.7, 0): height 0.2 -> 0.9, the far corner (0.2, -0.5, 0.2)
    # stays, so the centre is (0, -0.05, 0).
    leaves = run(block([
        "cube0 = Cuboid(0.4, 0.1, 0.4, True)",
        "cube1 = Cuboid(0.4, 0.2, 0.4, True)",
        "attach(cube0, bbox, 0.5, 1, 0.5, 0.5, 1, 0.5)",
        "attach(cube1, bbox, 0.5, 0, 0.5, 0.5, 0, 0.5)",
        "attach(cube1, cube0, 0.5, 1, 0.5, 0.5, 0, 0.5)",
    ]))
    check_leaf(leaves[0], (0, 0.45, 0), (0.4, 0.1, 0.4), atol=1e-12)
    check_leaf(leaves[1], (0, -0.05, 0), (0.4, 0.9, 0.4), atol=1e-12)


def test_solver_s2_stretches_and_rotates():
    # Top centre at g1 = (0, 0.5, 0), bottom centre to g2 = (0.3, -0.5, 0): the height becomes
    # |g2 - g1| = sqrt(1.09) and the box turns by atan(0.3) about +z, centred between g1 and g2
    # (to the 1e-8 guard in the resize's denominator).
    leaves = run(block([
        "cube0 = Cuboid(0.1, 0.5, 0.1, False)",
        "attach(cube0, bbox, 0.5, 1, 0.5, 0.5, 1, 0.5)",
        "attach(cube0, bbox, 0.5, 0, 0.5, 0.8, 0, 0.5)",
    ]))
    t = np.arctan(0.3)
    check_leaf(leaves[0], (0.15, 0, 0), (0.1, np.sqrt(1.09), 0.1), right=(np.cos(t), np.sin(t), 0),
               up=(-np.sin(t), np.cos(t), 0), atol=1e-7)


def test_reflect_and_translate_copies_are_named_and_placed():
    leaves = run(block([
        "cube0 = Cuboid(0.1, 0.2, 0.1, True)",
        "attach(cube0, bbox, 0.5, 0, 0.5, 0.2, 0, 0.5)",  # centre (-0.3, -0.4, 0)
        "reflect(cube0, X)",  # cube1 at (0.3, -0.4, 0)
        "translate(cube0, Z, 2, 0.4)",  # cube2, cube3 at z = 0.2, 0.4 (step 0.4 * 1 / 2)
    ]))
    assert [lf.name for lf in leaves] == ["cube0", "cube1", "cube2", "cube3"]
    assert [lf.copy for lf in leaves] == ["", "reflect X", "translate 1", "translate 2"]
    assert {lf.origin for lf in leaves} == {"cube0"}
    centres = [(-0.3, -0.4, 0), (0.3, -0.4, 0), (-0.3, -0.4, 0.2), (-0.3, -0.4, 0.4)]
    for lf, c in zip(leaves, centres, strict=True):
        check_leaf(lf, c, (0.1, 0.2, 0.1), atol=1e-12)


def test_translate_target_is_clamped_to_the_target():
    # Copies step 0.5 in x; the second copy's point would be at x = -0.3 + 2 * 0.5 = 0.7 > 0.5, so it
    # is clamped onto bbox's right side.
    leaves = run(block([
        "cube0 = Cuboid(0.1, 0.1, 0.1, True)",
        "attach(cube0, bbox, 0, 0, 0, 0.2, 0, 0)",
        "translate(cube0, X, 2, 1.0)",
    ]))
    xs = [lf.box.center[0] - 0.05 for lf in leaves]  # the attached (left) faces
    np.testing.assert_allclose(xs, [-0.3, 0.2, 0.5], atol=1e-12)


def test_hierarchy_places_scales_and_flips_sub_assemblies():
    # Program_1 (0.4 x 0.2 x 0.2) sits on the floor at x = -0.3; its child leg is scaled by the
    # ratio of the Program_1 cuboid (resized to 0.4 wide) to the block's bbox (0.2 wide), with the
    # centre offset unscaled. The reflected copy is the flipped instance at x = +0.3.
    text = block([
        "Program_1 = Cuboid(0.2, 0.2, 0.2, True)",
        "Program_1 = Cuboid(0.4, 0.2, 0.2, True)",
        "attach(Program_1, bbox, 0.5, 0, 0.5, 0.2, 0, 0.5)",
        "reflect(Program_1, X)",
    ]) + block(["cube0 = Cuboid(0.05, 0.2, 0.05, True)", "attach(cube0, bbox, 0, 0, 0, 0, 0, 0)"],
               bbox=(0.2, 0.2, 0.2), name="Program_1")
    leaves = run(text)
    assert [lf.path for lf in leaves] == ["Program_0/Program_1/cube0", "Program_0/cube1/cube0"]
    # local leg centre (-0.075, 0, -0.075); sizes x 2 in x; world = local + (-0.3, -0.4, 0).
    check_leaf(leaves[0], (-0.375, -0.4, -0.075), (0.1, 0.2, 0.05), atol=1e-12)
    # flipped in X: centre x and the axes other than x are negated, then moved by (0.3, -0.4, 0).
    check_leaf(leaves[1], (0.375, -0.4, -0.075), (0.1, 0.2, 0.05), up=(0, -1, 0), front=(0, 0, -1),
               atol=1e-12)


def test_non_hierarchical_program_is_one_block():
    leaves = run("bbox = Cuboid(1.0, 0.5, 1.0, True)\ncube0 = Cuboid(0.2, 0.1, 0.2, True)\n"
                 "attach(cube0, bbox, 0.5, 1, 0.5, 0.5, 1, 0.5),\n")
    check_leaf(leaves[0], (0, 0.2, 0), (0.2, 0.1, 0.2), atol=1e-12)


def test_min_rotation_quirk_for_opposite_vectors():
    # Section 4.4: for exactly opposite axis vectors the helper axis is parallel to them, so the
    # half turn is about the vector itself and does not reverse it.
    rot = min_rotation(np.array([0.0, -1.0, 0.0]), np.array([0.0, 2.0, 0.0]))
    np.testing.assert_allclose(rot @ np.array([0.0, -1.0, 0.0]), [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rot, np.diag([-1.0, 1.0, -1.0]), atol=1e-12)


def test_nearest_lattice_pair_takes_the_smallest_indices_among_ties():
    sa = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    sb = np.array([[5.0, 0, 0], [1.0, 1, 0], [2.0, 1, 0]])  # (1,0,0)-(1,1,0) and (2,0,0)-(2,1,0) tie
    assert nearest_lattice_pair(sa, sb) == (1, 1)


def test_local_and_world_maps_are_inverse():
    cub = Cuboid("c", np.array([0.3, 0.5, 0.2]), False, 1, c=np.array([0.1, -0.2, 0.3]),
                 R=min_rotation(np.array([0.0, 1, 0]), np.array([1.0, 1, 0.5])))
    p = np.array([[0.0, 0.5, 1.0], [0.25, 0.75, 0.1]])
    np.testing.assert_allclose(cub.local(cub.world(p)), p, atol=1e-12)
    np.testing.assert_allclose(cub.world(np.full(3, 0.5)), cub.c, atol=1e-15)


# -- SEMANTICS.md worked examples 11.4 and 11.5 (synthetic programs) --------------------------------

def test_worked_example_11_4_hinge_and_stretch():
    leaves = run(block([
        "cube0 = Cuboid(0.1, 0.5, 0.1, False)",
        "cube1 = Cuboid(0.2, 0.2, 0.2, False)",
        "attach(cube0, bbox, 0.5, 0.0, 0.0, 0.3, 0.0, 0.3)",
        "attach(cube0, bbox, 0.5, 0.0, 1.0, 0.3, 0.0, 0.4)",
        "attach(cube0, bbox, 0.5, 1.0, 0.5, 0.6, 0.5, 0.35)",
        "attach(cube1, bbox, 0.0, 0.0, 0.0, 0.6, 0.0, 0.6)",
        "attach(cube1, bbox, 1.0, 0.0, 0.0, 0.85, 0.0, 0.6)",
        "attach(cube1, bbox, 0.0, 0.0, 1.0, 0.6, 0.0, 0.8)",
        "attach(cube1, bbox, 0.5, 1.0, 0.5, 0.7, 0.4, 0.7)",
    ]))
    check_leaf(leaves[0], (-0.050, -0.250, -0.150), (0.100, 0.583, 0.100), right=(0.857, -0.514, 0),
               up=(0.514, 0.857, 0))
    check_leaf(leaves[1], (0.225, -0.300, 0.200), (0.250, 0.400, 0.200))
    # the text: a tilt of atan(0.3 / 0.5) about -z, then the height grows by 0.0831
    t = np.arctan(0.3 / 0.5)
    np.testing.assert_allclose(leaves[0].box.axes[:, 1], (np.sin(t), np.cos(t), 0), atol=1e-4)
    np.testing.assert_allclose(leaves[0].box.sizes[1], 0.5 + 0.0831, atol=1e-4)


def test_worked_example_11_5_anchors_added_by_being_a_target():
    leaves = run(block([
        "cube0 = Cuboid(0.2, 0.2, 0.2, False)",
        "cube1 = Cuboid(0.3, 0.1, 0.3, True)",
        "cube2 = Cuboid(0.4, 0.1, 0.4, True)",
        "cube3 = Cuboid(0.1, 0.1, 0.1, True)",
        "attach(cube1, cube0, 0.5, 0.0, 0.5, 0.9, 1.0, 0.7)",
        "attach(cube0, bbox, 0.5, 0.0, 0.5, 0.3, 0.0, 0.3)",
        "attach(cube3, cube2, 0.5, 0.0, 0.5, 0.5, 1.0, 0.5)",
        "attach(cube2, bbox, 0.5, 0.0, 0.5, 0.8, 0.0, 0.8)",
        "attach(cube2, cube1, 0.0, 0.5, 0.5, 1.0, 0.5, 0.5)",
    ]))
    check_leaf(leaves[0], (-0.097, -0.182, -0.098), (0.200, 0.699, 0.200), right=(0.953, -0.300, -0.029),
               up=(0.295, 0.910, 0.292), front=(-0.061, -0.287, 0.956))
    check_leaf(leaves[1], (0.080, 0.150, 0.040), (0.300, 0.100, 0.300))
    check_leaf(leaves[2], (-0.002, 0.025, 0.000), (0.410, 0.150, 0.400))
    check_leaf(leaves[3], (0.000, 0.100, 0.000), (0.100, 0.100, 0.100))
    assert abs(leaves[2].box.center[0] - -0.0017) < 1e-4


# -- properties ----------------------------------------------------------------------------------

unit = st.floats(0.0, 1.0)
size = st.floats(0.05, 0.4)


def _same_corner_sets(a: np.ndarray, b: np.ndarray, atol: float) -> bool:
    d = np.linalg.norm(a[:, None] - b[None], axis=-1)
    return bool(d.min(axis=1).max() < atol and d.min(axis=0).max() < atol)


def _mirror(points: np.ndarray, axis: int) -> np.ndarray:
    out = points.copy()
    out[:, axis] *= -1
    return out


@st.composite
def placed_cuboid(draw):
    """Statements declaring and placing cube0: aligned with one attach, or non-aligned with a
    top/bottom pair whose second target is strictly lower (no half-turn quirk)."""
    dims = [draw(size) for _ in range(3)]
    aligned = draw(st.booleans())
    lines = [f"cube0 = Cuboid({dims[0]}, {dims[1]}, {dims[2]}, {aligned})"]
    p = [draw(unit) for _ in range(3)]
    g = [draw(unit) for _ in range(3)]
    if aligned:
        lines.append("attach(cube0, bbox, {}, {}, {}, {}, {}, {})".format(*p, *g))
    else:
        g2 = [draw(unit), draw(st.floats(0.0, 0.8)), draw(unit)]
        g1 = [g[0], draw(st.floats(g2[1] + 0.1, 1.0)), g[2]]
        lines.append("attach(cube0, bbox, 0.5, 1, 0.5, {}, {}, {})".format(*g1))
        lines.append("attach(cube0, bbox, 0.5, 0, 0.5, {}, {}, {})".format(*g2))
    return lines


bbox_dims = st.tuples(st.floats(0.5, 2.0), st.floats(0.5, 2.0), st.floats(0.5, 2.0))


@settings(max_examples=40, deadline=None)
@given(placed_cuboid(), st.integers(0, 2), bbox_dims)
def test_reflected_copy_mirrors_its_source(lines, axis, bbox):
    leaves = run(block([*lines, f"reflect(cube0, {'XYZ'[axis]})"], bbox=bbox))
    src, copy = leaves
    assert _same_corner_sets(_mirror(src.box.corners(), axis), copy.box.corners(), 1e-7)
    np.testing.assert_allclose(copy.box.sizes, src.box.sizes, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(placed_cuboid(), st.integers(0, 2), bbox_dims, bbox_dims)
def test_reflected_sub_assembly_mirrors_its_leaves(lines, axis, bbox, outer):
    # A sub-assembly with one (possibly tilted) leaf, placed in the root and reflected there.
    text = block([f"Program_1 = Cuboid({bbox[0]}, {bbox[1]}, {bbox[2]}, True)",
                  "attach(Program_1, bbox, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5)",
                  f"reflect(Program_1, {'XYZ'[axis]})"], bbox=tuple(2 * np.asarray(outer) + bbox)) \
        + block(lines, bbox=bbox, name="Program_1")
    src, copy = run(text)
    assert copy.instance == "Program_0/cube1"
    assert _same_corner_sets(_mirror(src.box.corners(), axis), copy.box.corners(), 1e-7)
    assert np.linalg.det(copy.box.axes) > 0  # the flip is a half turn: still a rotation


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2), st.integers(1, 5), st.floats(0.0, 0.5), st.data(), bbox_dims)
def test_translated_copies_are_evenly_spaced(axis, n, start, data, bbox):
    dist = data.draw(st.floats(0.05, 1.0 - start))
    g = [0.5, 0.5, 0.5]
    g[axis] = start
    leaves = run(block(["cube0 = Cuboid(0.1, 0.1, 0.1, True)",
                        "attach(cube0, bbox, 0.5, 0.5, 0.5, {}, {}, {})".format(*g),
                        f"translate(cube0, {'XYZ'[axis]}, {n}, {dist})"], bbox=bbox))
    centers = np.stack([lf.box.center for lf in leaves])
    assert len(leaves) == n + 1
    step = dist * bbox[axis] / n
    expected = np.zeros(3)
    expected[axis] = step
    np.testing.assert_allclose(np.diff(centers, axis=0), np.tile(expected, (n, 1)), atol=1e-9)


@st.composite
def tree_program(draw):
    """Cuboids each attached (once if aligned, top then bottom if not) to bbox or earlier cuboids,
    every cuboid placed before anything is attached to it."""
    lines, names = [], ["bbox"]
    for i in range(draw(st.integers(1, 4))):
        name = f"cube{i}"
        dims = [draw(size) for _ in range(3)]
        aligned = draw(st.booleans())
        lines.append(f"{name} = Cuboid({dims[0]}, {dims[1]}, {dims[2]}, {aligned})")
        if aligned:
            target = draw(st.sampled_from(names))
            pts = [draw(unit) for _ in range(6)]
            lines.append("attach({}, {}, {}, {}, {}, {}, {}, {})".format(name, target, *pts))
        else:
            y2 = draw(st.floats(0.0, 0.8))
            g2 = [draw(unit), y2, draw(unit)]
            g1 = [draw(unit), draw(st.floats(y2 + 0.1, 1.0)), draw(unit)]
            lines.append("attach({}, bbox, 0.5, 1, 0.5, {}, {}, {})".format(name, *g1))
            lines.append("attach({}, bbox, 0.5, 0, 0.5, {}, {}, {})".format(name, *g2))
        names.append(name)
    return lines


@settings(max_examples=40, deadline=None)
@given(tree_program())
@example(lines=["cube0 = Cuboid(0.25, 0.25, 0.25, False)", "attach(cube0, bbox, 0.5, 1, 0.5, 0.0, 1.0, 0.99999)",
                "attach(cube0, bbox, 0.5, 0, 0.5, 0.0, 0.0, 1.0)"])  # within FINE_TOL: S2 skips, a 1e-5 gap stays
def test_every_attach_point_coincides_after_execution(lines):
    local = execute_block(parse_program(block(lines), "t.txt").blocks[0])
    assert local.attaches
    # Exact but for the 1e-8 guard in S2's resize denominator (about 1e-9 here) and, as in the
    # reference executor, S2's skips: no resize or rotation when the point is already within
    # FINE_TOL of its target (e.g. a second bbox attach at z 1.0 after one at 0.99999 leaves 1e-5).
    for rec in local.attaches:
        a, b = local.cuboids[rec.a], local.cuboids[rec.b]
        gap = float(np.linalg.norm(a.world(np.array(rec.pa)) - b.world(np.array(rec.pb))))
        assert gap < FINE_TOL + 1e-7, (rec, gap)
