"""torch threads are set for the policy and the caller's count is restored."""

from __future__ import annotations

import torch

from evaluate.threads import torch_threads


def test_thread_count_is_scoped() -> None:
    before = torch.get_num_threads()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
    with torch_threads(None):
        assert torch.get_num_threads() == before
