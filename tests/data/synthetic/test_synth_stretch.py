"""Stretched builds: the factors (bounds and the kept horizontal order, by hand), stretched shapes
as scaled copies of the unstretched ones, the option's checks and a stretched build's records."""

from __future__ import annotations

import numpy as np
import pytest

from spaformer.data.store import open_dataset
from spaformer.data.synthetic import primitives as pr
from spaformer.data.synthetic.builder import build_synthetic_dataset, generate_parts
from spaformer.data.synthetic.parts import Part
from spaformer.data.synthetic.presets import SynthConfig, configure
from spaformer.data.synthetic.stretch import shape_extents, stretch_factors, stretch_parts, stretched


class FixedDraws:
    """A stand-in for a numpy Generator whose ``uniform`` returns given draws, one per call."""

    def __init__(self, *draws: list[float]):
        self.draws = [np.asarray(d, dtype=np.float64) for d in draws]

    def uniform(self, low: float, high: float, size: int) -> np.ndarray:
        assert (low, high) == (-0.5, 0.5)
        out = self.draws.pop(0)
        assert len(out) == size
        return out


def test_factors_are_within_the_amount_and_keep_the_longer_side_along_x():
    rng = np.random.default_rng(0)
    ratios = []
    for _ in range(400):
        f = stretch_factors(rng, np.array([1.2, 0.7, 0.8]), 0.5)
        assert np.all(f >= np.exp(-0.5) - 1e-12) and np.all(f <= np.exp(0.5) + 1e-12)
        assert 0.8 * f[2] <= 1.2 * f[0]
        ratios.append(0.8 * f[2] / (1.2 * f[0]))
    assert np.mean(np.isclose(ratios, 1.0, atol=0.01)) < 0.05  # no pile-up at square in plan


def test_a_draw_that_would_swap_the_horizontal_sides_is_drawn_again():
    # x 1.0, z 0.8: log factors -0.5 (x) and 0.5 (z) would make z 0.8 e^0.5 = 1.32 > x e^-0.5 = 0.61;
    # the x and z factors are drawn again (0.1, 0.0: z 0.8 < x 1.1), y keeps its first draw.
    f = stretch_factors(FixedDraws([-0.5, 0.2, 0.5], [0.1, 0.0]), np.array([1.0, 0.5, 0.8]), 0.5)
    np.testing.assert_allclose(f, np.exp([0.1, 0.2, 0.0]))
    # Deeper than wide (z 1.0, x 0.8): x may not outgrow z.
    f = stretch_factors(FixedDraws([0.5, 0.0, -0.5], [0.0, 0.0]), np.array([0.8, 0.5, 1.0]), 0.5)
    np.testing.assert_allclose(f, [1.0, 1.0, 1.0])
    # Within the order: the first draw stands.
    f = stretch_factors(FixedDraws([0.1, -0.3, 0.0]), np.array([1.0, 0.5, 0.5]), 0.5)
    np.testing.assert_allclose(f, np.exp([0.1, -0.3, 0.0]))
    # Every draw swaps: x and z end with one factor (the last x draw), so the order stays.
    swaps = [[-0.5, 0.0, 0.5]] + [[-0.5, 0.5]] * 16
    f = stretch_factors(FixedDraws(*swaps), np.array([1.0, 0.5, 0.8]), 0.5)
    np.testing.assert_allclose(f, np.exp([-0.5, 0.0, -0.5]))
    with pytest.raises(ValueError, match="stretch amount must be >= 0"):
        stretch_factors(np.random.default_rng(0), np.ones(3), -0.1)


def test_stretched_scales_every_mesh_about_the_origin():
    parts = [Part("a", pr.box((1.0, 1.0, 1.0), (1.0, 0.5, 0.0)), "a"), Part("b", pr.box((2.0, 0.1, 0.5)), "b")]
    out = stretched(parts, np.array([2.0, 1.0, 0.5]))
    np.testing.assert_allclose(out[0].mesh.bounds, [[1.0, 0.0, -0.25], [3.0, 1.0, 0.25]])
    # Union: x from b's -2 to a's 3, y from b's -0.05 to a's 1, z from a's and b's -0.25 to 0.25.
    np.testing.assert_allclose(shape_extents(out), [5.0, 1.05, 0.5])
    assert [p.key for p in out] == ["a", "b"] and [p.label for p in out] == ["a", "b"]


