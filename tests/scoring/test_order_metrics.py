"""Kendall tau and exact match of assembly orders, ties within geometry groups (hand-derived)."""

from __future__ import annotations

import pytest

from spaformer.scoring.order_metrics import OrderRecord, exact_match, kendall_tau, summarize_orders


def test_kendall_tau_of_identical_reversed_and_one_swap():
    assert kendall_tau([0, 1, 2], [0, 1, 2], [0, 1, 2]) == 1.0
    assert kendall_tau([2, 1, 0], [0, 1, 2], [0, 1, 2]) == -1.0
    # steps pred: part1 first; pairs (0,1) discordant, (0,2) and (1,2) concordant -> (2 - 1) / 3
    assert kendall_tau([1, 0, 2], [0, 1, 2], [0, 1, 2]) == pytest.approx(1 / 3)


def test_pairs_within_a_group_are_not_scored():
    # parts 0 and 1 identical: their swap is free, the other two pairs agree
    assert kendall_tau([1, 0, 2], [0, 1, 2], [0, 0, 1]) == 1.0
    # 4 parts, legs 1,2,3 one group: target 0,1,2,3; pred 1,2,0,3 -> scored pairs (0,1) D, (0,2) D,
    # (0,3) C -> (1 - 2) / 3
    assert kendall_tau([1, 2, 0, 3], [0, 1, 2, 3], [0, 1, 1, 1]) == pytest.approx(-1 / 3)
    assert kendall_tau([1, 0], [0, 1], [0, 0]) is None  # nothing to score


def test_identical_parts_play_each_others_roles():
    # parts 0 and 2 identical: pred 2,1,0 has the group sequence a,b,a of the target 0,1,2, so the
    # part at pred step 0 plays target step 0 and every scored pair agrees (by part index: -1)
    assert kendall_tau([2, 1, 0], [0, 1, 2], [0, 1, 0]) == 1.0
    assert exact_match([2, 1, 0], [0, 1, 2], [0, 1, 0])
    # pred 1,0,2: b,a,a vs a,b,a: part 1 before the first a (D), before the second a (C) -> 0
    assert kendall_tau([1, 0, 2], [0, 1, 2], [0, 1, 0]) == 0.0
    with pytest.raises(ValueError, match="length"):
        kendall_tau([0, 1], [0, 1, 2], [0, 0, 0])


def test_exact_match_compares_group_sequences():
    assert exact_match([1, 0, 2], [0, 1, 2], [0, 0, 1])
    assert not exact_match([1, 0, 2], [0, 1, 2], [0, 1, 2])
    assert not exact_match([2, 0, 1], [0, 1, 2], [0, 0, 1])


def test_summary_averages_per_category_over_scored_shapes():
    recs = [OrderRecord.of([0, 1, 2], [0, 1, 2], [0, 1, 2], "Chair"),      # tau 1, exact
            OrderRecord.of([2, 1, 0], [0, 1, 2], [0, 1, 2], "Chair"),      # tau -1
            OrderRecord.of([1, 0], [0, 1], [0, 0], "Table")]              # all tied: exact, no tau
    s = summarize_orders(recs)
    assert s["per_category"]["Chair"] == {"shapes": 2, "kendall_tau": 0.0, "exact_match": 50.0}
    assert s["per_category"]["Table"] == {"shapes": 1, "kendall_tau": None, "exact_match": 100.0}
    assert s["overall"]["kendall_tau"] == 0.0 and s["overall"]["exact_match"] == pytest.approx(200 / 3)
