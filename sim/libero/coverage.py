"""Expert coverage of a LIBERO suite: success over N fixed initial states and mean length per
task, or why a task has no expert.

    sce-sim libero-coverage --suite libero-goal --states 50 [--out table.md]

A task's expert is the registered one (`sim.libero.experts.make_libero_expert`) where there is
one, else the goal-driven expert where its plan covers every goal atom; otherwise the row
carries the plan's reasons and no episode runs. Episodes are state only, one environment per
task, fixed states 0..N-1, success as `LiberoEnv.success` (libero's check after the release).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from sim.libero.expert_eval import evaluate_libero_expert
from sim.libero.experts import EXPERT_TASKS, GOAL_DRIVEN, make_libero_expert
from sim.libero.experts.goal import make_goal_expert, task_plan
from sim.libero.suites import LiberoTaskSpec, suite_tasks


@dataclass(frozen=True)
class CoverageRow:
    """One task: which expert ran ("goal", "hand-written", "" for none) and what it gave."""

    index: int
    task: str
    instruction: str
    expert: str
    successes: int
    episodes: int
    mean_length: float
    seconds: float
    reason: str = ""


def task_coverage(spec: LiberoTaskSpec, states: int) -> CoverageRow:
    """Measure one task's expert over fixed states 0..states-1 (or say why there is none)."""
    if spec.id in EXPERT_TASKS:
        kind = "goal" if spec.id in GOAL_DRIVEN else "hand-written"
        make = lambda task: make_libero_expert(task.id)  # noqa: E731
    else:
        plan = task_plan(spec)
        if not plan.supported:
            reason = "; ".join(plan.unsupported)
            return CoverageRow(spec.index, spec.id, spec.instruction, "", 0, 0, 0.0, 0.0, reason)
        kind, make = "goal", make_goal_expert
    result = evaluate_libero_expert(spec, range(states), make)
    return CoverageRow(
        spec.index,
        spec.id,
        spec.instruction,
        kind,
        result.successes,
        result.episodes,
        result.mean_length,
        result.seconds,
    )


def markdown(rows: Sequence[CoverageRow]) -> str:
    """The rows as a markdown table."""
    lines = [
        "| index | task | expert | success | mean length (steps) | wall time (s) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for row in rows:
        if not row.expert:
            cells = ["none", "-", "-", f"- ({row.reason})"]
        else:
            length = f"{row.mean_length:.1f}" if row.successes else "-"
            cells = [row.expert, f"{row.successes}/{row.episodes}", length, f"{row.seconds:.0f}"]
        lines.append(f"| {row.index} | {row.instruction} | " + " | ".join(cells) + " |")
    covered = sum(1 for row in rows if row.expert and row.successes >= 0.9 * row.episodes)
    lines.append("")
    lines.append(f"{covered} of {len(rows)} tasks at >= 90 %.")
    return "\n".join(lines) + "\n"


def suite_coverage(suite: str, states: int,
                   on_row: Callable[[CoverageRow], None] | None = None) -> list[CoverageRow]:
    """Every task of `suite` in benchmark order, each measured over fixed states 0..states-1;
    `on_row` sees each row as it is done (a task takes minutes)."""
    rows = []
    for spec in suite_tasks(suite):
        row = task_coverage(spec, states)
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows
