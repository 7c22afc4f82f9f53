"""Sentence embeddings for matching candidate skill names by meaning (`--embedder-path`).

`SentenceEmbedder` runs a local BERT/MiniLM-style sentence-embedding model folder (saved with
`save_pretrained`: a tokenizer and an `AutoModel`) on the CPU, never the network
(`local_files_only=True`): mean pooling of the last hidden states over the attention mask,
L2-normalised. torch and transformers are imported only when a model is loaded, so `annotate`
works without them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from annotate.errors import AnnotateError
from skillbase import Embedder


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


class SentenceEmbedder:
    """An `Embedder` on a local sentence-embedding model folder (CPU, mean pooling, unit rows)."""

    def __init__(self, path: Path, *, batch_size: int = 64) -> None:
        self.path = Path(path)
        self.batch_size = batch_size
        if not self.path.is_dir():
            raise AnnotateError(f"{self.path}: no such sentence-embedding model folder")
        try:
            import torch
            import transformers
        except ImportError as err:
            raise AnnotateError(
                f"{self.path}: the sentence embedder needs torch and transformers "
                f"(pip install -e '.[transformers]'): {_one_line(err)}"
            ) from err
        try:
            self._tokenizer: Any = transformers.AutoTokenizer.from_pretrained(
                self.path, local_files_only=True
            )
            self._model: Any = transformers.AutoModel.from_pretrained(
                self.path, local_files_only=True
            )
        except Exception as err:  # any loading failure is a problem of the user's folder
            raise AnnotateError(
                f"{self.path}: cannot load the sentence-embedding model: {_one_line(err)}"
            ) from err
        self._model.to("cpu")
        self._model.eval()
        self._torch = torch

    def embed(self, texts: list[str]) -> np.ndarray:
        """One L2-normalised float32 row per text, (N, hidden size)."""
        torch = self._torch
        rows: list[np.ndarray] = []
        with torch.no_grad():
            for start in range(0, len(texts), self.batch_size):
                batch = texts[start : start + self.batch_size]
                encoded = self._tokenizer(
                    batch, padding=True, truncation=True, return_tensors="pt"
                )
                hidden = self._model(**encoded).last_hidden_state
                mask = encoded["attention_mask"].unsqueeze(-1).to(hidden.dtype)
                pooled = (hidden * mask).sum(dim=1) / mask.sum(dim=1).clamp(min=1e-9)
                pooled = torch.nn.functional.normalize(pooled, p=2, dim=1)
                rows.append(pooled.to(torch.float32).cpu().numpy())
        if not rows:
            size = int(getattr(self._model.config, "hidden_size", 0))
            return np.zeros((0, size), dtype=np.float32)
        return np.concatenate(rows, axis=0)


def load_embedder(path: Path | None) -> Embedder | None:
    """The sentence embedder of the model folder at `path`; None without a path (names only).

    A missing or unloadable folder is a one-line AnnotateError naming it.
    """
    if path is None:
        return None
    return SentenceEmbedder(Path(path))


__all__ = ["SentenceEmbedder", "load_embedder"]
