"""On-disk cache of model answers, so an identical second run sends no request.

The key is the sha256 of everything that affects an answer (the grounder, model, prompt version,
the prompt text with the instruction, the segment summary and the skill base as shown, the key
frames' bytes, the generation settings); it never holds a credential. One small JSON file per
answer under <dir>/<key[:2]>/<key>.json, written to a temporary name, fsynced and renamed, so
concurrent workers and a killed run never leave a half-written entry. Only valid answers are
stored: a fallback is retried on the next run.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from annotate.grounding.errors import GroundingError
from annotate.grounding.prompt import Answer

FORMAT = "sce-grounding-cache"


def frame_digest(frame: np.ndarray) -> str:
    """sha256 of an image's shape, dtype and bytes."""
    digest = hashlib.sha256(f"{frame.shape}|{frame.dtype}|".encode())
    digest.update(np.ascontiguousarray(frame).tobytes())
    return digest.hexdigest()


def cache_key(parts: Mapping[str, object], frames: Sequence[np.ndarray] = ()) -> str:
    """sha256 of `parts` (JSON-able, compared in canonical form) and the frames' digests."""
    payload = {"parts": parts, "frames": [frame_digest(f) for f in frames]}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode()).hexdigest()


class ResponseCache:
    """Answers by key, in a directory created on the first write."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    def _path(self, key: str) -> Path:
        if len(key) != 64 or any(c not in "0123456789abcdef" for c in key):
            raise GroundingError(f"not a cache key: {key!r}")
        return self.root / key[:2] / f"{key}.json"

    def get(self, key: str) -> Answer | None:
        """The stored answer, None when there is none or the file is unreadable (a miss)."""
        try:
            data = json.loads(self._path(key).read_text(encoding="utf-8"))
            answer = data["answer"]
            existing = answer["existing_id"]
            if data.get("format") != FORMAT or data.get("key") != key:
                return None
            return Answer(str(answer["name"]), str(answer["description"]),
                          None if existing is None else int(existing))
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def put(self, key: str, answer: Answer, meta: Mapping[str, object] | None = None) -> None:
        """Store `answer` atomically; `meta` (grounder, model, ...) is kept for people reading."""
        path = self._path(key)
        record = {
            "format": FORMAT,
            "key": key,
            "answer": {"name": answer.name, "description": answer.description,
                       "existing_id": answer.existing_id},
            "meta": dict(meta or {}),
        }
        text = json.dumps(record, indent=1, sort_keys=True, ensure_ascii=False) + "\n"
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{key[:8]}-", suffix=".tmp", dir=path.parent)
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as handle:
                    handle.write(text)
                    handle.flush()
                    os.fsync(handle.fileno())
                os.replace(tmp, path)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
        except OSError as err:
            raise GroundingError(f"cannot write the grounding cache {self.root}: {err}") from err
