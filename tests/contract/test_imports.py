"""Facts from the code: the contract is a leaf, and it alone reads and writes shards."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
OURS = ("annotate", "train", "evaluate", "sim")


def test_the_contract_imports_none_of_the_packages_that_use_it() -> None:
    modules = sorted(p.stem for p in (REPO / "contract").glob("*.py") if p.stem != "__init__")
    # contract.frames decodes JPEG with OpenCV; everything else needs pyarrow, numpy, skillbase.
    code = (
        "import sys\n"
        f"for name in {modules!r}: __import__('contract.' + name)\n"
        "print(' '.join(sorted({m.split('.')[0] for m in sys.modules})))"
    )
    loaded = set(subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True,
                                capture_output=True, text=True).stdout.split())
    assert not loaded & set(OURS), loaded & set(OURS)
    assert not loaded & {"torch", "yaml", "robosuite", "mujoco"}


def test_no_module_outside_the_contract_parses_shards_or_the_manifest() -> None:
    # What only a shard reader or writer (or a manifest parser) would spell out.
    markers = ("read_row_group", "ParquetFile(", '"task_order"', '"schema_version"',
               '"segment_start"', "IMAGE_PREFIX")
    readers = ("annotate/readers/",)  # LeRobot *inputs* are Parquet too: not shards
    found = [
        f"{path.relative_to(REPO)}: {marker}"
        for package in OURS
        for path in (REPO / package).rglob("*.py")
        if not str(path.relative_to(REPO)).startswith(readers)
        for marker in markers
        if marker in path.read_text(encoding="utf-8")
    ]
    assert found == []
