"""Per-episode seeding of the random generators a policy may sample from.

A flow-matching decoder draws its initial noise from torch's (or numpy's) global generator, and
the `ChunkPolicy` protocol has no seed argument; seeding both from the episode seed for the
length of an episode makes an episode's result independent of which worker ran it and of what
ran before it, so a resumed evaluation gives the uninterrupted one's numbers. The previous
generator states are restored afterwards, so a caller's own random streams are left alone.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager

import numpy as np


@contextmanager
def seeded_generators(seed: int) -> Iterator[None]:
    """Seed numpy's and (when loaded) torch's global generators with `seed` inside the block."""
    saved = np.random.get_state()
    with ExitStack() as stack:
        torch = sys.modules.get("torch")  # a policy that uses torch has imported it already
        if torch is not None:
            stack.enter_context(torch.random.fork_rng())
            torch.manual_seed(seed)
        np.random.seed(seed % 2**32)
        try:
            yield
        finally:
            np.random.set_state(saved)
