"""Closed-loop evaluation, continual-learning metrics and the paper's analyses (Sec. 4.1, 4.4-4.5).

`sce-eval RUN_DIR` rolls every stage's checkpoint out on every task seen so far, which gives the
success matrix R[t, k] and FWT/NBT/AUC/Final SR (`metrics.json`); `--drift` and `--alpha` add the
feature-drift, shared-anchor and transition analyses; `sce-report RUN_DIR...` compares runs in
the paper's table format. Policies come from the trainer (`train.inference.load_policy`) through
the `ChunkPolicy` protocol; nothing here imports `annotate/`.
"""

from evaluate.errors import EvaluateError
from evaluate.metrics import ContinualMetrics, continual_metrics
from evaluate.policy import ChunkPolicy, PolicyFactory

__all__ = [
    "ChunkPolicy",
    "ContinualMetrics",
    "EvaluateError",
    "PolicyFactory",
    "continual_metrics",
]
