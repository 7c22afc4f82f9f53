"""Dense, append-only indices for skills and tasks in the order a run first trains on them.

Expert k of a policy belongs to key k of its registry forever; a later stage only appends.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from train.errors import TrainError


@dataclass
class Registry:
    """Keys (skills or tasks) numbered in the order first seen; a number never changes, so an
    expert grown for a key keeps its index across stages."""

    keys: list[str] = field(default_factory=list)
    _positions: dict[str, int] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._positions = {k: i for i, k in enumerate(self.keys)}

    def __len__(self) -> int:
        return len(self.keys)

    def add(self, keys: list[str]) -> int:
        """Append the keys not yet known (in the given order); returns how many were new."""
        before = len(self.keys)
        for key in keys:
            if key not in self._positions:
                self._positions[key] = len(self.keys)
                self.keys.append(key)
        return len(self.keys) - before

    def index(self, key: str) -> int:
        """The number of a registered key (a `TrainError` for an unknown one)."""
        try:
            return self._positions[key]
        except KeyError as exc:
            raise TrainError(f"{key!r} was never registered (data from a later stage?)") from exc

    def get(self, key: str) -> int | None:
        """The number of a key, or None when it was never registered."""
        return self._positions.get(key)
