"""Repeated measurements on a shared machine: interleaved repeats, reported as a spread.

A ratio from one pair of timings moves with whatever else the machine runs at that moment.
Each benchmark therefore alternates the loops it compares within every repeat, computes the
ratio per repeat, and reports the median with the minimum and maximum over the repeats.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Spread:
    """Median, minimum and maximum of repeated values (n: how many)."""

    median: float
    min: float
    max: float
    n: int

    @classmethod
    def of(cls, values: Sequence[float]) -> Spread:
        if not values:
            raise ValueError("a spread of no values")
        return cls(statistics.median(values), min(values), max(values), len(values))

    def to_json(self, digits: int = 3) -> dict[str, float | int]:
        return {
            "median": round(self.median, digits),
            "min": round(self.min, digits),
            "max": round(self.max, digits),
            "n": self.n,
        }

    def text(self, digits: int = 3) -> str:
        """'0.950 (0.910-0.980, n=5)'."""
        return (
            f"{self.median:.{digits}f} ({self.min:.{digits}f}-{self.max:.{digits}f}, n={self.n})"
        )


def ratios(numerators: Sequence[float], denominators: Sequence[float]) -> Spread:
    """The spread of per-repeat ratios numerators[i] / denominators[i]."""
    if len(numerators) != len(denominators):
        raise ValueError("ratios of repeats of different counts")
    return Spread.of([a / b for a, b in zip(numerators, denominators, strict=True)])


QUICK_HELP = "tiny sizes, one repeat, nothing saved: the test suite's check that the script runs"