def test_a_stretched_shape_is_a_scaled_copy_of_the_unstretched_one():
    for category in ("Table", "StorageFurniture", "Chair", "Mug"):
        plain = generate_parts(category, 5, seed=1, flatpack_share=0.75)
        again = generate_parts(category, 5, seed=1, flatpack_share=0.75, stretch=0.5)
        assert [p.key for p in plain] == [p.key for p in again]
        v0 = np.concatenate([p.mesh.vertices for p in plain])
        v1 = np.concatenate([p.mesh.vertices for p in again])
        big = np.abs(v0) > 1e-3
        ratios = [v1[big[:, k], k] / v0[big[:, k], k] for k in range(3)]
        assert all(np.ptp(r) < 1e-9 for r in ratios), category  # one factor per axis
        f = np.array([r[0] for r in ratios])
        assert np.all(np.abs(np.log(f)) <= 0.5 + 1e-9) and not np.allclose(f, 1), (category, f)
        e0, e1 = shape_extents(plain), shape_extents(again)
        if e0[2] <= e0[0]:
            assert e1[2] <= e1[0] * (1 + 1e-9), category
        else:
            assert e1[0] <= e1[2] * (1 + 1e-9), category


def test_stretch_parts_gives_up_on_ambiguous_copies():
    # Two copies of a 1 x 0.1 x 0.6 plate; every draw of this degenerate generator stretches z to
    # exactly x's extent (allowed: no swap), which makes the copies' frame ambiguous (a square
    # plate), so after STRETCH_ATTEMPTS draws the parts come back unstretched.
    plate = pr.box((1.0, 0.1, 0.6))
    parts = [Part("p", plate.moved((0, 0, 0)), "p"), Part("p", plate.moved((0, 1, 0)), "p")]

    class Square:
        def uniform(self, low: float, high: float, size: int) -> np.ndarray:
            square = [np.log(1.0), 0.0, np.log(1 / 0.6)]  # z 0.6 -> 1.0 = x: a square plate
            return np.array(square if size == 3 else [square[0], square[2]])

    assert stretch_parts(parts, Square(), 1.0) is parts
    assert stretch_parts(parts, np.random.default_rng(0), 0.0) is parts


def test_the_stretch_option_is_checked_and_recorded_only_when_set():
    assert configure("flatpack", stretch=0.5).stretch == 0.5
    assert "stretch" not in configure("flatpack").to_json()
    assert configure("flatpack", stretch=0.5).to_json()["stretch"] == 0.5
    for bad in (-0.1, 1.5):
        with pytest.raises(ValueError, match="stretch must be in"):
            SynthConfig("x", 10, 8, stretch=bad)


def test_a_stretched_build_has_the_unstretched_splits_and_valid_records(tmp_path):
    cfg = configure("tiny", categories="Table,StorageFurniture", shapes=6, flatpack_share=1.0)
    plain = open_dataset(build_synthetic_dataset(cfg, tmp_path / "plain", workers=1, progress=False))
    cfg = configure("tiny", categories="Table,StorageFurniture", shapes=6, flatpack_share=1.0, stretch=0.5)
    ds = open_dataset(build_synthetic_dataset(cfg, tmp_path / "stretch", workers=1, progress=False))
    assert ds.shape_ids == plain.shape_ids
    for name in ("train", "val", "test"):
        np.testing.assert_array_equal(ds.split(name), plain.split(name))
    assert ds.meta["source"]["config"]["stretch"] == 0.5
    changed = 0
    for i in range(len(ds)):
        a, b = ds[i].validate(), plain[i]
        assert a.num_parts == b.num_parts
        ea = np.ptp(a.assembled_points().reshape(-1, 3), axis=0)
        eb = np.ptp(b.assembled_points().reshape(-1, 3), axis=0)
        changed += not np.allclose(ea / ea.max(), eb / eb.max(), atol=1e-3)
    assert changed == len(ds)  # every shape got other proportions
