"""Put multi-rate streams on one clock: as-of sampling onto a reference stream.

For every reference time t each stream contributes its latest sample at or before t, if that
sample is at most `staleness` seconds old; a reference frame where some required stream is stale
(or has not started yet) is dropped and counted. Duplicate stamps keep the last message and
out-of-order stamps are sorted, both with a warning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from annotate.demo import SyncReport


@dataclass(frozen=True)
class Stream:
    """One stream's stamps (float64 (N,) seconds, any origin) and what they index."""

    name: str
    times: np.ndarray
    required: bool = True


@dataclass(frozen=True)
class Alignment:
    """keep: bool (R,) reference frames kept; indices: stream -> int (K,) sample per kept frame."""

    keep: np.ndarray
    indices: dict[str, np.ndarray]
    report: SyncReport


def clean_stamps(name: str, times: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Order of samples to use (int indices) after sorting and de-duplicating, and warnings.

    Duplicates keep the last message with that stamp (a republished message supersedes).
    """
    warnings: list[str] = []
    times = np.asarray(times, dtype=np.float64)
    order = np.arange(times.shape[0])
    steps = np.diff(times)
    if not (steps <= 0).any():  # strictly increasing (the usual stream): nothing to fix
        return order, warnings
    if np.any(steps < 0):
        warnings.append(f"{name}: {int(np.sum(steps < 0))} out-of-order stamps, sorted")
        order = np.argsort(times, kind="stable")
    sorted_times = times[order]
    if sorted_times.shape[0] > 1:
        duplicate = np.append(sorted_times[1:] == sorted_times[:-1], False)
        if duplicate.any():
            warnings.append(f"{name}: {int(duplicate.sum())} duplicate stamps, kept the last")
            order = order[~duplicate]
    return order, warnings


def as_of(times: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Index of the latest sample with time <= each of `at` (-1 where none); times sorted."""
    return np.searchsorted(times, at, side="right") - 1


def align(
    reference: Stream,
    streams: list[Stream],
    staleness: dict[str, float],
    default_staleness: float,
) -> Alignment:
    """Align `streams` onto `reference` (see module docstring); staleness in seconds."""
    warnings: list[str] = []
    ref_order, ref_warnings = clean_stamps(reference.name, reference.times)
    warnings += ref_warnings
    ref_times = np.asarray(reference.times, dtype=np.float64)[ref_order]
    keep = np.ones(ref_times.shape[0], dtype=bool)
    dropped: dict[str, int] = {}
    picked: dict[str, np.ndarray] = {}
    for stream in streams:
        order, stream_warnings = clean_stamps(stream.name, stream.times)
        warnings += stream_warnings
        times = np.asarray(stream.times, dtype=np.float64)[order]
        position = as_of(times, ref_times)
        window = staleness.get(stream.name, default_staleness)
        age = ref_times - times[np.clip(position, 0, None)]
        fresh = (position >= 0) & (age <= window)
        if stream.required:
            newly = keep & ~fresh
            if newly.any():
                dropped[stream.name] = int(newly.sum())
            keep &= fresh
        picked[stream.name] = order[np.clip(position, 0, None)]
    indices = {name: index[keep] for name, index in picked.items()}
    indices[reference.name] = ref_order[keep]
    report = SyncReport(
        reference=reference.name,
        kept=int(keep.sum()),
        dropped=dropped,
        warnings=tuple(warnings),
    )
    full_keep = np.zeros(np.asarray(reference.times).shape[0], dtype=bool)
    full_keep[ref_order[keep]] = True
    return Alignment(keep=full_keep, indices=indices, report=report)


def rate_reference(name: str, start: float, end: float, rate_hz: float) -> Stream:
    """A synthetic reference clock at `rate_hz` over [start, end] (for `--sync-rate`)."""
    count = int(np.floor((end - start) * rate_hz + 1e-9)) + 1
    return Stream(name, start + np.arange(count, dtype=np.float64) / rate_hz)
