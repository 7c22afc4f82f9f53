"""Checkpoints: weights plus everything needed to rebuild and use them, written atomically.

A checkpoint holds only tensors, numbers, strings, lists and dicts, so it loads with
`torch.load(..., weights_only=True)`: opening a shared checkpoint never runs its code.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from contract import atomic
from train.errors import TrainError

FORMAT = "sce-train-checkpoint"
VERSION = 1


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Write `payload` (tensors and plain data) atomically, tagged with this format's name and
    version so that `load_checkpoint` can tell it from any other file."""
    with atomic.atomic_path(path) as tmp, open(tmp, "wb") as handle:
        torch.save({"format": FORMAT, "version": VERSION, **payload}, handle)


def load_checkpoint(path: Path, device: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint with `weights_only=True` onto `device`; a missing, damaged or foreign
    file is a `TrainError`."""
    try:
        data = torch.load(path, map_location=device, weights_only=True)
    except FileNotFoundError as exc:
        raise TrainError(f"{path}: checkpoint not found") from exc
    except Exception as exc:  # torch raises many types for a damaged file
        raise TrainError(f"{path}: unreadable checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise TrainError(f"{path}: not an sce-train checkpoint")
    return data
