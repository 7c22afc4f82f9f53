"""Language encoders: a learned token embedding (default) or a frozen local sentence model.

Both map instruction strings to (B, hidden). The learned encoder hashes words into a fixed
number of buckets, so the vocabulary never has to grow when a later stage brings new words.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import torch
from torch import nn

from train.errors import TrainError

BUCKETS = 1024
MAX_WORDS = 16


def word_bucket(word: str) -> int:
    """The embedding bucket of a word (a stable hash modulo the bucket count)."""
    # A stable hash (Python's hash() is salted per process, which would break resume and DDP).
    return (
        int.from_bytes(hashlib.blake2b(word.encode(), digest_size=4).digest(), "little") % BUCKETS
    )


def tokenize(instruction: str) -> list[int]:
    """An instruction's word buckets (lower-cased, punctuation split off, at most MAX_WORDS;
    [0] for an empty one)."""
    words = instruction.lower().replace(",", " ").replace(".", " ").split()
    return [word_bucket(w) for w in words[:MAX_WORDS]] or [0]


class LearnedLanguage(nn.Module):
    """Mean of learned word-bucket embeddings, projected to the model width."""

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.embed = nn.EmbeddingBag(BUCKETS, hidden, mode="mean")
        self.project = nn.Linear(hidden, hidden)
        self._tokens: dict[str, list[int]] = {}

    def forward(self, instructions: list[str]) -> torch.Tensor:
        """Instructions -> (len(instructions), hidden): each one's mean
        word-bucket embedding, projected."""
        flat: list[int] = []
        offsets: list[int] = []
        for text in instructions:
            tokens = self._tokens.setdefault(text, tokenize(text))
            offsets.append(len(flat))
            flat.extend(tokens)
        device = self.embed.weight.device
        bag = self.embed(torch.tensor(flat, device=device), torch.tensor(offsets, device=device))
        return self.project(bag)


class FrozenSentenceLanguage(nn.Module):
    """A sentence-embedding model from a local folder (never trained), mean-pooled, projected.

    Embeddings are computed once per distinct instruction and cached: an instruction stream has
    a handful of strings, so the model costs nothing per training step.
    """

    def __init__(self, path: Path, hidden: int) -> None:
        super().__init__()
        try:
            from transformers import AutoModel, AutoTokenizer
        except ImportError as exc:  # pragma: no cover - depends on the optional extra
            raise TrainError("model.language=frozen needs the [transformers] extra") from exc
        if not path.is_dir():
            raise TrainError(f"{path}: language model folder not found")
        self.tokenizer = AutoTokenizer.from_pretrained(path, local_files_only=True)
        encoder = AutoModel.from_pretrained(path, local_files_only=True).eval()
        for param in encoder.parameters():
            param.requires_grad_(False)
        # Kept outside the module tree: its weights are not part of our checkpoints.
        self._encoder = [encoder]
        width = int(encoder.config.hidden_size)
        self.project = nn.Linear(width, hidden)
        self._cache: dict[str, torch.Tensor] = {}

    @torch.no_grad()
    def _embed(self, text: str) -> torch.Tensor:
        if text not in self._cache:
            batch = self.tokenizer([text], return_tensors="pt", truncation=True)
            out = self._encoder[0](**batch).last_hidden_state
            mask = batch["attention_mask"].unsqueeze(-1).to(out.dtype)
            self._cache[text] = ((out * mask).sum(1) / mask.sum(1))[0]
        return self._cache[text]

    def forward(self, instructions: list[str]) -> torch.Tensor:
        """Instructions -> (len(instructions), hidden): the cached
        sentence embeddings, projected (only the projection trains)."""
        device = self.project.weight.device
        stacked = torch.stack([self._embed(t) for t in instructions]).to(device)
        return self.project(stacked)
