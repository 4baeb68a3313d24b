"""Seed statistics of a suite's table cells and the tie rule that ranks them.

A cell (one row, column and metric of a table) holds one value per finished seed. Its
:class:`CellStats` are the mean, the sample standard deviation (``n - 1`` in the divisor) and the
standard error ``std / sqrt(n)``. Within one column and metric the rows compete: the **best** is the
highest mean (lowest for SCD); another row **ties** with it when the two means differ by at most two
standard errors of their difference, ``|m_a - m_b| <= 2 sqrt(se_a^2 + se_b^2)``. Ranking needs two
or more seeds in every competing cell; otherwise nothing is marked.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

LOWER_IS_BETTER = frozenset({"SCD"})


@dataclass(frozen=True)
class CellStats:
    """Mean, sample standard deviation and standard error of ``values`` (``None`` where undefined)."""

    values: tuple[float, ...]

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean(self) -> float | None:
        return statistics.fmean(self.values) if self.values else None

    @property
    def std(self) -> float | None:
        return statistics.stdev(self.values) if self.n >= 2 else None

    @property
    def se(self) -> float | None:
        return None if self.std is None else self.std / math.sqrt(self.n)

    def to_dict(self) -> dict[str, object]:
        return {"mean": self.mean, "std": self.std, "n": self.n, "values": list(self.values)}


def cell_stats(values: Sequence[float | None]) -> CellStats:
    """The statistics of the finished seeds' values (``None``: a seed not finished or no number)."""
    return CellStats(tuple(float(v) for v in values if v is not None))


def rank(cells: Mapping[str, CellStats], metric: str) -> dict[str, str]:
    """``{row: "best" | "tie"}`` for the rows of one column and ``metric``; rows neither best nor tied
    are absent. Empty when a competing cell (one with values) has fewer than two."""
    scored = {r: c for r, c in cells.items() if c.n}
    if len(scored) < 2 or any(c.n < 2 for c in scored.values()):
        return {}
    sign = -1.0 if metric in LOWER_IS_BETTER else 1.0
    best = max(scored, key=lambda r: sign * scored[r].mean)  # the first of equal means
    b = scored[best]
    marks = {best: "best"}
    for r, c in scored.items():
        if r != best and abs(c.mean - b.mean) <= 2.0 * math.hypot(c.se, b.se):
            marks[r] = "tie"
    return marks
