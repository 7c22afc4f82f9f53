"""Evaluation seeds: fixed per (task id, episode), the same for every method, stage and run.

The recorder and the expert measurement use `episode_seed(base, task_index, attempt) =
base * 1_000_003 + task_index * 10_007 + attempt`, below 3e9 for every base seed < 2999. The
evaluation seeds live in [3e9, 2**32) (numpy's legacy seeding, which robosuite's placement
samplers use, takes 32-bit seeds) and are keyed on a hash of the task id rather than its position
in a stream, so reordering or extending a stream never changes a task's initial states.
"""

from __future__ import annotations

import hashlib

from evaluate.errors import EvaluateError

EVAL_SEED_OFFSET = 3_000_000_000
EPISODES_PER_TASK = 10_000  # seed slots per task: more episodes than this would collide
TASK_SLOTS = 100_000  # 3e9 + 1e5 * 1e4 = 4e9 < 2**32


def task_slot(task: str) -> int:
    """A stable slot of `task` in [0, TASK_SLOTS) from its id (sha256, not Python's hash)."""
    digest = hashlib.sha256(task.encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "big") % TASK_SLOTS


def eval_seed(task: str, episode: int) -> int:
    """The initial-state seed of evaluation episode `episode` of `task`."""
    if not 0 <= episode < EPISODES_PER_TASK:
        raise EvaluateError(f"episode index must be within 0..{EPISODES_PER_TASK - 1}: {episode}")
    return EVAL_SEED_OFFSET + task_slot(task) * EPISODES_PER_TASK + episode
