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


def test_cli_refuses_a_state_count_outside_libero_s_fixed_states() -> None:
    from typer.testing import CliRunner

    from sim.cli import app

    for states in ("0", "51"):
        result = CliRunner().invoke(app, ["libero-coverage", "--states", states])
        assert result.exit_code == 1
        assert "--states must be 1..50" in result.output
        assert len(result.output.strip().splitlines()) == 1


def test_cli_names_an_unknown_suite_in_one_line() -> None:
    from typer.testing import CliRunner

    from sim.cli import app

    result = CliRunner().invoke(app, ["libero-coverage", "--suite", "libero-nope", "--states", "1"])
    assert result.exit_code == 1
    assert "unknown LIBERO suite 'libero-nope'" in result.output
    assert len(result.output.strip().splitlines()) == 1
