"""Every bench script runs to the end in its quick mode (`--quick`), so a refactor that breaks
one fails the test suite instead of `make bench` (bench_eval.py once stopped on a policy
without `state_names` and nothing noticed).

The scripts run as `make bench` runs them (`python bench/<script>`), two at a time: they are
separate processes, and the suite's budget is seconds.
"""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench"
SCRIPTS = sorted(p.name for p in BENCH.glob("bench_*.py"))


def _has_option(script: str, option: str) -> bool:
    return f'"{option}"' in (BENCH / script).read_text(encoding="utf-8")


def _python(args: list[str]) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, *args], cwd=BENCH.parent, env=env, capture_output=True, text=True,
        timeout=600, check=False,
    )


# The shards the training benchmarks take with --shards, recorded once for all of them with the
# scripts' own recorder (two lift demos, 32 px), the size of their quick modes.
MAKE_SHARDS = (
    "import sys; from pathlib import Path; sys.path.insert(0, 'bench'); "
    "from train_timing import make_shards; make_shards(Path(sys.argv[1]), 2, 32)"
)


@pytest.fixture(scope="module")
def quick_runs(
    tmp_path_factory: pytest.TempPathFactory,
) -> dict[str, subprocess.CompletedProcess[str]]:
    scripts = [s for s in SCRIPTS if _has_option(s, "--quick")]
    alone = [s for s in scripts if not _has_option(s, "--shards")]
    sharing = [s for s in scripts if _has_option(s, "--shards")]
    root = tmp_path_factory.mktemp("bench-shards")
    with ThreadPoolExecutor(max_workers=2) as pool:
        shards = pool.submit(_python, ["-c", MAKE_SHARDS, str(root)])
        runs = {s: pool.submit(_python, [str(BENCH / s), "--quick"]) for s in alone}
        made = shards.result()
        assert made.returncode == 0, made.stderr[-3000:]
        for script in sharing:
            args = [str(BENCH / script), "--quick", "--shards", str(root / "shards")]
            runs[script] = pool.submit(_python, args)
        return {script: future.result() for script, future in runs.items()}


def test_every_bench_script_is_collected() -> None:
    assert {"bench_eval.py", "bench_render.py", "bench_train.py", "bench_threads.py"} <= set(
        SCRIPTS
    )


@pytest.mark.parametrize("script", SCRIPTS)
def test_quick_mode_runs_to_the_end(
    script: str, quick_runs: dict[str, subprocess.CompletedProcess[str]]
) -> None:
    assert script in quick_runs, f"bench/{script} has no --quick mode"
    run = quick_runs[script]
    assert run.returncode == 0, f"bench/{script} --quick failed:\n{run.stderr[-3000:]}"
    assert run.stdout.strip(), f"bench/{script} --quick printed no figures"
