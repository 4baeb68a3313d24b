"""How close a predicted assembly order is to a target order, with ties within geometry groups.

Orders are permutations (``order[k]`` = the part assembled at step k). Parts of one geometry group
(same sorted box extents within the group tolerance, no labels: what a model can see,
:func:`spaformer.data.inputs.input_groups`) cannot be told apart, so the order among them is not
scored:

- **Kendall tau** with identical parts matched: the k-th member of a group in the predicted order
  plays the k-th member of that group in the target; then over the pairs of parts of *different*
  groups, ``(C - D) / (C + D)`` with C the pairs both orders put the same way round and D the
  others; None when every pair is in one group.
- **exact match**: both orders give the same sequence of groups (equal up to swaps of identical
  parts).

:func:`summarize_orders` averages per category (macro over shapes) and overall.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def _steps(order: np.ndarray) -> np.ndarray:
    steps = np.empty(len(order), dtype=np.int64)
    steps[np.asarray(order, dtype=np.int64)] = np.arange(len(order))
    return steps


def kendall_tau(pred: Sequence[int], target: Sequence[int], groups: Sequence[int]) -> float | None:
    """Kendall tau of two orders of the same P parts, identical parts matched (see module).

    The k-th member of a group in ``pred`` plays the k-th member of that group in ``target`` (the
    matching with the fewest discordant pairs); then over the pairs of parts of different groups,
    ``(C - D) / (C + D)``. None when no such pair exists.
    """
    pred, target, groups = np.asarray(pred), np.asarray(target), np.asarray(groups)
    if not (len(pred) == len(target) == len(groups)):
        raise ValueError(f"orders and groups differ in length: {len(pred)}, {len(target)}, {len(groups)}")
    sp, st = _steps(pred), _steps(target)
    played = np.empty_like(st)  # the target step of the part each part plays
    for g in np.unique(groups):
        members = np.flatnonzero(groups == g)
        played[members[np.argsort(sp[members], kind="stable")]] = np.sort(st[members])
    i, j = np.triu_indices(len(pred), k=1)
    scored = groups[i] != groups[j]
    if not scored.any():
        return None
    agree = np.sign(sp[i] - sp[j]) == np.sign(played[i] - played[j])
    c = int((agree & scored).sum())
    d = int(scored.sum()) - c
    return (c - d) / (c + d)


def exact_match(pred: Sequence[int], target: Sequence[int], groups: Sequence[int]) -> bool:
    """Whether both orders give the same sequence of groups."""
    groups = np.asarray(groups)
    return bool(np.array_equal(groups[np.asarray(pred)], groups[np.asarray(target)]))


@dataclass(frozen=True)
class OrderRecord:
    """The order scores of one shape: its category, part count, Kendall tau (None: all tied) and
    exact match."""

    category: str
    num_parts: int
    kendall_tau: float | None
    exact_match: bool

    @classmethod
    def of(cls, pred: Sequence[int], target: Sequence[int], groups: Sequence[int], category: str) -> OrderRecord:
        """Score ``pred`` against ``target`` for parts of geometry groups ``groups`` (P,) (the model's
        ``input_geo_ids``, :func:`spaformer.data.inputs.input_groups`)."""
        return cls(category, len(groups), kendall_tau(pred, target, groups), exact_match(pred, target, groups))


def _summary(records: Sequence[OrderRecord]) -> dict[str, float | int | None]:
    taus = [r.kendall_tau for r in records if r.kendall_tau is not None]
    return {
        "shapes": len(records),
        "kendall_tau": float(np.mean(taus)) if taus else None,
        "exact_match": 100.0 * float(np.mean([r.exact_match for r in records])) if records else None,
    }


def summarize_orders(records: Sequence[OrderRecord]) -> dict[str, dict]:
    """``{"overall": {...}, "per_category": {category: {...}}}`` with shapes, mean Kendall tau (over
    shapes with a scored pair) and exact-match rate in %."""
    cats = sorted({r.category for r in records})
    return {"overall": _summary(records),
            "per_category": {c: _summary([r for r in records if r.category == c]) for c in cats}}
