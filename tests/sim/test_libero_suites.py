"""The LIBERO suites' static task lists, and the setup step; none of this needs the extra,
except the checks against libero itself, which are skipped without it."""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sim import SimError
from sim.libero import LIBERO_TASKS, SUITES, get_libero_task, suite_tasks
from sim.libero import config as libero_config
from sim.libero.suites import LIBERO_HORIZON, language_of

needs_libero = pytest.mark.skipif(
    importlib.util.find_spec("libero") is None,
    reason="the LIBERO extra is not installed (SCE_EXTRAS=libero scripts/setup.sh)",
)


def test_two_suites_of_ten_tasks_with_unique_lowercase_ids() -> None:
    assert set(SUITES) == {"libero-goal", "libero-long"}
    for suite, specs in SUITES.items():
        assert len(specs) == 10
        assert [spec.index for spec in specs] == list(range(10))
        for spec in specs:
            assert spec.id.startswith(f"{suite}.") and spec.id == spec.id.lower()
            assert " " not in spec.id and "/" not in spec.id
            assert spec.horizon == LIBERO_HORIZON and 5 <= spec.wait_steps <= 10
            assert spec.instruction == spec.instruction.lower() and spec.objects
    assert len(LIBERO_TASKS) == 20


def test_instructions_follow_libero_naming() -> None:
    assert language_of("put_the_bowl_on_the_plate") == "put the bowl on the plate"
    assert (
        language_of("KITCHEN_SCENE8_put_both_moka_pots_on_the_stove")
        == "put both moka pots on the stove"
    )


def test_tasks_resolve_by_id_or_suite_index() -> None:
    spec = get_libero_task("libero-goal:8")
    assert spec.name == "put_the_bowl_on_the_plate"
    assert get_libero_task(spec.id) is spec
    for text in ("libero-goal:10", "libero-goal.nope", "nope:1"):
        with pytest.raises(SimError) as info:
            get_libero_task(text)
        assert "\n" not in str(info.value)
    with pytest.raises(SimError, match="libero-goal"):
        suite_tasks("libero-spatial")


def test_missing_extra_gives_the_install_command(monkeypatch) -> None:
    monkeypatch.setattr(libero_config, "libero_available", lambda: False)
    with pytest.raises(SimError, match="SCE_EXTRAS=libero"):
        libero_config.import_libero()


def test_written_config_keeps_a_users_datasets_folder(tmp_path: Path) -> None:
    root = tmp_path / "libero" / "libero"
    path = libero_config.write_config(tmp_path / "cfg", root)
    config = yaml.safe_load(path.read_text())
    assert config["bddl_files"] == str(root / "bddl_files")
    assert config["assets"] == str(root / "assets")
    config["datasets"] = str(tmp_path / "official")
    path.write_text(yaml.safe_dump(config))
    libero_config.write_config(tmp_path / "cfg", root)
    assert yaml.safe_load(path.read_text())["datasets"] == str(tmp_path / "official")


@needs_libero
def test_suites_match_libero_benchmark_order_and_language() -> None:
    libero = libero_config.import_libero()
    from libero.libero import benchmark

    del libero
    for suite, libero_suite in (("libero-goal", "libero_goal"), ("libero-long", "libero_10")):
        bench = benchmark.get_benchmark_dict()[libero_suite]()
        for spec in SUITES[suite]:
            task = bench.get_task(spec.index)
            assert (spec.name, spec.instruction) == (task.name, task.language)
            assert spec.libero_suite == task.problem_folder


@needs_libero
def test_importing_libero_never_prompts(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "LIBERO_CONFIG_PATH"}
    env["SCE_LIBERO_CONFIG_DIR"] = str(tmp_path)
    code = (
        "from sim.libero import import_libero; import_libero(); "
        "from libero.libero import get_libero_path; print(get_libero_path('assets'))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert (tmp_path / "config.yaml").exists()
    assert Path(result.stdout.strip().splitlines()[-1]).is_dir()
