"""The coverage table: one row per task, a reason where a task has no expert."""

from sim.libero.coverage import CoverageRow, markdown


def test_table_has_a_row_per_task_and_counts_the_covered() -> None:
    rows = [
        CoverageRow(0, "a", "open it", "goal", 9, 10, 80.0, 12.0),
        CoverageRow(1, "b", "push it", "hand-written", 6, 10, 105.3, 50.0),
        CoverageRow(2, "c", "close it", "", 0, 0, 0.0, 0.0, "Close(target='x'): no closing"),
    ]
    table = markdown(rows)
    lines = table.splitlines()
    assert lines[2] == "| 0 | open it | goal | 9/10 | 80.0 | 12 |"
    assert lines[3] == "| 1 | push it | hand-written | 6/10 | 105.3 | 50 |"
    assert "none" in lines[4] and "no closing" in lines[4]
    assert lines[-1] == "1 of 3 tasks at >= 90 %."
